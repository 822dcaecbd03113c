"""Where the compiled model comes from: an FMU's code is copied once to a per-user folder, so a new
process loads the compiled model from Numba's cache instead of compiling it (about 15 s); without
Numba everything still runs, on SciPy's Radau."""
import json
import os
import subprocess
import sys

import pytest

from wcr.fmi import code_cache
from wcr.physics import jit
from wcr.physics.cases import CASES
from wcr.fmi.runner import ensure_robot_fmu


def _package(tmp_path, text="x = 1\n"):
    source = tmp_path / "src"
    source.mkdir()
    (source / "__init__.py").write_text(text)
    (source / "model.py").write_text("y = 2\n")
    return f"wcr_0_1_0_{code_cache.content_digest(source)}_robot", source


def test_an_fmus_code_is_copied_once_and_an_altered_copy_is_replaced(tmp_path, monkeypatch):
    monkeypatch.setenv("WCR_CACHE_DIR", str(tmp_path / "cache"))
    name, source = _package(tmp_path)
    home = code_cache._stable_copy(name, source)
    assert home == tmp_path / "cache" / "fmu-code" / name
    assert (home / "model.py").read_text() == "y = 2\n"
    stamp = (home / "model.py").stat().st_mtime_ns
    assert code_cache._stable_copy(name, source) == home          # reused, not copied again
    assert (home / "model.py").stat().st_mtime_ns == stamp
    (home / "model.py").write_text("y = 3\n")                      # altered or half-written
    assert code_cache._stable_copy(name, source) == home
    assert (home / "model.py").read_text() == "y = 2\n"


def test_code_that_does_not_match_its_digest_is_not_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("WCR_CACHE_DIR", str(tmp_path / "cache"))
    name, source = _package(tmp_path)
    (source / "model.py").write_text("y = 4\n")                    # content no longer matches name
    assert code_cache._stable_copy(name, source) is None


_CHILD = """
import json, sys, fmpy
fmpy.simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=0.1)
radau = next(m for n, m in sys.modules.items() if n.startswith("wcr_") and n.endswith(".radau"))
print(json.dumps({"file": radau.__file__, "misses": sum(radau.step.stats.cache_misses.values())
                  + sum(radau.observe.stats.cache_misses.values()),
                  "hits": sum(radau.step.stats.cache_hits.values())}))
"""


@pytest.mark.skipif(not jit.available(), reason="needs Numba")
def test_a_new_process_loads_the_fmus_compiled_model_from_the_cache():
    fmu = str(ensure_robot_fmu())
    runs = []
    for _ in range(2):       # the first may compile (a new build), the second must not
        done = subprocess.run([sys.executable, "-c", _CHILD, fmu], capture_output=True, text=True,
                              timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        runs.append(json.loads(done.stdout.splitlines()[-1]))
    assert str(code_cache.cache_dir()) in runs[1]["file"]           # not the unpacked FMU's folder
    assert runs[1]["misses"] == 0 and runs[1]["hits"] >= 1


def test_without_numba_the_core_and_the_fmu_run_on_scipys_radau():
    code = """
import json, sys, fmpy
from wcr import Integrator, Model
from wcr.physics import jit
from wcr.physics.cases import CASES
from wcr.solver.solvers import default_solver
it = Integrator(Model(), CASES[3].initial_state())
it.advance(2.0, CASES[3].inputs_at(0.0))
r = fmpy.simulate_fmu(sys.argv[1], stop_time=2.0, output_interval=0.1,
                      start_values={"u_r1": 2.0, "u_r2": 0.5, "u_r3": 2.0, "u_r4": 0.5})
print(json.dumps({"numba": jit.available(), "solver": default_solver(), "x": it.x[:3],
                  "fmu": [float(r["X"][-1]), float(r["Y"][-1]), float(r["psi"][-1])]}))
"""
    env = dict(os.environ, WCR_NO_NUMBA="1")
    done = subprocess.run([sys.executable, "-c", code, str(ensure_robot_fmu())], capture_output=True,
                          text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["numba"] is False and out["solver"] == "scipy-radau"
    from wcr import Integrator, Model
    here = Integrator(Model(), CASES[3].initial_state())
    here.advance(2.0, CASES[3].inputs_at(0.0))
    assert max(abs(a - b) for a, b in zip(out["x"], here.x[:3])) < 1e-7
    assert max(abs(a - b) for a, b in zip(out["fmu"], here.x[:3])) < 1e-7
