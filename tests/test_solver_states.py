"""Saved solver states continue bit-identically, also on SciPy's Radau (issue 13, FMU states on the
SciPy solver path), and serialize as checked data; LSODA's state works in memory and its
serialization is refused naming the solver and the alternative. The FMU runs in child processes
(solver_state_scenarios.py) whose exit status is checked."""
import functools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wcr import Integrator, Model
from wcr.fmi import state_format
from wcr.physics.cases import CASES
from wcr.solver.solvers import lsoda_is_reentrant
from wcr.solver.state_fields import StateError

from fmu_helpers import guarded, robot_fmu

SCENARIOS = Path(__file__).resolve().parent / "solver_state_scenarios.py"
U3 = CASES[3].inputs_at(0.0)
TURN = (2.0, 0.6, 2.0, 0.5, 51.5)


def _controller_like(it, t0, n=12, h=0.05):
    """n steps of h from t0 with inputs changing every step (each a warm restart) and a held
    stretch; every state and the solver's step count after each."""
    out = []
    for k in range(1, n + 1):
        u = TURN if k % 4 else U3
        if k in (5, 6):
            u = U3
        out.append((it.advance(t0 + k * h, (u[0] + 0.01 * k, *u[1:])), it.steps))
    return out


def _through_bytes(state):
    return state_format.decode(state_format.encode(state))


@pytest.mark.parametrize("where", ["mid-step", "after an input change, before a step", "before the first step"])
def test_a_scipy_radau_state_read_back_from_bytes_continues_bit_identically(where):
    it = Integrator(Model(), CASES[3].initial_state(), solver="scipy-radau")
    if where != "before the first step":
        it.advance(1.03, U3)                         # the solver stepped past 1.03 s
    if where == "after an input change, before a step":
        it.advance(1.03, TURN)                       # restarted with new inputs, no step yet
    state = it.get_state()
    assert state["solver"] is (where != "before the first step")
    first = _controller_like(it, it.t)
    fields = _through_bytes(state)
    Integrator.check_state(fields, it.model)
    fresh = Integrator(Model(), [0.0] * 10, solver="scipy-radau")
    fresh.set_state(fields)
    assert _controller_like(fresh, fresh.t) == first         # states and step counts, bit for bit
    it.set_state(fields)                                      # and into the instance that went on
    assert _controller_like(it, it.t) == first


def _saved_scipy_state():
    it = Integrator(Model(), CASES[3].initial_state(), solver="scipy-radau")
    it.advance(1.03, U3)
    it.advance(1.2, TURN)
    return it, it.get_state()


@pytest.mark.parametrize("change,words", [
    (lambda f: f["solver.LU_real.piv"].__setitem__(0, 50_000_000) if f["solver.LU_real.piv"] is not None
     else f.update({"solver.LU_real.piv": np.full(10, 50_000_000, dtype=np.int64),
                    "solver.LU_real.lu": np.eye(10)}), "LU_real.piv: the LU pivots must lie in [j, 10)"),
    (lambda f: f["solver.J"].__setitem__((2, 3), np.nan), "field solver.J: its values must be finite"),
    (lambda f: f.update({"solver.h_abs": -1e-3}), "the solver's step sizes must be positive"),
    (lambda f: f.update({"solver.newton_tol": 0.5}), "not the Newton tolerance of rtol = 1e-06"),
    (lambda f: f.update({"solver.t": f["t"] - 1.0}), "does not hold the state's time"),
    (lambda f: f.update({"solver.Z": None}), "field solver.Z is none although the solver has taken a step"),
    (lambda f: f.update({"solver.y": np.zeros(9)}), "field solver.y: a float64 array of shape (9,)"),
    (lambda f: f.pop("solver.Q"), "field solver.Q is missing"),
    (lambda f: f.update({"solver.nfev": -3}), "field solver.nfev = -3: it must lie in"),
    (lambda f: f.update({"solver.extra": 1.0}), "unexpected field solver.extra"),
])
def test_a_malformed_scipy_radau_state_is_refused_by_its_check(change, words):
    it, state = _saved_scipy_state()
    fields = _through_bytes(state)
    change(fields)
    with pytest.raises(StateError) as refused:
        Integrator.check_state(fields, it.model)
    assert words in str(refused.value)


