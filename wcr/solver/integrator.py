"""Advancing the robot's state over communication intervals with the inputs held constant.

Method: a stiff solver kept alive across intervals and stepping freely past the requested time;
the state at the end of an interval is read from the solver's interpolant, so the trajectory does
not depend on how a run is cut into intervals (20 s in one call and 20,000 calls of 1 ms take the
same internal steps). A change of input restarts the solver at the interval's start.

The solver (solvers.py) is Radau IIA, compiled with the model where Numba is installed (radau.py),
else SciPy's; LSODA on request. The slip modes are stiff (time constants 70-370 us), so explicit
methods are stability-bound (40,000-90,000 steps per case); BDF was also tried (as many steps as
Radau, 1.1e-5 m pose error on Case 3 at rtol 1e-6). Times: docs/performance.md.
"""
from __future__ import annotations

import math
import operator
from typing import Sequence

import numpy as np

from ..physics.modal import from_modal, to_modal
from ..physics.model import Model, full_inputs
from ..physics.parameters import INPUT_NAMES, INPUT_RANGES, INPUTS, PAPER_INPUT_COUNT, RTOL_RANGE, STATE, STATE_NAMES, STATE_RANGES, WHEELS
from . import state_fields
from .base import SolverFailure
from .state_fields import StateError
from .solvers import SOLVERS, default_solver, lsoda_is_reentrant

#: Lateral sliding speed, m/s, past which the paper-signs variant is declared diverged. Its
#: printed lateral friction pushes along the sliding, so once a contact slides sideways the
#: robot accelerates sideways without bound (about 26 m/s2 once friction saturates). 1 m/s is
#: ten times the robot's driven speeds in the paper; the growth is exponential (about 900 1/s)
#: until then, so the reported time hardly depends on this choice. The consistent model's friction
#: always opposes sliding and is not subject to this limit.
PAPER_SLIDING_LIMIT = 1.0
#: Input changes at or below this relative size are taken as interpolation noise, not a new input.
INPUT_NOISE = 1e-12
#: The solver's work per advance is bounded: at most MAX_STEPS + MAX_STEP_RATE * (t_end - t)
#: internal steps. The consistent model at the paper's parameters takes about 65 steps per
#: simulated second, and a controller changing the inputs every 1 ms about 5 per interval; a
#: model that needs more than 100,000 steps per second (steps below 10 us on average) has become
#: too stiff to follow, and a doStep refuses rather than hangs (a compiled step costs 5-10 us).
MAX_STEPS = 5_000
MAX_STEP_RATE = 100_000.0
#: However long the advance, one call takes at most this many internal steps (0.5-2.5 s of work at
#: 5-25 us a step): a doStep of 1e5 s took 4 s and one of 1e6 s 69 s before (red team 13), with
#: the robot spinning at about 6 steps per simulated second. A longer advance is refused,
#: nothing changed: the caller takes shorter steps.
MAX_CALL_STEPS = 100_000
#: The integrator's time stays at or below this (about 31,700 years; a double still resolves
#: 0.12 ms there, and epoch-based start times of about 1.7e9 s are far below it): an advance
#: beyond it is refused before anything changes. (A doStep to 1e308 s made the solver's step size
#: grow until time overflowed, and the step never returned.)
MAX_TIME = 1e12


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


class TooStiff(ModelInvalid):
    """The solver needed more steps than the work bound allows (MAX_STEPS, MAX_STEP_RATE,
    MAX_CALL_STEPS)."""


class InputError(ValueError):
    """An input or a step request that cannot be integrated; nothing was changed."""


def check_inputs(u: Sequence[float]) -> tuple:
    """All inputs (INPUT_NAMES) as a tuple of floats, or :class:`InputError` saying which one is
    wrong. The paper's five inputs alone (u_r1..u_r4, F_a) mean no external force (0 N)."""
    if len(u) not in (PAPER_INPUT_COUNT, len(INPUT_NAMES)):
        raise InputError(f"expected {len(INPUT_NAMES)} inputs {INPUT_NAMES} (or the first "
                         f"{PAPER_INPUT_COUNT}, without an external force), got {len(u)}")
    values = tuple(map(float, full_inputs(u)))
    if all(map(_LE, _LOWS, values)) and all(map(_LE, values, _HIGHS)):
        return values                   # every one within input_bounds: check_input accepts it
    for name, v in zip(INPUT_NAMES, values):         # non-finite first, then the adhesion force
        if not math.isfinite(v):
            check_input(name, v)
    check_input("F_a", values[4])
    for name, v in zip(INPUT_NAMES, values):
        check_input(name, v)
    return values


