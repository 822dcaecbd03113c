"""The robot FMU in hosts that are not Python, with no environment set up (issue 14): a C host
compiled here against fmpy's FMI 2.0 headers, Ecos's C++ command line, and FMU Manipulation
Toolbox's FMU container (a C runtime that loads and steps the FMUs it embeds). Results are
compared with fmpy's (the closed loop's with the project's master); every host runs in a child
process whose exit status is checked."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wcr.physics.cases import CASES

import host_runs
import reference_master
from fmu_helpers import robot_fmu

needs_cc = pytest.mark.skipif(host_runs.c_compiler() is None, reason="no C compiler (cc or gcc) on PATH")


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    if host_runs.c_compiler() is None:
        pytest.skip("no C compiler (cc or gcc) on PATH")
    return host_runs.compile_c_host(tmp_path_factory.mktemp("c_host"))


@needs_cc
@pytest.mark.parametrize("path", sorted(host_runs.SOLVER_PATHS))
def test_a_c_host_with_no_environment_runs_case1_as_fmpy_does(c_host, tmp_path, path):
    env = host_runs.SOLVER_PATHS[path]
    atexit_file = tmp_path / "host_atexit.txt"
    done, outputs = host_runs.run_c_host(c_host, robot_fmu(), CASES[1], 0.01, tmp_path, instances=2,
                                         cycles=3, env=env, atexit_file=atexit_file)
    assert done.returncode == 0, done.stderr[-3000:]
    assert atexit_file.exists()                       # the host's own exit handler ran
    reference = host_runs.fmpy_reference(robot_fmu(), 1, 0.01, 20.0, env=env)
    # two instances side by side, three load/unload cycles: all equal to fmpy's run
    assert outputs.shape == (3, 2, 2000, len(host_runs.OUTPUTS))
    assert np.max(np.abs(outputs - reference)) < 1e-9
    assert outputs[0, 0, -1, 0] == pytest.approx(-1.443111914, abs=1e-9)     # X(20 s), Case 1


@needs_cc
@pytest.mark.parametrize("path", sorted(host_runs.SOLVER_PATHS))
def test_a_c_host_that_unpacks_the_fmu_for_every_run_keeps_only_the_first_copy_mapped(c_host, tmp_path, path):
    # Was: every unpacked copy's binaries stayed mapped for good (each run +0.4 MB and +9
    # mappings in a C host; in a study of thousands of runs, gigabytes): the copy whose
    # pythonfmu binary started the interpreter must stay, the others own nothing and unload.
    runs = 8
    atexit_file = tmp_path / "host_atexit.txt"
    done, outputs = host_runs.run_c_host(c_host, robot_fmu(), CASES[1], 0.01, tmp_path, cycles=runs, copies=runs,
                                         env=host_runs.SOLVER_PATHS[path], atexit_file=atexit_file, stop_time=0.5)
    assert done.returncode == 0, done.stderr[-3000:]
    assert atexit_file.exists()
    mapped = [int(line.rsplit(":", 1)[1]) for line in done.stderr.splitlines()
              if line.startswith("mapped FMU binaries after cycle")]
    assert len(mapped) == runs
    # the first copy's pythonfmu binary and the little library it needs stay (2 files); with a
    # guard in front, the unloaded guard of the first copy goes too. Nothing grows with the runs.
    assert max(mapped) <= 2 and mapped[-1] == mapped[1], mapped
    for k in range(1, runs):                          # every run from its own copy: the same numbers
        assert np.array_equal(outputs[k], outputs[0])


@needs_cc
def test_a_c_host_ends_cleanly_and_runs_its_own_exit_handlers_on_the_scipy_path(c_host, tmp_path):
    # Was: exit status 139 in about half the runs (Python finalised after SciPy's _uarray was
    # torn down), and the on_exit -> _exit workaround skipped the host's atexit handlers.
    for run in range(10):
        atexit_file = tmp_path / f"atexit{run}.txt"
        done, outputs = host_runs.run_c_host(c_host, robot_fmu(), CASES[1], 0.01, tmp_path / f"run{run}",
                                             env={"WCR_SOLVER": "scipy-radau"}, atexit_file=atexit_file,
                                             stop_time=0.05)
        assert done.returncode == 0 and atexit_file.exists(), (run, done.returncode, done.stderr[-2000:])


PYTHON_HOST = """
import atexit, sys
atexit_file = sys.argv[2]
atexit.register(lambda: open(atexit_file, "w").write("the host's atexit handler ran"))
from fmpy.cli import main
sys.argv = ["fmpy", "simulate", sys.argv[1], "--stop-time", "0.05", "--output-file", sys.argv[3]]
main()
"""


def test_the_fmpy_command_line_exits_with_status_0_and_runs_its_atexit_handlers(tmp_path):
    for run in range(10):
        atexit_file = tmp_path / f"atexit{run}.txt"
        done = subprocess.run([sys.executable, "-c", PYTHON_HOST, str(robot_fmu()), str(atexit_file),
                               str(tmp_path / "out.csv")], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0 and atexit_file.exists(), (run, done.returncode, done.stderr[-2000:])


@pytest.mark.skipif(host_runs.ecos_command_line() is None, reason="ecospy is not installed")
def test_ecos_command_line_with_no_environment_gives_fmpys_result(tmp_path):
    done, ecos = host_runs.run_ecos(robot_fmu(), 5.0, 0.01, tmp_path)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    reference = host_runs.fmpy_reference(robot_fmu(), 1, 0.01, 5.0, with_inputs=False)
    for j, name in enumerate(host_runs.OUTPUTS):
        # Ecos writes its CSV with 6 decimals
        assert np.max(np.abs(ecos[name] - reference[:, j])) <= 5.1e-7, name
    assert abs(ecos["X"][-1]) > 0.01                  # it moved (slides down with no torque)


@pytest.mark.skipif(host_runs.ecos_command_line() is None, reason="ecospy is not installed")
def test_ecos_command_line_runs_the_mission_ssp_unchanged_as_the_projects_jacobi_master(tmp_path):
    from wcr.cosim import mission
    ssp = mission.write()
    done, ecos = host_runs.run_ecos(ssp.resolve(), 10.0, 0.01, tmp_path, outputs=("X", "Y"), component="robot")
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    # Ecos's first exchange is neither SSP's initial exchange (the master's fixed point) nor one
    # exchange after initialisation; since the adhesion controller's start depends on the friction
    # use it is fed then, that first step alone moves Ecos's path by up to 2.1e-6 m from either (the
    # master's loop with one exchange after initialisation is the reference). Before the holding
    # criterion both agreed within Ecos's 6 decimals (5.0e-7 m).
    reference = reference_master.simulate(ssp, 10.0, 0.01, "jacobi", ["robot.X", "robot.Y"],
                                          initial_exchange=False)
    for name in ("X", "Y"):            # Ecos writes 6 decimals; measured 2.1e-6 (see above)
        assert np.max(np.abs(ecos[name] - reference[f"robot.{name}"][1:])) <= 5e-6, name
    assert ecos["X"][-1] > 0.9                       # it climbed towards the first waypoint


@pytest.mark.skipif(host_runs.ecos_command_line() is None, reason="ecospy is not installed")
def test_ecos_command_line_applies_the_sweeps_parameters_when_asked_by_the_systems_name(tmp_path):
    # The inspection sweep's waypoints are not the guide's default: without --parameterSet Ecos
    # would run the mission's path (at 40 s near (1.0, -1.0) instead of (1.0, -0.3)).
    from wcr.cosim import mission
    ssp = mission.write(tmp_path / "inspection_sweep.ssp", sweep=True)
    done, ecos = host_runs.run_ecos(ssp.resolve(), 40.0, 0.01, tmp_path / "ecos", outputs=("X", "Y"),
                                    component="robot", parameter_set="inspection_sweep")
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    # Ecos's first exchange is neither SSP's initial exchange (the master's fixed point) nor one
    # exchange after initialisation; since the adhesion controller's start depends on the friction
    # use it is fed then, that first step alone moves Ecos's path by up to 2.1e-6 m from either (the
    # master's loop with one exchange after initialisation is the reference). Before the holding
    # criterion both agreed within Ecos's 6 decimals (5.0e-7 m).
    reference = reference_master.simulate(ssp, 40.0, 0.01, "jacobi", ["robot.X", "robot.Y"],
                                          initial_exchange=False)
    n = len(ecos["X"])                 # Ecos stops one step short of 40 s (3,999 steps)
    assert n >= 3990
    for name in ("X", "Y"):            # Ecos writes 6 decimals; its first step as above
        assert np.max(np.abs(ecos[name] - reference[f"robot.{name}"][1:n + 1])) <= 5e-6, name
    assert abs(ecos["Y"][-1] - (-0.3)) < 0.01 and abs(ecos["X"][-1] - 1.0) < 0.03


DEBIAN_PYTHON = "/usr/lib/python%d.%d" % sys.version_info[:2]


@needs_cc
@pytest.mark.skipif(not (Path(DEBIAN_PYTHON) / "os.py").exists() or
                    not Path("/usr/lib/x86_64-linux-gnu/libpython%d.%d.so.1.0" % sys.version_info[:2]).exists(),
                    reason="no Debian Python of this version (python3.X and libpython3.X) to point the FMU at")
def test_wcr_pythonhome_points_a_c_host_at_another_interpreter(c_host, tmp_path):
    # Another machine's interpreter, as docs/interop.md tells users to set it up: Debian's Python
    # of the same minor version, with this environment's packages on PYTHONPATH.
    import sysconfig
    env = {"WCR_PYTHONHOME": "/usr", "LD_LIBRARY_PATH": "/usr/lib/x86_64-linux-gnu",
           "PYTHONPATH": sysconfig.get_paths()["purelib"]}
    done, outputs = host_runs.run_c_host(c_host, robot_fmu(), CASES[1], 0.01, tmp_path, env=env, stop_time=0.1)
    assert done.returncode == 0, done.stderr[-3000:]
    reference = host_runs.fmpy_reference(robot_fmu(), 1, 0.01, 0.1)
    assert np.max(np.abs(outputs[0, 0] - reference)) < 1e-9


needs_container = pytest.mark.skipif(host_runs.container_builder() is None,
                                     reason="fmu-manipulation-toolbox is not installed")


@needs_cc
@needs_container
def test_the_robot_in_an_fmu_container_gives_fmpys_result_in_fmpy_and_in_a_c_host(c_host, tmp_path):
    # The container's C runtime loads the robot's binary and steps it: run by fmpy (a Python
    # process), and by the C host with no environment (the robot then brings up its Python).
    container = host_runs.robot_container(robot_fmu(), tmp_path / "build")
    reference = host_runs.fmpy_reference(robot_fmu(), 1, 0.01, 20.0)
    by_fmpy = host_runs.fmpy_reference(container, 1, 0.01, 20.0)
    assert np.max(np.abs(by_fmpy - reference)) < 1e-9                    # measured 3.9e-14
    atexit_file = tmp_path / "host_atexit.txt"
    done, outputs = host_runs.run_c_host(c_host, container, CASES[1], 0.01, tmp_path / "c", instances=2,
                                         cycles=3, atexit_file=atexit_file)
    assert done.returncode == 0 and atexit_file.exists(), done.stderr[-3000:]
    assert outputs.shape == (3, 2, 2000, len(host_runs.OUTPUTS))
    assert np.max(np.abs(outputs - reference)) < 1e-9
    assert outputs[0, 0, -1, 0] == pytest.approx(-1.443111914, abs=1e-9)     # X(20 s), Case 1


@needs_cc
@needs_container
def test_the_mission_in_one_fmu_container_runs_as_the_projects_master(c_host, tmp_path):
    # The four FMUs in one container, with the SSP's connections and parameter values: its
    # parallel mode is the master's Jacobi (run by the C host, no environment: four pythonfmu
    # FMUs bring up one Python in a C process), its sequential mode (the SSD's order) the
    # master's Gauss-Seidel (run by fmpy in a child process). Measured: equal to the last bit.
    from dataclasses import replace

    from wcr.cosim import master, mission
    ssp = mission.write()
    parallel = host_runs.closed_loop_container(tmp_path / "parallel", sequential=False)
    done, outputs = host_runs.run_c_host(c_host, parallel, replace(CASES[1], stop_time=mission.STOP_TIME), 0.01,
                                         tmp_path / "c", inputs=(), outputs=host_runs.CLOSED_LOOP_OUTPUTS)
    assert done.returncode == 0, done.stderr[-3000:]
    sequential = host_runs.closed_loop_container(tmp_path / "sequential", sequential=True)
    by_fmpy = host_runs.fmpy_reference(sequential, 1, 0.01, mission.STOP_TIME, with_inputs=False,
                                       outputs=host_runs.CLOSED_LOOP_OUTPUTS)
    record = list(host_runs.CLOSED_LOOP_OUTPUTS)
    for run, algorithm in ((outputs[0, 0], "jacobi"), (by_fmpy, "gauss-seidel")):
        reference = master.simulate(ssp, mission.STOP_TIME, 0.01, algorithm, record=record)
        assert run.shape == (9000, len(record))
        assert np.max(np.abs(run - np.column_stack([reference[s][1:] for s in record]))) < 1e-9, algorithm
    assert math.hypot(outputs[0, 0, -1, 0] - 0.2, outputs[0, 0, -1, 1] + 1.0) < 0.005   # the last waypoint
