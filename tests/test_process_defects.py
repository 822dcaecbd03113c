"""Process-level defects of pythonfmu 0.7.0 and fmpy, and the project's mitigations
(wcr/stack_defects.py; issue 13 C14, C15, E and issue 14 item 4). Every scenario runs in a child
process whose exit status is checked: before the fixes several of them crashed the host."""
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

import host_runs
from fmu_helpers import compiled_member, robot_fmu, with_archive_changed

ROOT = Path(__file__).resolve().parent.parent


def child(code, env=None, timeout=300, python=sys.executable):
    return subprocess.run([python, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})})


@pytest.fixture(scope="module")
def other_build(tmp_path_factory):
    """A second, different build of the robot FMU: same wcr code, another description."""
    from wcr.fmi.build import FMUS, build
    source = tmp_path_factory.mktemp("other_source")
    for path in (ROOT / "fmu_src").iterdir():
        shutil.copy2(path, source)
    script = source / "wcr_robot_slave.py"
    script.write_text(script.read_text().replace('    license = "MIT"\n',
                                                 '    license = "MIT"\n    description = "the other build"\n'))
    return build(FMUS[0], tmp_path_factory.mktemp("other_build"), source_dir=source)


def test_two_different_builds_of_the_robot_fmu_run_in_one_process(other_build):
    # Was: the second build failed ("module 'wcr_robot_slave' has no attribute ''") and each
    # further attempt dropped a reference to the script module's namespace until a segfault.
    with zipfile.ZipFile(other_build) as a, zipfile.ZipFile(robot_fmu()) as b:
        assert a.read("resources/slavemodule.txt") != b.read("resources/slavemodule.txt")
    done = child(f"""
        import fmpy
        from fmpy import read_model_description
        from wcr.fmi import runner
        builds = [{str(robot_fmu())!r}, {str(other_build)!r}]
        assert read_model_description(builds[1]).description == "the other build"
        for attempt in range(2):
            for fmu in builds:
                a = runner.simulate_fmu(fmu, 0.5, 0.1)["X"][-1]
                b = fmpy.simulate_fmu(fmu, stop_time=0.5, output_interval=0.1)["X"][-1]
                print(repr(float(a)), repr(float(b)))
        """)
    assert done.returncode == 0, done.stderr[-3000:]
    values = {float(v) for v in done.stdout.split()}
    assert len(done.stdout.split()) == 8 and len(values) == 1 and values != {0.0}


def test_simulate_fmu_in_a_loop_keeps_memory_and_mappings_bounded():
    # Was: every run pinned one more copy of the binary (+0.29 MB and 6 mappings per run; run
    # 8,120 failed to instantiate at 2.5 GB).
    done = child(f"""
        import fmpy
        def mappings():
            return sum(1 for line in open("/proc/self/maps") if "WallClimbingRobot.so" in line)
        def rss_mb():
            return next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmRSS")) / 1024
        samples = {{}}
        for run in range(1, 301):
            fmpy.simulate_fmu({str(robot_fmu())!r}, stop_time=0.02, output_interval=0.01)
            if run in (20, 300):
                samples[run] = (mappings(), rss_mb())
        print(samples[20][0], samples[300][0], samples[20][1], samples[300][1])
        """)
    assert done.returncode == 0, done.stderr[-3000:]
    maps20, maps300, rss20, rss300 = map(float, done.stdout.split())
    assert maps300 <= maps20 <= 12                  # one loaded copy at a time (6 mappings)
    assert rss300 - rss20 < 15.0                    # was +81 MB over these 280 runs


def test_an_fmu_unpacked_by_the_project_runner_under_a_percent_encoded_temp_path_runs(tmp_path):
    # Was: a segfault in fmi2Instantiate (pythonfmu decodes only %20 of the resource URI).
    odd = tmp_path / "Düsseldorf #1 %x =a,b@c"
    odd.mkdir()
    done = child(f"""
        import tempfile
        from wcr.fmi import runner
        folder, md = runner.unpack({str(robot_fmu())!r})
        assert not str(folder).startswith(tempfile.gettempdir()), folder
        print(runner.simulate_fmu({str(robot_fmu())!r}, 0.2, 0.1)["X"][-1])
        """, env={"TMPDIR": str(odd)})
    assert done.returncode == 0, done.stderr[-3000:]
    assert float(done.stdout.split()[-1]) != 0.0


