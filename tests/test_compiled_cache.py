"""Where the compiled model comes from, and that the FMU runs no code it did not verify.

The FMU carries its model compiled ahead of time (an extension module for the build's platform and
Python ABI): a machine with empty caches runs it without compiling and without importing Numba.
Where it does not fit, the FMU compiles the model with Numba (cached in a private per-user folder)
or, without Numba, runs on SciPy's Radau, saying so in its log. The FMU's code is imported from
bytes it checked (wcr/fmi/code_cache.py): files planted in its cache folder are never run, and a
cache folder that others can write is refused. Every FMU run here is in a child process."""
import importlib._bootstrap_external as bootstrap
import importlib.machinery
import json
import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmu_helpers import compiled_member, with_archive_changed
from wcr.fmi import code_cache
from wcr.fmi.build import private_package_name
from wcr.fmi.runner import ensure_robot_fmu
from wcr.physics import jit
from wcr.solver import radau

ROOT = Path(__file__).resolve().parent.parent
needs_numba = pytest.mark.skipif(not jit.available(), reason="needs Numba (and a C compiler) to build")
PACKAGE = private_package_name()

# One run of the robot FMU in a new interpreter: Case 3's torques for 1 s at 10 ms; prints the final
# pose, the log, and what the run imported.
_RUN = """
import json, sys, fmpy
log = []
r = fmpy.simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.01, debug_logging=True,
                      logger=lambda *a: log.append(a[-1].decode(errors="replace") if isinstance(a[-1], bytes) else str(a[-1])),
                      start_values={"u_r1": 2.0, "u_r2": 0.5, "u_r3": 2.0, "u_r4": 0.5})
aot = [n for n in sys.modules if n.endswith("._radau_aot")]
print(json.dumps({"pose": [float(r[k][-1]) for k in ("X", "Y", "psi")], "log": log, "aot": aot,
                  "numba": sys.modules.get("numba") is not None}))
"""
_NO_NUMBA = "import sys; sys.modules['numba'] = None\n"       # as if Numba were not installed