_INPUT_ROWS = {row[0]: row for row in INPUTS}


def check_input(name: str, v: float) -> None:
    """:class:`InputError` saying why ``v`` is no valid value of input ``name``."""
    if not math.isfinite(v):
        raise InputError(f"{name} = {v}: inputs must be finite")
    if name == "F_a" and not v > 0:
        raise InputError(f"F_a = {v:g} N: the adhesion force must be positive "
                         "(it presses the robot to the wall)")
    _, unit, description, _ = _INPUT_ROWS[name]
    low, high = INPUT_RANGES[name]
    if not low <= v <= high:
        raise InputError(f"{name} = {v:g} {unit}: {description[0].lower()}{description[1:]} must lie "
                         f"within [{low:g}, {high:g}] {unit}")


def input_bounds(name: str) -> tuple:
    """(low, high): :func:`check_input` accepts every value v of input ``name`` with
    low <= v <= high (its range; F_a's lower end moved above zero), and refuses every value
    outside. For callers that judge many values with two comparisons each (the FMU's setter);
    it must change with check_input."""
    low, high = INPUT_RANGES[name]
    if name == "F_a":
        low = max(low, math.ulp(0.0))              # F_a > 0
    return float(low), float(high)


def check_state(x: Sequence[float]) -> tuple:
    if len(x) != len(STATE_NAMES):
        raise InputError(f"expected {len(STATE_NAMES)} state values {STATE_NAMES}, got {len(x)}")
    values = tuple(float(v) for v in x)
    for (name, unit, description), v in zip(STATE, values):
        if not math.isfinite(v):
            raise InputError(f"{name}_start = {v}: the initial state must be finite")
        low, high = STATE_RANGES[name]
        if not low <= v <= high:
            raise InputError(f"{name}_start = {v:g} {unit}: the initial {description[0].lower()}"
                             f"{description[1:]} must lie within [{low:g}, {high:g}] {unit}")
    return values


_LE = operator.le
_LOWS, _HIGHS = (tuple(input_bounds(name)[i] for name in INPUT_NAMES) for i in (0, 1))


def same_inputs(a: tuple, b: tuple) -> bool:
    """True if the integrator takes inputs ``a`` as ``b``: equal, or apart by rounding noise only
    (INPUT_NOISE; :meth:`Integrator.advance_lazily` then keeps its solver and ``b``)."""
    if a == b:
        return True
    return all(abs(x - y) <= INPUT_NOISE * max(1.0, abs(x)) for x, y in zip(a, b))


