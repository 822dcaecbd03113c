"""Advancing the robot's state over communication intervals with the inputs held constant.

Method: SciPy's Radau IIA (order 5, L-stable), kept alive across intervals and stepping freely
past the requested time; the state at the end of an interval is read from its collocation
polynomial. So the trajectory does not depend on how the interval is cut: 20 s in one call and
20,000 calls of 1 ms give the same internal steps.

Why Radau (measured on the paper's three cases, 20 s, rtol 1e-6, against rtol 1e-11):
    Radau  250-320 steps, 0.16 s, pose error 4e-10 .. 6e-9 m
    BDF    460-630 steps, 0.10 s, pose error 5e-8  .. 1.1e-5 m
    LSODA  890-1190 steps, 0.03-0.05 s, pose error 2e-8 .. 8e-6 m
The slip modes are stiff (time constants 70-370 us), so an explicit method is stability-bound.
Radau is the only one whose error stays well inside the tolerance on every case (the others
exceed 1e-5 m at rtol 1e-6 on Case 3), and, unlike LSODA, its whole state is plain Python and
NumPy objects: it can be saved, restored and serialised exactly, and any number of independent
instances can live in one process.
"""
from __future__ import annotations

import copy
import math
import types
from typing import Sequence

import numpy as np
from scipy.integrate import Radau

from .model import Model
from .parameters import INPUT_NAMES, STATE_NAMES, WHEELS

#: Absolute tolerance per unit of relative tolerance (m, m/s, rad, rad/s alike). A smaller floor
#: (1e-3 was tried) lets round-off in the small modal components stall Newton's iteration at tight
#: tolerances (measured: 50,000 steps instead of 1,300 on Case 2 at rtol 1e-10).
ATOL_PER_RTOL = 1.0
#: Lateral sliding speed, m/s, past which the paper-signs variant is declared diverged. Its
#: printed lateral friction pushes along the sliding, so once a contact slides sideways the
#: robot accelerates sideways without bound (about 26 m/s2 once friction saturates). 1 m/s is
#: ten times the robot's driven speeds in the paper; the growth is exponential (about 900 1/s)
#: until then, so the reported time hardly depends on this choice. The consistent model's friction
#: always opposes sliding and is not subject to this limit.
PAPER_SLIDING_LIMIT = 1.0
#: Relative step and smallest scale of the finite-difference Jacobian.
JACOBIAN_STEP = 1.5e-8
JACOBIAN_SCALE = 1e-2
#: Input changes at or below this relative size are taken as interpolation noise, not a new input.
INPUT_NOISE = 1e-12


class ModelInvalid(RuntimeError):
    """The model cannot go on from here. ``time`` is when, ``state`` the last valid state."""

    def __init__(self, message: str, time: float, state: Sequence[float]):
        super().__init__(message)
        self.time = time
        self.state = tuple(state)


class LiftOff(ModelInvalid):
    """A normal force fell to zero: a wheel left the wall and the four-contact model is void.

    ``wheels`` are the 1-based numbers of the wheels whose normal force is not positive.
    """

    def __init__(self, time: float, wheels: Sequence[int], normal_forces: Sequence[float],
                 state: Sequence[float]):
        names = " and ".join(f"wheel {i} ({WHEELS[i - 1]}, F_N{i} = {normal_forces[i - 1]:.3g} N)"
                             for i in wheels)
        super().__init__(f"{names} lifted off the wall at t = {time:.9g} s: the model assumes "
                         "all four wheels touch the wall", time, state)
        self.wheels = tuple(wheels)
        self.normal_forces = tuple(normal_forces)


class Divergence(ModelInvalid):
    """The solution stopped being finite or the solver could not continue."""


class InputError(ValueError):
    """An input or a step request that cannot be integrated; nothing was changed."""


def check_inputs(u: Sequence[float]) -> tuple:
    """The inputs as a tuple of floats, or :class:`InputError` saying which one is wrong."""
    if len(u) != len(INPUT_NAMES):
        raise InputError(f"expected {len(INPUT_NAMES)} inputs {INPUT_NAMES}, got {len(u)}")
    values = tuple(float(v) for v in u)
    for name, v in zip(INPUT_NAMES, values):
        if not math.isfinite(v):
            raise InputError(f"{name} = {v}: inputs must be finite")
    F_a = values[4]
    if not F_a > 0:
        raise InputError(f"F_a = {F_a:g} N: the adhesion force must be positive "
                         "(it presses the robot to the wall)")
    return values


def check_state(x: Sequence[float]) -> tuple:
    if len(x) != len(STATE_NAMES):
        raise InputError(f"expected {len(STATE_NAMES)} state values {STATE_NAMES}, got {len(x)}")
    values = tuple(float(v) for v in x)
    for name, v in zip(STATE_NAMES, values):
        if not math.isfinite(v):
            raise InputError(f"{name}_start = {v}: the initial state must be finite")
    return values