def test_the_runner_keeps_its_logger_after_fmpy_runs_with_a_logger_of_its_own():
    # Was: fmpy's proxy keeps one global logger, so after simulate_fmu(logger=f) the runner's
    # instances logged into f's freed callbacks (crash) or lost their messages.
    done = child(f"""
        import gc
        import numpy as np
        import fmpy
        from wcr.fmi import runner
        fmu = {str(robot_fmu())!r}
        bad = np.array([(0.0, 0, 0, 0, 0, -3.0, 0, 0), (1.0, 0, 0, 0, 0, -3.0, 0, 0)],
                       dtype=[("time", float)] + [(n, float) for n in ("u_r1", "u_r2", "u_r3", "u_r4", "F_a",
                                                                       "F_dX", "F_dY")])
        from fmpy.fmi1 import FMICallException
        for attempt in range(3):
            try:            # the FMU's guard refuses the setReal of F_a = -3 N: fmpy raises
                fmpy.simulate_fmu(fmu, stop_time=0.1, output_interval=0.05, input=bad,
                                  logger=lambda *args: None, debug_logging=True)
            except FMICallException:
                pass
            gc.collect()
            try:
                runner.simulate_fmu(fmu, 0.1, 0.05, input=bad)
            except runner.EarlyEnd as exc:
                assert "F_a = -3 N" in str(exc), exc
            else:
                raise AssertionError("F_a = -3 N was accepted")
        print("ok")
        """)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-3000:]


BLOCKER = """
import sys
BLOCKED = {blocked!r}
class _Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name.split('.')[0]!r}}")
sys.meta_path.insert(0, _Blocked())
"""


def blocking(tmp_path, *packages):
    """A folder whose sitecustomize.py hides ``packages`` from the Python that reads it
    (through PYTHONPATH): a host Python without them."""
    folder = tmp_path / ("without_" + "_".join(packages))
    folder.mkdir()
    (folder / "sitecustomize.py").write_text(BLOCKER.format(blocked=set(packages)))
    return folder


