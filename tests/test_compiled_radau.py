"""The compiled Radau IIA (wcr/radau.py) against its closed forms and against SciPy's Radau,
which implements the same method and step-size control in Python."""
import math

import numpy as np
import pytest

from wcr import Integrator, Model
from wcr.physics import jit
from wcr.solver import radau
from wcr.physics.cases import CASES

pytestmark = pytest.mark.skipif(not jit.available(), reason="needs Numba")


def test_method_constants_equal_hairer_wanners_closed_forms():
    s6 = math.sqrt(6)
    np.testing.assert_allclose(radau.E, [(-13 - 7 * s6) / 3, (-13 + 7 * s6) / 3, -1 / 3], rtol=1e-13)
    assert radau.MU_REAL == pytest.approx(3 + 3 ** (2 / 3) - 3 ** (1 / 3), rel=1e-14)
    mu = 3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3)) - 0.5j * (3 ** (5 / 6) + 3 ** (7 / 6))
    assert abs(radau.MU_COMPLEX - mu) < 1e-13
    # The dense output reproduces the stage values at the nodes and 0 at the step's start.
    for i, c in enumerate(radau.C):
        np.testing.assert_allclose([sum(radau.P[m, j] * c ** (j + 1) for j in range(3)) for m in range(3)],
                                   np.eye(3)[i], atol=1e-13)


def test_lu_solve_of_a_complex_system_matches_numpy():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(10, 10)) + 1j * rng.normal(size=(10, 10))
    b = rng.normal(size=10) + 1j * rng.normal(size=10)
    LU, piv, x = A.copy(), np.zeros(10, dtype=np.int64), b.copy()
    jit.available()                           # registers the helpers with Numba
    import numba
    numba.njit(lambda A, piv, b: (radau.lu_factor(A, piv), radau.lu_solve(A, piv, b)))(LU, piv, x)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)


def _run(case, solver, interval=0.1):
    it = Integrator(Model(), case.initial_state(), solver=solver)
    t = 0.0
    for k in range(1, round(case.stop_time / interval) + 1):
        it.advance(k * interval, case.inputs_at(t))
        t = k * interval
    return it


@pytest.mark.parametrize("n", sorted(CASES))
def test_compiled_radau_takes_scipys_steps_and_reaches_the_same_pose(n):
    compiled = _run(CASES[n], "radau")
    scipy = _run(CASES[n], "scipy-radau")
    # Same method and control: the step counts differ only where round-off tips a decision.
    assert abs(compiled.steps - scipy.steps) <= 0.03 * scipy.steps
    assert max(abs(a - b) for a, b in zip(compiled.x[:3], scipy.x[:3])) < 1e-7


def test_published_outputs_of_the_compiled_path_equal_the_python_model():
    it = _run(CASES[3], "radau", interval=0.37)
    compiled = it.published()
    python = [*it.x, *it.model.evaluate(it.x, it.u).outputs()]
    np.testing.assert_allclose(compiled, python, rtol=1e-13, atol=1e-13)


def test_paper_signs_variant_runs_compiled_and_diverges_as_in_python():
    from wcr.solver.integrator import Divergence
    times = {}
    for solver in ("radau", "scipy-radau"):
        it = Integrator(Model(paper_signs=True), CASES[3].initial_state(), solver=solver)
        with pytest.raises(Divergence) as e:
            it.advance(1.0, CASES[3].inputs_at(0.0))
        times[solver] = e.value.time
    assert times["radau"] == pytest.approx(times["scipy-radau"], abs=1e-4)


def _outcome(make, drive, stepwise, monkeypatch):
    """What ``drive(integrator)`` leaves (its state, steps and outputs, or the exception it raised
    with its time and state), with the solver's steps made one Python call each (``stepwise``:
    the solver's compiled ``advance`` hidden) or by ``advance``."""
    from wcr.solver.solvers import CompiledRadauSolver
    with monkeypatch.context() as m:
        if stepwise:
            m.setattr(CompiledRadauSolver, "advance", None)
        it = make()
        try:
            drive(it)
            return ("ran", it.t, it.x, it.steps, it.published())
        except Exception as exc:                   # LiftOff, Divergence, TooStiff
            return (type(exc).__name__, str(exc), exc.time, tuple(exc.state), it.t, it.x, it.steps)


def _bits(value):
    return repr(value)                             # repr of floats is exact


@pytest.mark.skipif(not jit.available() and radau.compiled() is None, reason="needs the compiled Radau")
@pytest.mark.parametrize("scenario", ["case 1 at 10 ms", "case 3 at 37 ms", "lift-off", "paper signs",
                                      "work bound", "new inputs each step"])