@pytest.mark.skipif(not lsoda_is_reentrant(), reason="needs SciPy's re-entrant C LSODA")
def test_an_lsoda_state_continues_exactly_in_memory_and_refuses_serialization_naming_the_alternative():
    it = Integrator(Model(), CASES[3].initial_state(), solver="lsoda")
    it.advance(1.03, U3)
    state = it.get_state()
    first = _controller_like(it, it.t)
    it.set_state(state)
    assert _controller_like(it, it.t) == first
    with pytest.raises(StateError, match=r"the FMU state of solver 'lsoda' cannot be serialized: .* use the "
                                         r"default solver \(radau\) or WCR_SOLVER=scipy-radau"):
        state_format.encode(state)


# --- the FMU on the SciPy path --------------------------------------------------------------------

@functools.lru_cache(maxsize=None)
def run(name, solver):
    out = subprocess.run([sys.executable, str(SCENARIOS), name, solver], capture_output=True, text=True,
                         timeout=600, cwd=SCENARIOS.parent.parent)
    assert out.returncode == 0, f"host process died ({out.returncode}): {out.stderr[-3000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_fmu_states_on_scipys_radau_serialize_and_continue_bit_identically():
    r = run("round_trip", "scipy-radau")
    assert r["solver"] == "scipy-radau"
    assert r["size"] > 0 and r["serialize_message"] == ""
    assert r["in_memory"] == r["first"] and r["from_bytes"] == r["first"]
    assert r["other_instance"] == r["first"]          # a second instance fed the bytes goes on alike
    assert r["statuses"] == [0] * len(r["statuses"])


def test_fmu_state_bytes_of_scipys_radau_with_bad_pivots_are_refused_and_nothing_applied():
    r = run("round_trip", "scipy-radau")
    assert "setFMUstate refused: the serialized state" not in r["bad_pivots_message"]
    assert "LU_real.piv: the LU pivots must lie in [j, 10)" in r["bad_pivots_message"]
    call, step = (3, 0) if guarded(robot_fmu()) else (0, 2)    # at the call through the FMU's guard
    assert r["bad_pivots_set"] == call
    assert r["bad_pivots_step"] == step and r["after_bad_pivots"] == r["first"]


@pytest.mark.skipif(not lsoda_is_reentrant(), reason="needs SciPy's re-entrant C LSODA")
def test_fmu_states_on_lsoda_work_in_memory_and_their_serialization_is_refused_with_the_alternative():
    r = run("round_trip", "lsoda")
    assert r["solver"] == "lsoda"
    assert r["in_memory"] == r["first"] and r["statuses"] == [0] * len(r["statuses"])
    call, step = (3, 0) if guarded(robot_fmu()) else (0, 2)    # at the call through the FMU's guard
    assert r["size"] == 0 and r["serialize_status"] == call
    assert r["step_after_serialize"] == step                     # the refusal reaches the master
    assert ("serializeFMUstate refused: the FMU state of solver 'lsoda' cannot be serialized" in r["serialize_message"]
            and "WCR_SOLVER=scipy-radau" in r["serialize_message"])


def test_random_fmi_call_sequences_on_scipys_radau_never_kill_the_host_and_every_ok_step_matches_a_replay():
    """fmi_state_machine.py (FMU states got, set, serialized, truncated, replaced by random bytes
    among random calls) on the SciPy path, in a child process: 40 sequences of up to 60 calls
    (about 15 s on a quiet machine; the Numba path's test in test_fmu_hardening draws its own),
    derandomized."""
    import os
    out = subprocess.run([sys.executable, str(SCENARIOS.parent / "fmi_state_machine.py"), "40"],
                         capture_output=True, text=True, timeout=1800, cwd=SCENARIOS.parent.parent,
                         env={**os.environ, "WCR_SOLVER": "scipy-radau"})
    assert out.returncode == 0, f"exit status {out.returncode}: {out.stdout[-3000:]} {out.stderr[-3000:]}"
    totals = json.loads(out.stdout.strip().splitlines()[-1])
    assert totals["sequences"] >= 40 and totals["ok_steps"] > 20
