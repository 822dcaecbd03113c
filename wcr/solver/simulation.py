"""Running the core (no FMU) over a case or any piecewise-constant input schedule."""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ..physics.cases import Case
from .integrator import Integrator
from ..physics.model import OUTPUT_NAMES, Model, full_inputs
from ..physics.parameters import INPUT_NAMES, Parameters, STATE_NAMES

#: Column names of a result: time, state, the model's outputs, inputs.
RESULT_COLUMNS = ("time", *STATE_NAMES, *OUTPUT_NAMES, *INPUT_NAMES)


def output_grid(stop_time: float, interval: float, start_time: float = 0.0) -> np.ndarray:
    """Communication points start, start+h, ..., stop (as an FMI master computes them)."""
    n = int(round((stop_time - start_time) / interval))
    return start_time + interval * np.arange(n + 1)


def simulate(inputs: Callable[[float], Sequence[float]], x0: Sequence[float], times: Sequence[float],
             parameters: Parameters | None = None, paper_signs: bool = False,
             rtol: float = 1e-6, solver: str | None = None) -> np.ndarray:
    """Simulate with inputs(t_k) held over each [t_k, t_k+1); one row per time (RESULT_COLUMNS).
    ``inputs(t)`` gives (u_r1..u_r4, F_a, F_dX, F_dY), or the first five (no external force).

    Raises the integrator's exceptions (LiftOff, Divergence); the partial result is attached to
    the exception as ``exc.result``. ``solver`` names one of solvers.SOLVERS (default: the
    fastest available).
    """
    integrator = Integrator(Model(parameters, paper_signs), x0, times[0], rtol, solver)
    rows = []

    def record(t, u):
        if u == integrator.u:
            values = integrator.published()
        else:                       # the last row: outputs with the inputs at the stop time
            values = (*integrator.x, *integrator.model.evaluate(integrator.x, u).outputs())
        rows.append((t, *values, *u))

    def inputs_at(t):
        return tuple(full_inputs(tuple(inputs(t))))

    u = inputs_at(times[0])
    integrator.advance(times[0], u)
    record(times[0], u)
    for t_prev, t in zip(times[:-1], times[1:]):
        u = inputs_at(t_prev)
        try:
            integrator.advance(t, u)
        except Exception as exc:
            exc.result = np.array(rows)
            raise
        record(t, inputs_at(t) if t == times[-1] else u)
    return np.array(rows)


def simulate_case(case: Case, interval: float = 0.01, parameters: Parameters | None = None,
                  paper_signs: bool = False, rtol: float = 1e-6, solver: str | None = None) -> np.ndarray:
    """One of the paper's cases on a grid of ``interval`` seconds (result rows as in simulate)."""
    times = output_grid(case.stop_time, interval)
    return simulate(case.inputs_at, case.initial_state(), times, parameters, paper_signs, rtol, solver)


def column(result: np.ndarray, name: str) -> np.ndarray:
    return result[:, RESULT_COLUMNS.index(name)]