# The solver works in the modal coordinates of the robot's left-right mirror symmetry: first the
# components a mirror leaves alone (X, v_x, the mean wheel speed, front minus rear), then those it
# flips (Y, psi, v_y, omega, left minus right, the cross term). At a mirror-symmetric state the
# Jacobian is then block triangular with an exactly zero lower-left block, so Newton's corrections
# keep the flipped components exactly zero: symmetric torques give exactly Y = psi = omega = 0,
# not round-off noise. The map is exact where the flipped components vanish.

def to_modal(x: Sequence[float]) -> list:
    X, Y, psi, v_x, v_y, omega, w1, w2, w3, w4 = x
    return [X, v_x, 0.25 * (w1 + w2 + w3 + w4), 0.25 * (w1 + w2 - w3 - w4),
            Y, psi, v_y, omega, 0.25 * (w1 - w2 + w3 - w4), 0.25 * (w1 - w2 - w3 + w4)]


def from_modal(z: Sequence[float]) -> list:
    X, v_x, mean, front, Y, psi, v_y, omega, left, cross = z
    return [X, Y, psi, v_x, v_y, omega,
            mean + left + front + cross, mean - left + front - cross,
            mean + left - front - cross, mean - left - front + cross]


def _same_inputs(a: tuple, b: tuple) -> bool:
    return all(abs(x - y) <= INPUT_NOISE * max(1.0, abs(x)) for x, y in zip(a, b))