def _env(tmp_path, **extra):
    env = dict(os.environ, HOME=str(tmp_path / "home"), NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    env.pop("XDG_CACHE_HOME", None)
    env.pop("WCR_CACHE_DIR", None)
    env.update(extra)
    return env


def _run(fmu, env, prefix="", cwd=None):
    done = subprocess.run([sys.executable, "-c", prefix + _RUN, str(fmu)], capture_output=True,
                          text=True, env=env, timeout=600, cwd=cwd or str(ROOT))
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def _reference_pose():
    from wcr import Integrator, Model
    from wcr.physics.cases import CASES
    it = Integrator(Model(), CASES[3].initial_state(), solver="scipy-radau")
    for k in range(1, 101):
        it.advance(k * 0.01, CASES[3].inputs_at(0.0))
    return it.x[:3]


def _altered_fmu(tmp_path, name, change):
    """A copy of the robot FMU whose compiled model is changed by ``change(members)``."""
    fmu = ensure_robot_fmu()
    with zipfile.ZipFile(fmu) as z:
        members = {n: z.read(n) for n in z.namelist()}
    change(members)
    out = tmp_path / name / "WallClimbingRobot.fmu"
    out.parent.mkdir(parents=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as z:
        for n, data in members.items():
            z.writestr(n, data)
    return out


def _compiled_changed(tmp_path, name, change):
    """A copy of the robot FMU whose compiled model (in its sources archive) ``change(inner,
    script)`` changed, consistent otherwise (fmu_helpers.with_archive_changed)."""
    return with_archive_changed(ensure_robot_fmu(), tmp_path / name / "WallClimbingRobot.fmu", change)


def _without_extension(inner, script):
    del inner[compiled_member(inner)]


# --- the compiled model the FMU carries -----------------------------------------------------

@needs_numba
def test_a_machine_with_empty_caches_runs_the_fmu_without_compiling_or_importing_numba(tmp_path):
    out = _run(ensure_robot_fmu(), _env(tmp_path))
    assert out["aot"] == [f"{PACKAGE}.solver._radau_aot"] and out["numba"] is False
    assert max(abs(a - b) for a, b in zip(out["pose"], _reference_pose())) < 1e-7
    assert not [line for line in out["log"] if "cannot" in line], out["log"]


_FIRST_FOLDER_GONE = """
import json, shutil, sys, fmpy
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
folder = extract(sys.argv[1])
first = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="first")
first.instantiate()             # imports the package, not yet the compiled model (its first step does)
first.freeInstance()
shutil.rmtree(folder)
""" + _RUN


@needs_numba
def test_the_compiled_model_is_used_when_the_first_instances_folder_is_gone_before_any_step(tmp_path):
    # a master that instantiated, freed and deleted its unpacked folder before it ran another
    # instance: the model was looked for in the first folder, and compiled by Numba instead
    done = subprocess.run([sys.executable, "-c", _FIRST_FOLDER_GONE, str(ensure_robot_fmu())], capture_output=True,
                          text=True, env=_env(tmp_path), timeout=600, cwd=str(ROOT))
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["aot"] == [f"{PACKAGE}.solver._radau_aot"] and out["numba"] is False
    assert not [line for line in out["log"] if "cannot" in line], out["log"]
    assert max(abs(a - b) for a, b in zip(out["pose"], _reference_pose())) < 1e-7


_COMPARE = """
import importlib.machinery, importlib.util, json, sys
import numpy as np
from wcr.physics.cases import CASES
from wcr.physics.modal import to_modal
from wcr.physics.model import Model, OUTPUT_NAMES
from wcr.solver import radau
spec = importlib.util.spec_from_file_location("_radau_aot", sys.argv[1])
aot = importlib.util.module_from_spec(spec)
spec.loader.exec_module(aot)
jit = radau.compiled()
assert jit.origin == "compiled by Numba", jit.origin

def run(k, case):
    w = np.zeros(radau.W_SIZE)
    LUc, piv = np.zeros((radau.N, radau.N), complex), np.zeros((2, radau.N), np.int64)
    w[radau._K:radau._U] = Model().constants
    w[radau._U:radau._S] = case.inputs_at(0.0)
    k.start(w, 0.0, np.array(to_modal(case.initial_state()), float), 1e-6)
    out, rows, t = np.zeros(radau.N + len(OUTPUT_NAMES)), [], 0.0
    while t < case.stop_time:
        assert k.step(w, LUc, piv) == radau.OK
        t = w[radau._S + radau.S_T]
        k.observe(w, t - 1e-3, out)
        rows.append(np.append(out, k.valid_at_end(w, 1e-3)))
        if len(rows) % 40 == 0:                    # new inputs: a warm restart
            w[radau._U:radau._S] = case.inputs_at(t)
            k.restart(w, t, w[radau._Z:radau._F].copy())
    return np.concatenate([w, LUc.view(float).ravel(), np.ravel(rows)])

print(json.dumps({n: [bool(np.array_equal(a, b)), float(np.max(np.abs(a - b))), len(a)]
                  for n, case in CASES.items() for a, b in [(run(jit, case), run(aot, case))]}))
"""


@needs_numba
def test_the_model_compiled_ahead_of_time_gives_numbas_numbers_bit_for_bit(tmp_path):
    def keep(inner, script):
        name = compiled_member(inner)
        (tmp_path / Path(name).name).write_bytes(inner[name])
        return script
    with_archive_changed(ensure_robot_fmu(), tmp_path / "copy" / "WallClimbingRobot.fmu", keep)
    extension = next(tmp_path.glob(f"{radau.EXTENSION}.*"))
    done = subprocess.run([sys.executable, "-c", _COMPARE, str(extension)], capture_output=True,
                          text=True, timeout=600, cwd=str(ROOT))
    assert done.returncode == 0, done.stderr[-3000:]
    for case, (equal, difference, size) in json.loads(done.stdout.splitlines()[-1]).items():
        assert equal and difference == 0.0 and size > 1000, (case, difference)


def _other_python(inner, script):
    name = compiled_member(inner)
    this, other = importlib.machinery.EXTENSION_SUFFIXES[0], ".cpython-399-x86_64-linux-gnu.so"
    inner[name.replace(this, other)] = inner.pop(name)
    return script.replace(this, other)                  # its digest, listed under the other name


def _altered(inner, script):
    name = compiled_member(inner)
    inner[name] = inner[name][:-1] + bytes([inner[name][-1] ^ 1])


@needs_numba
@pytest.mark.parametrize("change, says", [(_without_extension, "not in the FMU's archive"),
                                          (_altered, "does not match the digest"),
                                          (_other_python, "built for another Python")])
def test_a_compiled_model_that_does_not_fit_falls_back_to_scipy_without_numba_and_says_why(
        tmp_path, change, says):
    out = _run(_compiled_changed(tmp_path, "fmu", change), _env(tmp_path), prefix=_NO_NUMBA)
    assert out["aot"] == [] and out["numba"] is False
    assert max(abs(a - b) for a, b in zip(out["pose"], _reference_pose())) < 1e-7
    notes = [line for line in out["log"] if says in line and "SciPy's Radau" in line]
    assert len(notes) == 1, out["log"]


# A shared folder in which the FMU without its compiled model has run once (so that it holds
# Numba's cache), in the layout of a private one; compiling takes 13-20 s, so it is made once.
@pytest.fixture(scope="module")
def jit_fmu_and_cache(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("jit")
    fmu = _compiled_changed(tmp, "fmu", _without_extension)
    cache = tmp / "private"
    out = _run(fmu, _env(tmp, WCR_CACHE_DIR=str(cache)))
    return fmu, cache, out, tmp


@needs_numba
@pytest.mark.slow     # the Numba-JIT fallback's FMU and cache: 27 s + 26 s of the suite
def test_without_its_compiled_model_the_fmu_compiles_once_into_its_private_cache(jit_fmu_and_cache, tmp_path):
    fmu, cache, first, _ = jit_fmu_and_cache
    assert first["numba"] is True and first["aot"] == []
    assert [line for line in first["log"] if "compiling it for this machine" in line], first["log"]
    assert max(abs(a - b) for a, b in zip(first["pose"], _reference_pose())) < 1e-7
    indexes = list((cache / "numba").rglob("*.nbi"))
    assert indexes and not list((cache / "fmu-code").rglob("*.nbi"))      # Numba's cache, not in-tree
    assert oct(cache.stat().st_mode & 0o777) == "0o700"
    check = _RUN.replace('print(json.dumps({', 'from numba.core import config\n'
                         'k = sys.modules[[n for n in sys.modules if n.endswith(".solver.radau")][0]].compiled()\n'
                         'print(json.dumps({"hits": sum(k.step.stats.cache_hits.values()), '
                         '"misses": sum(k.step.stats.cache_misses.values()), ')
    done = subprocess.run([sys.executable, "-c", check, str(fmu)], capture_output=True, text=True,
                          env=_env(tmp_path, WCR_CACHE_DIR=str(cache)), timeout=600, cwd=str(ROOT))
    assert done.returncode == 0, done.stderr[-3000:]
    second = json.loads(done.stdout.splitlines()[-1])
    assert second["hits"] >= 1 and second["misses"] == 0
    assert second["pose"] == first["pose"]


# --- planted code ---------------------------------------------------------------------------

class _Plant:
    """Unpickled, it creates the file ``marker`` (what a planted Numba index would do)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _plant_pycs(cache, marker):
    """Next to every cached source, bytecode that creates ``marker``, with the source's mtime and
    size in its header (what Python's own loader accepts as up to date)."""
    sources = [p for p in cache.rglob("*.py") if "__pycache__" not in p.parts]
    assert sources
    for source in sources:
        code = compile(source.read_text() + f"\nopen({str(marker)!r}, 'w').close()\n", str(source), "exec")
        st = source.stat()
        pyc = Path(bootstrap.cache_from_source(str(source)))
        pyc.parent.mkdir(exist_ok=True)
        pyc.write_bytes(bootstrap._code_to_timestamp_pyc(code, st.st_mtime, st.st_size))


def _shared(folder, how):
    for path in [folder, *folder.rglob("*")]:
        if how == "world-writable":
            os.chmod(path, 0o777)
        else:
            os.chown(path, 65534, 65534)


@needs_numba
def test_planted_bytecode_in_a_private_cache_is_never_run(tmp_path):
    cache, marker = tmp_path / "cache", tmp_path / "ran"
    env = _env(tmp_path, WCR_CACHE_DIR=str(cache))
    _run(ensure_robot_fmu(), env)
    _plant_pycs(cache / "fmu-code", marker)
    out = _run(ensure_robot_fmu(), env)
    assert not marker.exists()
    assert max(abs(a - b) for a, b in zip(out["pose"], _reference_pose())) < 1e-7


@needs_numba
@pytest.mark.skipif(os.getuid() != 0, reason="chown to another user needs root")
@pytest.mark.parametrize("how", ["world-writable", "another user's"])
def test_a_cache_folder_others_can_write_is_refused_and_its_planted_bytecode_not_run(tmp_path, how):
    cache, marker = tmp_path / "shared", tmp_path / "ran"
    _run(ensure_robot_fmu(), _env(tmp_path, WCR_CACHE_DIR=str(tmp_path / "mine")))
    shutil.copytree(tmp_path / "mine", cache)                   # the layout a run leaves
    _plant_pycs(cache / "fmu-code", marker)
    _shared(cache, how)
    before = sorted(str(p) for p in cache.rglob("*"))
    out = _run(ensure_robot_fmu(), _env(tmp_path, WCR_CACHE_DIR=str(cache)))
    assert not marker.exists()
    assert sorted(str(p) for p in cache.rglob("*")) == before     # nothing written there either
    refusals = [line for line in out["log"] if f"code cache {cache} cannot be used" in line]
    assert len(refusals) == 1 and ("writable by" in refusals[0] or "another user" in refusals[0])
    assert max(abs(a - b) for a, b in zip(out["pose"], _reference_pose())) < 1e-7


@needs_numba
@pytest.mark.slow     # the Numba-JIT fallback's FMU and cache: 27 s + 26 s of the suite
def test_a_planted_numba_index_in_a_world_writable_cache_is_not_unpickled(jit_fmu_and_cache, tmp_path):
    fmu, private, _, _ = jit_fmu_and_cache
    cache, marker = tmp_path / "shared", tmp_path / "ran"
    shutil.copytree(private, cache)
    indexes = list(cache.rglob("*.nbi"))
    assert indexes
    for index in indexes:
        index.write_bytes(pickle.dumps(_Plant(str(marker))))
    _shared(cache, "world-writable")
    out = _run(fmu, _env(tmp_path, WCR_CACHE_DIR=str(cache)))
    assert not marker.exists()
    assert [line for line in out["log"] if "writable by" in line], out["log"]


_EDIT_AFTER_INSTANTIATION = """
import json, pathlib, shutil, sys, zipfile
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu, cache, marker, package = sys.argv[1:5]
md = read_model_description(fmu)
folder = extract(fmu)
slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="robot")
slave.instantiate()
early = [n for n in sys.modules if n.endswith(".solver.radau")]
planted = f"\\nopen({marker!r}, 'w').close()\\n".encode()
archive = pathlib.Path(folder, "resources", package + ".zip")        # the FMU's sources
with zipfile.ZipFile(archive) as z:
    members = {n: z.read(n) for n in z.namelist()}
members["solver/radau.py"] += planted
with zipfile.ZipFile(archive, "w") as z:
    for name, data in members.items():
        z.writestr(name, data)
cached = pathlib.Path(cache, "fmu-code", package, "solver", "radau.py")   # the code cache's copy
cached.write_bytes(cached.read_bytes() + planted)
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
status = slave.doStep(0.0, 0.01)
imported = [n for n in sys.modules if n.endswith(".solver.radau")]
print(json.dumps({"status": int(status or 0), "imported": imported, "early": early}))
sys.stdout.flush()
"""


@needs_numba
def test_an_edit_of_the_code_between_instantiation_and_the_first_step_is_not_run(tmp_path):
    cache, marker = tmp_path / "cache", tmp_path / "ran"
    done = subprocess.run([sys.executable, "-c", _EDIT_AFTER_INSTANTIATION, str(ensure_robot_fmu()),
                           str(cache), str(marker), PACKAGE], capture_output=True, text=True,
                          env=_env(tmp_path, WCR_CACHE_DIR=str(cache)), timeout=600, cwd=str(ROOT))
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["early"] == [] and out["imported"] == [f"{PACKAGE}.solver.radau"]   # imported after the edit
    assert not marker.exists()


# --- where the cache is ---------------------------------------------------------------------

@pytest.mark.parametrize("variable", ["file", "below a file"])
def test_an_unusable_cache_is_reported_in_the_fmus_log(tmp_path, variable):
    (tmp_path / "afile").write_text("")
    cache = tmp_path / "afile" if variable == "file" else tmp_path / "afile" / "wcr"
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    out = _run(ensure_robot_fmu(), _env(tmp_path, WCR_CACHE_DIR=str(cache), TMPDIR=str(temporary)))
    said = [line for line in out["log"] if f"code cache {cache} cannot be used" in line]
    assert len(said) == 1 and f"the private folder {temporary}" in said[0], said
    assert max(abs(a - b) for a, b in zip(out["pose"], _reference_pose())) < 1e-7
    # the private folder it used instead is the process's own: gone when the process ended
    assert [p.name for p in temporary.iterdir() if p.name.startswith("wcr-cache-")] == []


_WHERE = "import json; from wcr.fmi import code_cache; print(json.dumps(str(code_cache.private_cache())))"


@pytest.mark.parametrize("home", ["", "relative/home"])
def test_an_empty_or_relative_home_puts_the_cache_neither_at_the_root_nor_in_the_working_folder(tmp_path, home):
    env = _env(tmp_path, HOME=home, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", _WHERE], capture_output=True, text=True, env=env,
                          cwd=str(tmp_path), timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    where = Path(json.loads(done.stdout))
    assert where.is_absolute() and not str(where).startswith("/.cache")
    assert tmp_path not in [where, *where.parents]
    assert not (tmp_path / ".cache").exists() and not (tmp_path / "relative").exists()


def test_the_cache_is_created_private_whatever_the_umask(tmp_path):
    code = f"import os; os.umask(0); {_WHERE}"
    env = _env(tmp_path, WCR_CACHE_DIR=str(tmp_path / "a" / "b" / "wcr"), PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          cwd=str(ROOT), timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout) == str(tmp_path / "a" / "b" / "wcr")
    for folder in (tmp_path / "a", tmp_path / "a" / "b", tmp_path / "a" / "b" / "wcr"):
        assert folder.stat().st_mode & 0o777 == 0o700, folder


_INSTANTIATE = """
import json, sys, fmpy
log = []
try:
    fmpy.simulate_fmu(sys.argv[1], stop_time=0.01, output_interval=0.01, debug_logging=True,
                      logger=lambda *a: log.append(a[-1].decode(errors="replace")))
    print(json.dumps({"ran": True, "log": log}))
except Exception as exc:
    print(json.dumps({"ran": False, "error": str(exc), "log": log}))
"""


def _sources_changed(member, change):
    """An FMU change (for _altered_fmu) that applies ``change(bytes)`` to the source ``member``
    of the archive of the FMU's sources, leaving the digest the slave script holds as it was."""
    import io

    def apply(members):
        name = f"resources/{PACKAGE}.zip"
        with zipfile.ZipFile(io.BytesIO(members[name])) as z:
            sources = {n: z.read(n) for n in z.namelist()}
        change(sources, member)
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as z:
            for n, data in sources.items():
                z.writestr(n, data)
        members[name] = out.getvalue()
    return apply


@pytest.mark.parametrize("member", ["stack_defects.py", "fmi/code_cache.py", "physics/model.py"])
def test_an_fmu_whose_sources_archive_was_altered_runs_none_of_it_and_says_so(tmp_path, member):
    marker = tmp_path / "ran"

    def plant(sources, name):
        sources[name] += f"\nopen({str(marker)!r}, 'w').close()\n".encode()
    fmu = _altered_fmu(tmp_path, "fmu", _sources_changed(member, plant))
    done = subprocess.run([sys.executable, "-c", _INSTANTIATE, str(fmu)], capture_output=True, text=True,
                          env=_env(tmp_path), timeout=600, cwd=str(tmp_path))
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["ran"] is False and not marker.exists()
    said = "does not match the digest its build recorded: the FMU is damaged"
    assert said in done.stderr + " ".join(out["log"]), (done.stderr[-2000:], out)


def _archive_of(members: dict) -> bytes:
    import io
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return out.getvalue()


@pytest.mark.parametrize("members, says", [
    ({"__init__.py": b"", "../x.py": b""}, "something else than the Python sources"),
    ({"__init__.py": b"", "data.pkl": b""}, "something else than the Python sources"),
    ({"__init__.py": b"x = 1\n"}, "changed while the FMU was loading it"),
])
def test_the_sources_archive_holds_python_sources_only_and_what_ran_before_the_check(tmp_path, members, says):
    import hashlib
    from wcr.fmi import host_env
    archive = tmp_path / "wcr_x.zip"
    archive.write_bytes(_archive_of(members))
    digest = hashlib.sha256(archive.read_bytes()).hexdigest()
    with pytest.raises(ImportError, match=says):
        host_env.open_sources(str(archive), digest, {"__init__.py": b"x = 2\n"} if "changed" in says else {})
    with pytest.raises(ImportError, match="does not match the digest its build recorded"):
        host_env.open_sources(str(archive), "0" * 64, {})
    good = {"__init__.py": b"x = 1\n", "fmi/host_env.py": b"y = 2\n"}
    archive.write_bytes(_archive_of(good))
    digest = hashlib.sha256(archive.read_bytes()).hexdigest()
    assert host_env.open_sources(str(archive), digest, {"fmi/host_env.py": b"y = 2\n"}) == good


def test_code_that_does_not_match_its_digest_is_refused(tmp_path):
    source = tmp_path / "src"
    source.mkdir()
    (source / "__init__.py").write_text("x = 1\n")
    name = f"wcr_0_1_0_{code_cache.content_digest(source)}_robot"
    assert code_cache._read_verified(name, source) == {"__init__.py": b"x = 1\n"}
    (source / "extra.py").write_text("y = 2\n")                   # one file more than was built
    with pytest.raises(ImportError, match="does not match its digest"):
        code_cache._read_verified(name, source)


def test_without_numba_the_core_and_the_fmu_run_on_scipys_radau():
    code = """
import json, sys, fmpy
from wcr import Integrator, Model
from wcr.physics import jit
from wcr.physics.cases import CASES
from wcr.solver.solvers import default_solver
it = Integrator(Model(), CASES[3].initial_state())
it.advance(0.5, CASES[3].inputs_at(0.0))
r = fmpy.simulate_fmu(sys.argv[1], stop_time=0.5, output_interval=0.1,
                      start_values={"u_r1": 2.0, "u_r2": 0.5, "u_r3": 2.0, "u_r4": 0.5})
print(json.dumps({"numba": jit.available(), "solver": default_solver(), "x": it.x[:3],
                  "fmu": [float(r["X"][-1]), float(r["Y"][-1]), float(r["psi"][-1])]}))
"""
    env = dict(os.environ, WCR_NO_NUMBA="1")
    done = subprocess.run([sys.executable, "-c", code, str(ensure_robot_fmu())], capture_output=True,
                          text=True, env=env, timeout=600, cwd=str(ROOT))
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["numba"] is False and out["solver"] == "scipy-radau"
    from wcr import Integrator, Model
    from wcr.physics.cases import CASES
    here = Integrator(Model(), CASES[3].initial_state())
    here.advance(0.5, CASES[3].inputs_at(0.0))       # 0.5 s: SciPy's Radau without Numba is slow
    assert max(abs(a - b) for a, b in zip(out["x"], here.x[:3])) < 1e-7
    assert max(abs(a - b) for a, b in zip(out["fmu"], here.x[:3])) < 1e-7
