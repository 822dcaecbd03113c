"""The integrator's contract: cut-independence, exact save/restore, input-noise tolerance."""
import pickle

import numpy as np
import pytest

from wcr import InputError, Integrator, Model
from wcr.physics.cases import CASES
from wcr.physics import jit
from wcr.solver.solvers import lsoda_is_reentrant

SOLVERS_HERE = (["radau"] if jit.available() else []) + ["scipy-radau"] + \
    (["lsoda"] if lsoda_is_reentrant() else [])

U3 = CASES[3].inputs_at(0.0)


def test_twenty_seconds_in_one_call_equals_twenty_thousand_calls_of_one_millisecond():
    one = Integrator(Model(), CASES[3].initial_state())
    one.advance(20.0, U3)
    many = Integrator(Model(), CASES[3].initial_state())
    for k in range(1, 20001):
        many.advance(k * 1e-3, U3)
    assert many.t == pytest.approx(20.0, abs=1e-9)
    assert max(abs(a - b) for a, b in zip(one.x[:2], many.x[:2])) < 1e-6
    assert one.steps == many.steps                  # the same internal steps, only read more often


def test_restoring_a_saved_state_reproduces_the_continuation_bit_for_bit():
    it = Integrator(Model(), CASES[3].initial_state())
    it.advance(3.0, U3)
    saved = pickle.loads(pickle.dumps(it.get_state()))
    first = [it.advance(3.0 + 0.1 * k, U3) for k in range(1, 11)]
    it.set_state(saved)
    again = [it.advance(3.0 + 0.1 * k, U3) for k in range(1, 11)]
    assert first == again


def test_restored_state_works_in_a_fresh_integrator():
    a = Integrator(Model(), CASES[3].initial_state())
    a.advance(2.0, U3)
    b = Integrator(Model(), [0.0] * 10)
    b.set_state(a.get_state())
    assert a.advance(4.0, U3) == b.advance(4.0, U3)


def test_last_digit_noise_on_an_input_does_not_restart_the_solver():
    it = Integrator(Model(), CASES[3].initial_state())
    it.advance(1.0, U3)
    assert it.restarts == 1
    noisy = tuple(v * (1 + 2e-16) for v in U3)
    it.advance(1.1, noisy)
    assert it.restarts == 1
    it.advance(1.2, (2.0, 0.6, 2.0, 0.5, 51.5))     # a real change does restart
    assert it.restarts == 2


def test_going_back_in_time_is_refused_and_changes_nothing():
    it = Integrator(Model(), CASES[1].initial_state())
    it.advance(1.0, CASES[1].inputs_at(0.0))
    x = it.x
    with pytest.raises(InputError, match="must not go backwards"):
        it.advance(0.5, CASES[1].inputs_at(0.0))
    assert it.t == 1.0 and it.x == x


def test_radau_interpolation_matches_scipys_own_dense_output():
    from wcr.solver.integrator import from_modal
    it = Integrator(Model(), CASES[3].initial_state(), solver="scipy-radau")
    it.advance(1.0, U3)
    s = it._solver._s
    for t in np.linspace(s.t_old, s.t, 7):
        np.testing.assert_allclose(it._interpolate(t), from_modal(s.sol(t)), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("solver", SOLVERS_HERE)
def test_both_solvers_keep_the_contract(solver):
    # cut independence, exact restore, exact symmetry, agreement with the other solver
    one = Integrator(Model(), CASES[3].initial_state(), solver=solver)
    one.advance(5.0, U3)
    many = Integrator(Model(), CASES[3].initial_state(), solver=solver)
    for k in range(1, 5001):
        many.advance(k * 1e-3, U3)
    assert max(abs(a - b) for a, b in zip(one.x[:3], many.x[:3])) < 1e-9
    saved = pickle.loads(pickle.dumps(many.get_state()))
    first = [many.advance(5.0 + 0.1 * k, U3) for k in range(1, 6)]
    many.set_state(saved)
    assert [many.advance(5.0 + 0.1 * k, U3) for k in range(1, 6)] == first
    sym = Integrator(Model(), [0.0] * 10, solver=solver)
    sym.advance(3.0, (0.5, 0.5, 0.5, 0.5, 51.5))
    assert sym.x[1] == sym.x[2] == sym.x[4] == sym.x[5] == 0.0
    reference = Integrator(Model(), CASES[3].initial_state(), rtol=1e-10, solver="scipy-radau")
    reference.advance(5.0, U3)
    assert max(abs(a - b) for a, b in zip(one.x[:3], reference.x[:3])) < 1e-5


@pytest.mark.skipif("lsoda" not in SOLVERS_HERE, reason="needs SciPy's C LSODA")
def test_python_evaluation_of_lsodas_interpolant_equals_lsodas_own():
    it = Integrator(Model(), CASES[3].initial_state(), solver="lsoda")
    worst = 0.0
    for T in np.linspace(0.01, 3.0, 40):
        it.advance(T, U3)
        s = it._solver
        o = s._ode
        for t in np.linspace(s._t_prev, s.t, 4):
            ours = s.interpolate(t)
            o.t = s._t_prev
            theirs = o.integrate(t).tolist()
            o._y, o.t = np.array(s.y), s.t
            worst = max(worst, max(abs(a - b) / (1 + abs(b)) for a, b in zip(ours, theirs)))
    assert worst <= 1e-14