def test_a_python_host_without_scipy_fails_at_instantiate_with_the_message(tmp_path):
    # Was: instantiate succeeded, the first step was refused, fmpy simulate exited 0 with one
    # row, and the reason showed only with debug logging.
    folder = blocking(tmp_path, "scipy")
    done = child(f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        from wcr.fmi import runner
        for attempt in range(6):                       # repeated failures do not crash
            try:
                runner.instantiate({str(robot_fmu())!r}, "robot")
            except Exception as exc:
                assert "instantiate" in str(exc), exc
            else:
                raise AssertionError("instantiated without scipy")
        print(runner._messages[-1] if runner._messages else "no message")
        """, env={"PYTHONPATH": str(folder)})
    assert done.returncode == 0, done.stderr[-3000:]
    for text in (done.stdout, done.stderr):           # the master's logger, and stderr
        assert "scipy is missing (No module named 'scipy')" in text
        assert "pythonfmu deploy -f WallClimbingRobot.fmu" in text


@pytest.mark.skipif(host_runs.c_compiler() is None, reason="no C compiler (cc or gcc) on PATH")
@pytest.mark.parametrize("package", ["numpy", "scipy"])
def test_a_c_host_whose_python_lacks_a_package_gets_null_from_instantiate_with_the_message(tmp_path, package):
    from wcr.physics.cases import CASES
    exe = host_runs.compile_c_host(tmp_path)
    done, outputs = host_runs.run_c_host(exe, robot_fmu(), CASES[1], 0.01, tmp_path, stop_time=0.02,
                                         env={"PYTHONPATH": str(blocking(tmp_path, package))})
    assert outputs is None and done.returncode == 2, (done.returncode, done.stderr[-3000:])
    assert "fmi2Instantiate returned NULL" in done.stderr
    assert f"{package} is missing (No module named '{package}')" in done.stderr


def python_without(tmp_path, *packages) -> str:
    """A venv's python (made here, --without-pip) that sees this environment's packages except
    ``packages``: each other entry of site-packages is linked into the venv's."""
    import sysconfig
    import venv
    folder = tmp_path / ("venv_without_" + "_".join(packages))
    venv.EnvBuilder(with_pip=False, symlinks=True).create(folder)
    target = Path(next(folder.glob("lib/python*/site-packages")))
    for entry in Path(sysconfig.get_paths()["purelib"]).iterdir():
        if not entry.name.lower().startswith(tuple(packages)) and not (target / entry.name).exists():
            (target / entry.name).symlink_to(entry)
    return str(folder / "bin" / "python")


def test_without_numba_or_a_fitting_compiled_model_the_fmu_runs_and_logs_a_note(tmp_path):
    from fmpy import read_model_description  # noqa: F401  (fmpy is what runs it below)
    def strip(inner, script):
        del inner[compiled_member(inner)]
    stripped = with_archive_changed(robot_fmu(), tmp_path / "WallClimbingRobot.fmu", strip)
    code = """
        import sys
        sys.path.insert(0, {root!r})
        import fmpy
        notes = []
        def logger(component, instance, status, category, message):
            notes.append(message.decode())
        r = fmpy.simulate_fmu({fmu!r}, stop_time=0.1, output_interval=0.05, logger=logger, debug_logging=True)
        print(r["time"][-1], any("numba is not installed" in n for n in notes))
        """
    python = python_without(tmp_path, "numba")
    without = child(code.format(root=str(ROOT), fmu=str(stripped)), python=python)
    assert without.returncode == 0, without.stderr[-3000:]
    assert without.stdout.split() == ["0.1", "True"]
    # the shipped FMU carries its compiled model: no Numba needed, no note
    shipped = child(code.format(root=str(ROOT), fmu=str(robot_fmu())), python=python)
    assert shipped.returncode == 0 and shipped.stdout.split() == ["0.1", "False"], shipped.stderr[-3000:]


_AFTER_THE_ROBOT_RAN = """
    import sys, tempfile
    from pathlib import Path
    sys.path.insert(0, {root!r})
    import fmpy
    r = fmpy.simulate_fmu({fmu!r}, stop_time=0.05, output_interval=0.05)
    import pythonfmu
    own = Path(pythonfmu.__file__).parent
    print(own, (own / "resources").is_dir())
    from wcr.fmi.build import FMUS, build
    built = build(FMUS[0], Path(tempfile.mkdtemp()))
    print(built.is_file(), r["time"][-1])
    """


def test_after_the_robot_ran_the_host_imports_its_own_pythonfmu_and_can_build_fmus(tmp_path):
    # A fresh Python with no pythonfmu loaded yet: the robot's first instance finds the installed
    # pythonfmu identical to the copy it carries and imports that one, so the pythonfmu the host
    # imports afterwards is the installed package (its builder's binaries beside it), not a copy
    # inside the FMU's folder that fmpy deleted at the end of the run; building works there.
    from wcr.fmi.code_cache import installed_pythonfmu
    done = child(_AFTER_THE_ROBOT_RAN.format(root=str(ROOT), fmu=str(robot_fmu())))
    assert done.returncode == 0, done.stderr[-3000:]
    first, second = done.stdout.split("\n")[:2]
    assert first == f"{installed_pythonfmu()} True"
    assert second == "True 0.05"


def test_a_robot_fmu_carrying_another_pythonfmu_uses_its_own_and_building_still_finds_the_installed(tmp_path):
    # The carried copy differs from the installed package (built with another pythonfmu): the FMU
    # imports its own copy (the one its binary was built with), and a build in the same process
    # still packs the installed pythonfmu (it failed: "pythonfmu's builder packed another
    # pythonfmu than the archive holds ... against []").
    def other(inner, script):
        inner["pythonfmu/_version.py"] += b"# another build of the same version\n"
    fmu = with_archive_changed(robot_fmu(), tmp_path / "WallClimbingRobot.fmu", other)
    done = child(_AFTER_THE_ROBOT_RAN.format(root=str(ROOT), fmu=str(fmu)))
    assert done.returncode == 0, done.stderr[-3000:]
    first, second = done.stdout.split("\n")[:2]
    assert ".zip/pythonfmu" in first and first.endswith(" False"), first
    assert second == "True 0.05"