def test_the_solvers_steps_in_one_compiled_call_are_the_step_by_step_loops_to_the_bit(scenario, monkeypatch):
    # Integrator.advance_lazily takes the solver's steps up to the next communication point in one
    # compiled call (radau.advance: step, then valid_at_end, each time); the loop it replaces made
    # one Python call per step. Both, from the same start: the same state, step count and outputs,
    # bit for bit, and the same violation located at the same time, or the same work bound hit.
    from wcr.physics.parameters import Parameters
    P = Parameters()
    if scenario == "case 1 at 10 ms":
        make = lambda: Integrator(Model(), CASES[1].initial_state(), solver="radau")
        drive = lambda it: [it.advance_lazily(0.01 * k, CASES[1].inputs_at(0.01 * k - 0.005)) for k in range(1, 2001)]
    elif scenario == "case 3 at 37 ms":
        make = lambda: Integrator(Model(), CASES[3].initial_state(), solver="radau")
        drive = lambda it: [it.advance(0.037 * k, CASES[3].inputs_at(0.0)) for k in range(1, 541)]
    elif scenario == "lift-off":
        make = lambda: Integrator(Model(P.replace(H=0.5)), [0.0] * 10, solver="radau")
        drive = lambda it: it.advance(1.0, (2.0, 2.0, 2.0, 2.0, 51.5))
    elif scenario == "paper signs":
        make = lambda: Integrator(Model(paper_signs=True), CASES[3].initial_state(), solver="radau")
        drive = lambda it: it.advance(1.0, CASES[3].inputs_at(0.0))
    elif scenario == "work bound":
        def make():
            it = Integrator(Model(), CASES[3].initial_state(), solver="radau")
            it.max_steps, it.max_step_rate = 7, 0.0
            return it
        drive = lambda it: it.advance(20.0, CASES[3].inputs_at(0.0))
    else:
        make = lambda: Integrator(Model(), CASES[3].initial_state(), solver="radau")
        drive = lambda it: [it.advance(0.05 * k, (2.0 + 0.01 * (k % 3), 0.5, 2.0, 0.5, 51.5)) for k in range(1, 201)]
    stepwise = _outcome(make, drive, True, monkeypatch)
    at_once = _outcome(make, drive, False, monkeypatch)
    assert _bits(at_once) == _bits(stepwise)
    expected = {"lift-off": "LiftOff", "paper signs": "Divergence", "work bound": "TooStiff"}.get(scenario, "ran")
    assert at_once[0] == expected, at_once[:2]


def _drive_with_looks(model, h, changes, looks, saves, look):
    """What an integrator gives at each of 400 communication points h apart, inputs switched at
    ``changes`` ({point: inputs}), its state saved and restored into a new integrator at
    ``saves``, with the solver asked to take its next steps ahead (``look``) where ``looks``
    says so: the published values at each point and the step count, or the exception raised."""
    from wcr.solver.integrator import Integrator as I
    it = I(model, CASES[3].initial_state(), solver="radau")
    u = changes.get(0, CASES[3].inputs_at(0.0))
    rows = []
    try:
        for k in range(1, 401):
            u = changes.get(k, u)
            it.advance_lazily(h * k, u)
            if look and looks[k % len(looks)]:
                it._solver.look_ahead(it._sliding_limit())
            if k in saves:
                state = it.get_state()
                it = I(model, CASES[3].initial_state(), solver="radau")
                it.set_state(state)
            rows.append((it.t, tuple(it.published()), it.steps))
        return ("ran", rows)
    except Exception as exc:                       # LiftOff, Divergence
        return (type(exc).__name__, str(exc), exc.time, tuple(exc.state), rows)


@pytest.mark.skipif(not jit.available() and radau.compiled() is None, reason="needs the compiled Radau")
def test_the_steps_the_solver_takes_ahead_change_nothing_the_integrator_gives():
    # CompiledRadauSolver.look_ahead takes the solver's next steps before they are asked for (the
    # robot FMU then answers more steps of the master in its C guard); advance takes them from
    # there. Generated schedules (communication step, input switches, where it looks ahead, FMU
    # states saved and restored, a model that lifts off): every published value, the time and
    # the step count at every point, or the violation and where it was found, are those of the
    # same run without looking ahead, bit for bit.
    from hypothesis import HealthCheck, given, settings, strategies as st
    from wcr.physics.parameters import Parameters
    torques = st.sampled_from([(0.5, 0.5, 0.5, 0.5, 51.5), (-0.5, -0.5, -0.5, -0.5, 51.5),
                               (1.0, -0.2, 1.0, -0.2, 51.5), (0.0, 0.0, 0.0, 0.0, 60.0)])
    lifting = Model(Parameters().replace(H=0.5))

    @settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(h=st.sampled_from([0.004, 0.01, 0.037, 0.1]),
           changes=st.dictionaries(st.integers(0, 400), torques, max_size=4),
           looks=st.lists(st.booleans(), min_size=1, max_size=40),
           saves=st.sets(st.integers(1, 400), max_size=3), lift=st.booleans())
    def check(h, changes, looks, saves, lift):
        model = lifting if lift else Model()
        if lift:
            changes = {**changes, 0: (2.0, 2.0, 2.0, 2.0, 51.5)}
        ahead = _drive_with_looks(model, h, changes, looks, saves, True)
        plain = _drive_with_looks(model, h, changes, looks, saves, False)
        assert _bits(ahead) == _bits(plain)

    check()
    # and the solver did take steps ahead that advance then took (not a test that cannot fail)
    it = Integrator(Model(), CASES[3].initial_state(), solver="radau")
    for k in range(1, 60):
        it.advance_lazily(0.01 * k, CASES[3].inputs_at(0.0))
        it._solver.look_ahead(it._sliding_limit())
    s = it._solver
    assert s.horizon > s.t and s._have - s._at - 1 >= 2