class Integrator:
    """The robot's state ``x`` at time ``t``, advanced by :meth:`advance` with inputs held.

    Errors never corrupt it: after an exception, ``t`` and ``x`` are those of the last successful
    :meth:`advance`, and the next call starts the solver afresh from there.
    """

    def __init__(self, model: Model, x0: Sequence[float], t0: float = 0.0, rtol: float = 1e-6):
        self.model = model
        self.t = float(t0)
        self.x = check_state(x0)
        self.u: tuple | None = None
        self.rtol = rtol
        self._solver: Radau | None = None
        self._interpolant = None        # (t_old, h, y_old, Q rows) of the last solver step
        self.steps = 0                  # solver steps taken, for diagnostics and benchmarks

    @property
    def rtol(self) -> float:
        return self._rtol

    @rtol.setter
    def rtol(self, value: float) -> None:
        value = float(value)
        if not (math.isfinite(value) and 1e-13 <= value <= 1e-2):
            raise InputError(f"rtol = {value}: the relative tolerance must lie in [1e-13, 1e-2]")
        self._rtol = value
        self._solver = None

    # --- the solver ---------------------------------------------------------------------

    def _start(self, u: tuple) -> None:
        model = self.model

        def f(z):
            return to_modal(model.evaluate(from_modal(z), u).derivatives)

        def rhs(t, z):
            return f(z.tolist())

        def jacobian(t, z):
            # Forward differences in pure Python. SciPy's adaptive num_jac grows its step without
            # bound on columns with no effect (X, Y) and then returns poor columns (measured:
            # 4,700 steps instead of 250 on Case 2); a fixed relative step is accurate here.
            z = z.tolist()
            f0 = f(z)
            columns = []
            for j, zj in enumerate(z):
                zp = list(z)
                zp[j] = zj + JACOBIAN_STEP * max(abs(zj), JACOBIAN_SCALE)
                h = zp[j] - zj
                columns.append([(a - b) / h for a, b in zip(f(zp), f0)])
            return np.array(columns).T

        self.u = u
        z0 = to_modal(self.x)
        self._solver = Radau(rhs, self.t, np.array(z0), math.inf, rtol=self.rtol,
                             atol=self._atol(z0), jac=jacobian)
        self._interpolant = None

    def _atol(self, z) -> np.ndarray:
        """Absolute tolerances of the modal components.

        The wheel-difference components are resolved only to the round-off of the wheel speeds
        themselves, so their tolerance follows the wheel speeds' size, as it would in the wheels'
        own coordinates; the rest are rtol times one SI unit.
        """
        wheels = max(1.0, abs(z[2]) + abs(z[3]) + abs(z[8]) + abs(z[9]))
        atol = self.rtol * ATOL_PER_RTOL
        return np.array([atol, atol, atol, atol * wheels, atol, atol, atol, atol,
                         atol * wheels, atol * wheels])

    def _step(self) -> None:
        s = self._solver
        message = s.step()
        s.atol = self._atol(s.y)
        self.steps += 1
        if s.status == "failed" or not np.all(np.isfinite(s.y)):
            state = self._interpolate(s.t_old) if s.t_old is not None else list(self.x)
            self._solver = None
            raise Divergence(f"the solution diverged at t = {float(s.t_old):.9g} s ({message or 'non-finite state'}); "
                             "last finite state: " + _describe_state(state), s.t_old, state)
        sol = s.sol
        self._interpolant = (float(sol.t_old), float(sol.h), sol.y_old.tolist(), sol.Q.tolist())

    def _interpolate(self, t: float) -> list:
        """The state at t within the last solver step, from its collocation polynomial."""
        s = self._solver
        if t == s.t:
            return from_modal(s.y.tolist())
        t_old, h, y_old, Q = self._interpolant
        a = (t - t_old) / h
        a2 = a * a
        a3 = a2 * a
        return from_modal([y0 + q0 * a + q1 * a2 + q2 * a3 for y0, (q0, q1, q2) in zip(y_old, Q)])

    def _violation(self, x: list):
        """None while the model is valid at state x, else the exception class and its details."""
        e = self.model.evaluate(x, self.u)
        if min(e.F_N) <= 0:
            return LiftOff, e
        if self.model.paper_signs and max(abs(v) for v in e.s_y) > PAPER_SLIDING_LIMIT:
            return Divergence, e
        return None

    def _check_validity(self, t_lo: float, x_lo: list) -> None:
        """Raise LiftOff or Divergence if the model is void at the solver's new point.

        The first violation inside the last step is located by bisection on its polynomial.
        """
        s = self._solver
        t_hi = float(s.t)
        found = self._violation(from_modal(s.y.tolist()))
        if found is None:
            return
        for _ in range(200):
            if t_hi - t_lo <= 4 * math.ulp(t_hi):
                break
            t_mid = 0.5 * (t_lo + t_hi)
            x_mid = self._interpolate(t_mid)
            mid = self._violation(x_mid)
            if mid is None:
                t_lo, x_lo = t_mid, x_mid
            else:
                t_hi, found = t_mid, mid
        self._solver = None
        kind, e = found
        if kind is LiftOff:
            raise LiftOff(t_hi, [i + 1 for i, f in enumerate(e.F_N) if f <= 0], e.F_N, x_lo)
        wheel = max(range(4), key=lambda i: abs(e.s_y[i])) + 1
        raise Divergence(
            f"the paper-signs variant diverged at t = {t_hi:.9g} s: wheel {wheel} slides sideways "
            f"at {abs(e.s_y[wheel - 1]):.3g} m/s (limit {PAPER_SLIDING_LIMIT:g} m/s) because the "
            "printed lateral friction pushes along the sliding instead of against it", t_hi, x_lo)

    # --- the public interface -----------------------------------------------------------

    def advance(self, t_end: float, u: Sequence[float]) -> tuple:
        """Advance from ``t`` to ``t_end`` with inputs ``u`` held; return the new state.

        Raises :class:`InputError` (nothing changed), :class:`LiftOff` or :class:`Divergence`
        (``t`` and ``x`` stay at the last valid point).
        """
        t_end = float(t_end)
        if not math.isfinite(t_end) or t_end < self.t:
            raise InputError(f"cannot advance from t = {self.t:.9g} s to t = {t_end} s: "
                             "time must be finite and must not go backwards")
        u = check_inputs(u)
        if self._solver is None or not _same_inputs(u, self.u):
            if t_end == self.t:
                self.u = u
                return self.x
            self._start(u)
        s = self._solver
        if s.t == self.t:
            self._check_validity(self.t, list(self.x))
        while s.t < t_end:
            t_lo, x_lo = float(s.t), from_modal(s.y.tolist())
            self._step()
            self._check_validity(t_lo, x_lo)
        x = self._interpolate(t_end)
        self.t, self.x = t_end, tuple(x)
        return self.x

    def evaluate(self):
        """The model's outputs (slips, forces, accelerations) at the current state and inputs."""
        return self.model.evaluate(self.x, self.u)

    # --- saving and restoring -------------------------------------------------------------

    def get_state(self) -> dict:
        """A deep copy of everything that determines the continuation (picklable)."""
        solver = None
        if self._solver is not None:
            # Everything but the solver's bound functions (which close over this integrator);
            # its dense output is data: Radau starts each Newton iteration from it.
            solver = {k: copy.deepcopy(v) for k, v in vars(self._solver).items()
                      if not isinstance(v, types.FunctionType)}
        return {"t": self.t, "x": self.x, "u": self.u, "rtol": self._rtol, "steps": self.steps,
                "solver": solver, "interpolant": copy.deepcopy(self._interpolant)}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state`; the continuation is then bit-identical."""
        self.rtol = state["rtol"]
        self.t, self.x, self.u, self.steps = state["t"], tuple(state["x"]), state["u"], state["steps"]
        self._solver = None
        if state["solver"] is not None:
            self._start(self.u)
            vars(self._solver).update(copy.deepcopy(state["solver"]))
        self._interpolant = copy.deepcopy(state["interpolant"])


def _describe_state(x: Sequence[float]) -> str:
    return ", ".join(f"{n} = {v:.6g}" for n, v in zip(STATE_NAMES, x))