class Integrator:
    """The robot's state ``x`` at time ``t``, advanced by :meth:`advance` with inputs held.

    Errors never corrupt it: after an exception, ``t`` and ``x`` are those of the last successful
    :meth:`advance`, and the next call starts the solver afresh from there.
    """

    def __init__(self, model: Model, x0: Sequence[float], t0: float = 0.0, rtol: float = 1e-6,
                 solver: str | None = None):
        self.model = model
        self.t = float(t0)
        self._pending = None            # a time within the solver's last step whose state is unread
        self.x = check_state(x0)
        self.u: tuple | None = None
        self.solver_name = solver or default_solver()
        if self.solver_name not in SOLVERS:
            raise InputError(f"solver = {solver!r}: choose one of {sorted(SOLVERS)}")
        if self.solver_name == "lsoda" and not lsoda_is_reentrant():
            raise InputError("solver = 'lsoda' needs SciPy >= 1.17 (re-entrant C LSODA)")
        self.rtol = rtol
        self._solver = None
        self._lazy = False              # the solver reads state and outputs in one call (observe)
        self._published = None          # state and outputs at (t, x, u), once computed
        self.steps = 0                  # solver steps taken, for diagnostics and benchmarks
        self.max_steps, self.max_step_rate = MAX_STEPS, MAX_STEP_RATE      # the work bound
        self.max_call_steps = MAX_CALL_STEPS
        self.restarts = 0               # solver (re)starts: the first, then one per input change

    @property
    def x(self) -> tuple:
        """The state at ``t`` (read from the solver's interpolant when first asked for after an
        advance: masters that only step never pay for it)."""
        if self._pending is not None:
            self._read_pending()
        return self._x

    @x.setter
    def x(self, value: tuple) -> None:
        self._pending = None
        self._x = value

    def _read_pending_state(self) -> None:
        """The state at the pending time (not the outputs: the solver is about to move on)."""
        state = getattr(self._solver, "state", None)
        if state is None:
            self._read_pending()
            return
        self._x, self._pending = tuple(state(self._pending)), None

    def _read_pending(self) -> None:
        """The state and outputs at the pending time, from the solver's last step (which nothing
        has changed since: every change of the solver reads a pending state first)."""
        published = self._solver.observe(self._pending)
        x = tuple(published[:len(STATE_NAMES)])
        self._published, self._x, self._pending = published, x, None

    @property
    def rtol(self) -> float:
        return self._rtol

    @rtol.setter
    def rtol(self, value: float) -> None:
        if self._pending is not None:
            self._read_pending()        # before the solver goes
        value = float(value)
        low, high = RTOL_RANGE
        if not (math.isfinite(value) and low <= value <= high):
            raise InputError(f"rtol = {value}: the relative tolerance must lie in [{low:g}, {high:g}]")
        self._rtol = value
        self._solver = None

    # --- the solver ---------------------------------------------------------------------

    def _start(self, u: tuple) -> None:
        """(Re)start the solver at (t, x) with inputs u: a warm restart where the solver has one."""
        x = self.x                      # (a pending state read before the solver changes)
        self.u = u
        self.restarts += 1
        self._published = None
        if self._solver is not None and hasattr(self._solver, "restart"):
            self._solver.restart(self.t, to_modal(x), u)
            return
        self._solver = SOLVERS[self.solver_name](self.model, u, self.t, to_modal(x), self.rtol)
        self._lazy = hasattr(self._solver, "observe")

    def _step(self) -> None:
        s = self._solver
        t_before, y_before = s.t, s.y
        try:
            s.step()
        except SolverFailure as exc:
            self._diverged(t_before, y_before, exc)
        self.steps += 1

    def _diverged(self, t_before: float, y_before: list, exc: SolverFailure):
        """Raise Divergence for the step from (t_before, modal y_before) that failed."""
        self._solver = None
        state = from_modal(y_before)
        raise Divergence(f"the solution diverged at t = {t_before:.9g} s ({exc}); "
                         "last finite state: " + _describe_state(state), t_before, state)

    def _sliding_limit(self) -> float:
        return PAPER_SLIDING_LIMIT if self.model.paper_signs else math.inf

    def _interpolate(self, t: float) -> list:
        """The state at t within the last solver step."""
        return from_modal(self._solver.interpolate(t))

    def _violation(self, x: list):
        """None while the model is valid at state x, else the exception class and its details."""
        e = self.model.evaluate(x, self.u)
        if min(e.F_N) <= 0:
            return LiftOff, e
        if self.model.paper_signs and max(abs(v) for v in e.s_y) > PAPER_SLIDING_LIMIT:
            return Divergence, e
        return None

    def _check_validity(self, t_lo: float, x_lo: list | None, y_lo: list | None = None) -> None:
        """Raise LiftOff or Divergence if the model is void at the solver's new point.

        The first violation inside the last step (from t_lo, where the state was x_lo, or
        modally y_lo) is located by bisection on its interpolant.
        """
        s = self._solver
        t_hi = s.t
        quick = getattr(s, "valid_at_end", None)
        if quick is not None and quick(self._sliding_limit()):
            return
        found = self._violation(from_modal(s.y))
        if found is None:
            return
        if x_lo is None:
            x_lo = from_modal(y_lo)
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
        self.advance_lazily(t_end, u)
        return self.x

    def advance_lazily(self, t_end: float, u: Sequence[float]) -> None:
        """:meth:`advance`, leaving the state at ``t_end`` to be read from the solver's
        interpolant when ``x`` or :meth:`published` is asked for (the same values)."""
        s = self._solver
        if s is not None and self.t < t_end <= s.t and u == self.u:
            # Within the solver's last step with the inputs held: only the interpolant is to be
            # read. (The usual case at short communication steps: the solver steps past many.)
            if self._lazy:              # _move, spelt out
                self._published = None
                self.t, self._pending = float(t_end), t_end
            else:
                self._move(s, t_end)
            return
        if self._pending is not None:
            self._read_pending_state()  # before anything changes the solver
        t_end = float(t_end)
        if not math.isfinite(t_end) or t_end < self.t:
            raise InputError(f"cannot advance from t = {self.t:.9g} s to t = {t_end} s: "
                             "time must be finite and must not go backwards")
        if t_end > MAX_TIME:
            raise InputError(f"cannot advance from t = {self.t:.9g} s to t = {t_end:.9g} s: the model's "
                             f"time is kept at or below {MAX_TIME:g} s")
        if u != self.u:                 # the same inputs as the last step were checked then
            u = check_inputs(u)
        held = self.u
        try:
            if self._solver is None or not same_inputs(u, self.u):
                self._start(u)          # also for a zero-length advance: the new inputs hold from now
            s = self._solver
            if s.t == self.t:
                self._check_validity(self.t, list(self.x))
            first = self.steps
            advance = getattr(s, "advance", None)
            limit = self._work_limit(t_end)
            # an advance the call bound may cut short: where the solver was, to go back there if
            # it does (the refused call then changes nothing, the solver's history included)
            mark = getattr(s, "mark", None)
            saved = mark() if mark is not None and limit >= self.max_call_steps else None
            while s.t < t_end:
                taken = self.steps - first
                if taken >= limit:              # the work bound
                    if saved is not None:
                        s.rewind(saved)
                        self.steps = first
                    self._check_work(t_end, taken, keep=saved is not None)
                elif advance is not None:
                    # the loop below in one compiled call, up to the work bound: back here only
                    # to locate a violation, to test the bound, or for a step that failed
                    ended, n = advance(t_end, self._sliding_limit(), limit - taken)
                    self.steps += n
                    if isinstance(ended, SolverFailure):
                        self._diverged(s.t, s.y, ended)
                    if ended == "invalid end":
                        t_lo, y_lo = s.last_step_start()
                        self._check_validity(t_lo, None, y_lo)
                    continue
                t_lo, y_lo = s.t, s.y          # modal: made physical only for a violation
                self._step()
                self._check_validity(t_lo, None, y_lo)
        except BaseException:
            if self._solver is None:    # refused: (t, x, u) as before, so that a saved state's
                self.u = held           # outputs are those shown (the next call starts afresh)
            raise
        self._move(s, t_end)

    def _stiffness_bound(self, t_end: float) -> float:
        """max_steps plus max_step_rate per simulated second from t to t_end."""
        return self.max_steps + min(self.max_step_rate * (t_end - self.t), 2.0 ** 62)

    def _work_limit(self, t_end: float) -> int:
        """How many solver steps an advance from t to t_end may take: the stiffness bound, at
        most max_call_steps."""
        return int(min(math.ceil(self._stiffness_bound(t_end)), self.max_call_steps))

    def _check_work(self, t_end: float, taken: int, keep: bool = False) -> None:
        """Raise TooStiff if ``taken`` solver steps exceed the bound for advancing to t_end
        (``keep``: the solver was put back where the advance began; else it starts afresh)."""
        if taken < self._work_limit(t_end):
            return
        s = self._solver
        if self._stiffness_bound(t_end) > self.max_call_steps:
            if not keep:
                self._solver = None
            raise TooStiff(
                f"the advance from t = {self.t:.9g} s to t = {t_end:.9g} s needs more than "
                f"{self.max_call_steps} internal steps (the work of one call is bounded): nothing "
                "of it was applied; take shorter steps", self.t, self.x)
        self._solver = None
        raise TooStiff(
            f"the model became too stiff to follow: the solver took {taken} internal steps from "
            f"t = {self.t:.9g} s and reached only t = {s.t:.9g} s of {t_end:.9g} s (the bound is "
            f"{self.max_steps} steps plus {self.max_step_rate:g} per simulated second); check the "
            "parameters (k_s, J_r, c_r), the start values and the inputs", self.t, self.x)

    def abandon(self, t: float, x: Sequence[float]) -> None:
        """Go back to (t, x), the last point a caller accepted, after an advance was interrupted
        (a KeyboardInterrupt between two solver steps); the solver starts afresh from there."""
        self.t, self.x = float(t), tuple(x)
        self._solver = None
        self._published = None

    def _move(self, s, t_end):
        """Move to t_end within the solver's last step: its state (and the outputs) are read
        when asked for, by one compiled call (observe), where the solver has one."""
        if self._lazy:
            self._published = None
            self.t, self._pending = float(t_end), t_end
            return
        self._published = None
        self.t, self.x = float(t_end), tuple(self._interpolate(t_end))

    def evaluate(self):
        """The model's outputs (slips, forces, accelerations) at the current state and inputs."""
        return self.model.evaluate(self.x, self.u)

    def published(self) -> list:
        """The state, then the values of model.OUTPUT_NAMES, at the current state and inputs."""
        if self._pending is not None:
            self._read_pending()
        if self._published is None:
            self._published = [*self.x, *self.model.evaluate(self.x, self.u).outputs()]
        return self._published

    # --- saving and restoring -------------------------------------------------------------

    def get_state(self) -> dict:
        """A copy of everything that determines the continuation, as plain fields (numbers, text,
        NumPy arrays; see state_fields.py), so that it can be checked and serialized as data."""
        fields = {"t": self.t, "x": np.array(self.x, dtype=float),
                  "u": None if self.u is None else np.array(self.u, dtype=float),
                  "rtol": self._rtol, "steps": self.steps, "restarts": self.restarts,
                  "solver_name": self.solver_name, "solver": self._solver is not None}
        if self._solver is not None:
            fields.update({f"solver.{k}": v for k, v in self._solver.get_state().items()})
        return fields

    @staticmethod
    def check_state(fields: dict, model: Model) -> None:
        """Raise :class:`StateError` unless ``fields`` are a state of an integrator of ``model``
        (see :meth:`get_state`) that it can continue from: finite time, state and inputs, a
        tolerance in range, and the solver's own fields valid for them."""
        f = state_fields
        t = f.require_float(fields, "t")
        f.require_array(fields, "x", np.float64, (len(STATE_NAMES),))
        u = f.require(fields, "u", (np.ndarray, type(None)), "an array or none")
        if u is not None:
            f.require_array(fields, "u", np.float64, (len(INPUT_NAMES),))
            try:
                check_inputs(u.tolist())
            except InputError as exc:
                raise StateError(f"field u: {exc}") from None
        f.require_float(fields, "rtol", low=RTOL_RANGE[0], high=RTOL_RANGE[1])
        f.require_int(fields, "steps", 0, 2 ** 62)
        f.require_int(fields, "restarts", 0, 2 ** 62)
        name = f.require(fields, "solver_name", str, "a solver name")
        if name not in SOLVERS:
            raise StateError(f"field solver_name = {name!r}: not one of {sorted(SOLVERS)}")
        own = ("t", "x", "u", "rtol", "steps", "restarts", "solver_name", "solver")
        if f.require(fields, "solver", bool, "a boolean"):
            if u is None:
                raise StateError("field u: a running solver needs the inputs it runs with")
            solver_fields = {k: v for k, v in fields.items() if k.startswith("solver.")}
            f.require_names({k: v for k, v in fields.items() if not k.startswith("solver.")}, own)
            SOLVERS[name].check_state(solver_fields, "solver.", model.constants, tuple(u.tolist()),
                                      fields["rtol"], t)
        else:
            f.require_names(fields, own)

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (checked with :meth:`check_state`); the
        continuation is then bit-identical."""
        self.solver_name = state["solver_name"]
        self.rtol = state["rtol"]
        self.t, self.x = float(state["t"]), tuple(state["x"].tolist())
        self.u = None if state["u"] is None else tuple(state["u"].tolist())
        self.steps, self.restarts = state["steps"], state["restarts"]
        self._solver = None
        self._published = None
        if state["solver"]:
            self._start(self.u)
            self.restarts = state["restarts"]
            self._solver.set_state({k[len("solver."):]: v for k, v in state.items() if k.startswith("solver.")})
            self._agree()

    def _agree(self) -> None:
        """With a running solver, ``x`` is the solver's state at ``t`` (advance reads it there, and
        the next input change restarts the solver from ``x``): a restored ``x`` that is not exactly
        what the restored solver gives at ``t`` is refused (StateError), so the two can never
        tell different stories. The published outputs are then the solver's at ``t`` as well."""
        s = self._solver
        observe = getattr(s, "observe", None)
        published = observe(self.t) if observe is not None else None
        x = tuple(published[:len(STATE_NAMES)]) if published is not None else tuple(self._interpolate(self.t))
        if x != self.x:
            i = next(i for i, (a, b) in enumerate(zip(x, self.x)) if not a == b)
            raise StateError(f"field x: {STATE_NAMES[i]} = {self.x[i]!r} {STATE[i][1]}, but the solver's "
                             f"own state gives {x[i]!r} {STATE[i][1]} at t = {self.t!r} s: the two "
                             "parts of the state disagree (it was not saved by this FMU as it is)")
        self._published = published


def _describe_state(x: Sequence[float]) -> str:
    return ", ".join(f"{n} = {v:.6g}" for n, v in zip(STATE_NAMES, x))
