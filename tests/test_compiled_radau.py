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
