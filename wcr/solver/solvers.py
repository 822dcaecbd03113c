"""The stiff solvers the integrator can use, behind one small interface.

* ``CompiledRadauSolver`` (``radau``, the default where compiled code is available: the FMU's
  extension compiled ahead of time, or Numba): Radau IIA (order 5) compiled together with the
  model (radau.py); a change of inputs is a warm restart.
* ``ScipyRadauSolver`` (``scipy-radau``, the default without Numba): SciPy's Radau, the same
  method step for step, in Python and NumPy with the Python right-hand side; kept as the
  independent reference the compiled solver is tested against.
* ``LsodaSolver`` (``lsoda``, opt-in): SciPy's LSODA where it is the re-entrant C implementation
  (SciPy >= 1.17), whose whole state lives in NumPy arrays that can be copied. Every restart (each
  change of inputs) leaks about 2 KB inside SciPy 1.17's LSODA (measured: 2 MB per 1,000 changes;
  0.75 KB per restart on a two-state problem), which a long closed-loop run cannot afford.

``WCR_SOLVER`` selects one for a whole process (FMUs included). Measured on the paper's three
cases (20 s, 0.1 s output, against rtol 1e-10; see docs/performance.md).

All work on the modal coordinates of modal.py, are built as ``Solver(model, u, t0, z0, rtol)``
and expose: ``t`` and ``y`` (the last step point, y a list), ``step()`` (one step; SolverFailure
if it cannot), ``interpolate(t)`` within the last step, ``restart(t0, z0, u)`` (new inputs;
LSODA has none: it starts anew) and ``get_state()``/``set_state()`` (exact), with
``check_state()`` for a state read back from bytes: the two Radau solvers' states are plain
numbers and arrays (serializable, checked in full); LSODA's is kept in memory only
(:class:`InMemoryState` says why).
"""
from __future__ import annotations

import math
import os

import numpy as np

from ..physics.modal import from_modal, modal_atol, to_modal
from ..physics.model import OUTPUT_NAMES, state_derivative
from ..stack_defects import lsoda_single_step, scipy_radau_warm_restart
from . import state_fields
from .base import JACOBIAN_SCALE, JACOBIAN_STEP, SolverFailure
from .state_fields import StateError




#: LSODA's error control is local; its global error on these problems is about ten times the
#: tolerance (measured), so it runs at a tenth of the requested tolerance.
LSODA_TOLERANCE_FACTOR = 0.1
#: LSODA's first step after a (re)start, s: fixed, so that the trajectory does not depend on the
#: first requested output time (LSODA would otherwise scale it by that distance).
LSODA_FIRST_STEP = 1e-6


#: At most this many steps the compiled Radau takes ahead in one call (look_ahead): doubled from 1
#: while the inputs stay held over the solver's steps, none after a change of inputs.
AHEAD_STEPS = 16


def lsoda_is_reentrant() -> bool:
    from scipy.integrate._ode import lsoda
    return hasattr(lsoda(), "state_doubles")


def default_solver() -> str:
    """``WCR_SOLVER`` if set (a name that is not a solver is refused, naming those that are),
    else the compiled Radau (SciPy's without compiled code)."""
    choice = os.environ.get("WCR_SOLVER", "").lower()
    if choice and choice not in SOLVERS:
        raise ValueError(f"WCR_SOLVER={choice!r} is not a solver: choose one of {', '.join(SOLVERS)}")
    if choice in SOLVERS and choice != "radau":
        return choice
    return "radau" if compiled_radau() is not None else "scipy-radau"


def compiled_radau():
    """radau.py's entry points compiled (ahead of time or by Numba; see jit.compiled), or None."""
    from . import radau         # cheap: compiles (or loads) nothing until asked
    return radau.compiled()


def _atol_array(z, rtol):
    return np.array(modal_atol(z, rtol))


def modal_rhs(model, inputs):
    """f(z) of the model in modal coordinates, reading the inputs from ``inputs[0]``."""
    k = model.constants

    def f(z):
        return to_modal(state_derivative(k, from_modal(z), inputs[0]))

    return f


class CompiledRadauSolver:
    """Radau IIA compiled with the model (radau.py); its whole state is three arrays."""
    name = "radau"

    def __init__(self, model, u, t0, z0, rtol):
        from . import radau
        self._k = kernels = compiled_radau()      # loads (or compiles) them when first needed
        if kernels is None:
            raise SolverFailure("the compiled Radau needs Numba or the FMU's compiled model")
        self._radau = radau
        self._observe = kernels.observe
        n = radau.N
        self.w = np.zeros(radau.W_SIZE)
        self.LUc = np.zeros((n, n), dtype=complex)
        self.piv = np.zeros((2, n), dtype=np.int64)
        self.w[radau._K:radau._U] = model.constants
        self.w[radau._U:radau._S] = u
        self._scalars = self.w[radau._S:radau._Z]
        self._z = self.w[radau._Z:radau._F]
        self._w_row = self.w.reshape(1, -1)         # w as the one row of radau.observe_ahead
        self._buffer = np.zeros(n)
        self._out = np.zeros(n + len(OUTPUT_NAMES))
        kernels.start(self.w, float(t0), np.array(z0, dtype=float), float(rtol))
        self.t = float(t0)
        self.y = list(z0)
        # The steps taken ahead (look_ahead): row j of _W, _LUC, _PIV the whole state after a step
        # (made on first use); rows _at (the state now, a copy of w) to _have - 1 hold states.
        self._W = self._LUC = self._PIV = None
        self._at = self._have = 0
        self._want = 0              # steps the next look_ahead takes ahead
        self._held = 0              # advances in a row that moved the solver, the inputs held
        self.horizon = self.t       # the end of the last step taken ahead (t: none)

    def _forget(self, inputs_changed=True):
        """Drop the steps taken ahead (the state stays); after a change of inputs (or of the
        state) take none ahead until the inputs have been held over two advances again."""
        self._at = self._have = 0
        self.horizon = self.t
        if inputs_changed:
            self._want = self._held = 0

    def restart(self, t0, z0, u):
        self.w[self._radau._U:self._radau._S] = u
        self._k.restart(self.w, float(t0), np.array(z0, dtype=float))
        self.t = float(t0)
        self.y = list(z0)
        self._forget()

    def step(self):
        self._forget(inputs_changed=False)
        status = self._k.step(self.w, self.LUc, self.piv)
        if status != self._radau.OK:
            raise self._failure(status)
        self.t = float(self._scalars[self._radau.S_T])
        self.y = self._z.tolist()

    def advance(self, t_end, sliding_limit, limit):
        """Steps (and the cheap validity test after each) until t_end, at most ``limit``, in one
        compiled call (radau.advance): (what ended them: "reached", "invalid end" (the last
        step's end failed valid_at_end), "at limit", or the SolverFailure of a step that was not
        taken; the number of steps taken). Steps taken ahead (look_ahead) are taken first, by
        copying the state after the last of them needed: the same steps and numbers."""
        r = self._radau
        taken = self._take_ahead(float(t_end), int(limit)) if self._have > self._at + 1 and self.t < t_end else 0
        if self.t >= t_end or taken >= limit:
            ended = "reached" if self.t >= t_end else "at limit"
        else:
            self._forget(inputs_changed=False)
            result = self._k.advance(self.w, self.LUc, self.piv, float(t_end), float(sliding_limit),
                                     int(limit) - taken)
            n, code = divmod(int(result), 8)
            if n:
                self.t = float(self._scalars[r.S_T])
                self.y = self._z.tolist()
                self.horizon = self.t
            taken += n
            ended = self._failure(code - r._FAILED) if code >= r._FAILED else \
                {r.REACHED: "reached", r.INVALID_END: "invalid end", r.AT_LIMIT: "at limit"}[code]
        if taken:
            self._held += 1
            if self._held >= 2:
                self._want = min(max(1, 2 * self._want), AHEAD_STEPS)
        return ended, taken

    def _take_ahead(self, t_end, limit):
        """Move to the first step taken ahead that reaches t_end (or the last of them, or the
        ``limit``-th): its state copied in; how many steps that was. Only for t_end beyond the
        solver's time (advance asks for no step otherwise)."""
        r = self._radau
        ends = self._W[self._at + 1:self._have, r._S + r.S_T]
        steps = min(int(np.searchsorted(ends, t_end)) + 1, len(ends), limit)
        if steps <= 0:
            return 0
        self._at += steps
        np.copyto(self.w, self._W[self._at])
        np.copyto(self.LUc, self._LUC[self._at])
        np.copyto(self.piv, self._PIV[self._at])
        self.t = float(self._scalars[r.S_T])
        self.y = self._z.tolist()
        if self._at == self._have - 1:      # all of them taken
            self._forget(inputs_changed=False)
        return steps

    def look_ahead(self, sliding_limit):
        """Take the solver's next steps ahead, the inputs held, in one compiled call
        (radau.look_ahead): as many as the inputs have earned (up to AHEAD_STEPS), stopping
        before one that fails or ends where valid_at_end fails (advance takes and reports that
        one when it is reached). Nothing changes what the solver is (its state, its t, its
        steps): advance takes them when asked to, the same steps. ``horizon`` is then the end
        of the last one; observe_ahead reaches that far."""
        want = self._want
        if want <= 0 or self._have - 1 - self._at >= want:
            return
        r = self._radau
        if self._W is None:
            rows = AHEAD_STEPS + 1
            self._W = np.zeros((rows, r.W_SIZE))
            self._LUC = np.zeros((rows,) + self.LUc.shape, dtype=complex)
            self._PIV = np.zeros((rows,) + self.piv.shape, dtype=np.int64)
        if self._have == 0:
            self._W[0], self._LUC[0], self._PIV[0] = self.w, self.LUc, self.piv
            self._at, self._have = 0, 1
        elif self._at:
            kept = self._have - self._at       # (NumPy copies overlapping rows as if buffered)
            self._W[:kept] = self._W[self._at:self._have]
            self._LUC[:kept] = self._LUC[self._at:self._have]
            self._PIV[:kept] = self._PIV[self._at:self._have]
            self._at, self._have = 0, kept
        self._have = int(self._k.look_ahead(self._W, self._LUC, self._PIV, self._have, want + 1,
                                            float(sliding_limit)))
        self.horizon = float(self._W[self._have - 1, r._S + r.S_T])

    def mark(self):
        """Where the solver is, for :meth:`rewind`: its state and its place among the steps taken
        ahead."""
        return self.get_state(), self._at, self._have, self.horizon, self._want, self._held

    def rewind(self, mark):
        """Back to where :meth:`mark` was taken, with the steps taken ahead then (their rows, which
        only look_ahead writes): after a move through them that was interrupted half-way."""
        state, at, have, horizon, want, held = mark
        self.set_state(state)
        self._at, self._have, self.horizon, self._want, self._held = at, have, horizon, want, held

    def _failure(self, status):
        if status == self._radau.STEP_TOO_SMALL:
            return SolverFailure("the step size fell below the resolution of time")
        return SolverFailure("non-finite state")

    def last_step_start(self):
        """(time, modal state) where the last step began."""
        r = self._radau
        return float(self._scalars[r.S_T_OLD]), self.w[r._ZOLD:r._ZOLD + r.N].tolist()

    def state(self, t):
        """The state (X, Y, psi, ...) at t within the last step, as :meth:`observe` gives it."""
        self._k.state_at(self.w, t, self._buffer)
        return self._buffer.tolist()

    def interpolate(self, t):
        if t == self.t:
            return list(self.y)
        self._k.interpolate(self.w, t, self._buffer)
        return self._buffer.tolist()

    def observe(self, t):
        """State and published outputs at t (see radau.observe), as a list of floats."""
        self._observe(self.w, t, self._out)
        return self._out.tolist()

    def observe_many(self, times, out):
        """:meth:`observe` at each of ``times`` (a C-contiguous float64 array, each within the
        last step) into the rows of ``out`` (float64, C-contiguous, len(times) rows of the width
        of :meth:`observe`'s list, flat), the same numbers bit for bit."""
        self._k.observe_many(self.w, times, out)

    def observe_ahead(self, counted, start, size, first, count, times, out):
        """radau.observe_ahead: the published rows at the times a master's next steps reach
        within the last step and the steps taken ahead (up to ``horizon``) (``times`` and ``out``
        the whole blocks they go to); how many."""
        W, lo, hi = (self._W, self._at, self._have) if self._have > self._at + 1 else (self._w_row, 0, 1)
        return self._k.observe_ahead(W, lo, hi, bool(counted), float(start), float(size), float(first),
                                     int(count), times, out)

    def valid_at_end(self, sliding_limit):
        """See radau.valid_at_end."""
        return self._k.valid_at_end(self.w, sliding_limit)

    def get_state(self):
        """The solver's whole state as fields (see state_fields.py): exact copies of its arrays."""
        return {"w": self.w.copy(), "LUc": self.LUc.copy(), "piv": self.piv.copy()}

    def set_state(self, state):
        np.copyto(self.w, state["w"])
        np.copyto(self.LUc, state["LUc"])
        np.copyto(self.piv, state["piv"])
        self.t = float(self._scalars[self._radau.S_T])
        self.y = self._z.tolist()
        self._forget()

    @staticmethod
    def check_state(fields, prefix, constants, u, rtol, t):
        """Raise StateError unless ``fields`` (names under ``prefix``) are a state of this solver
        for the model ``constants``, inputs ``u`` and tolerance ``rtol`` that the integrator at
        time ``t`` may continue from. Everything the compiled kernels index with (the pivots) or
        divide by is checked, so that no state can make them read or write out of bounds."""
        from . import radau
        n = radau.N
        state_fields.require_names(fields, (prefix + k for k in ("w", "LUc", "piv")))
        w = state_fields.require_array(fields, prefix + "w", np.float64, (radau.W_SIZE,), finite=False)
        state_fields.require_array(fields, prefix + "LUc", np.complex128, (n, n))
        piv = state_fields.require_array(fields, prefix + "piv", np.int64, (2, n))
        if not np.all((piv >= np.arange(n)) & (piv < n)):
            raise StateError(f"field {prefix}piv: the LU pivots must lie in [j, {n}) for row j")
        s = w[radau._S:radau._Z]
        maybe_unset = np.zeros(radau.N_SCALARS, dtype=bool)
        maybe_unset[[radau.S_H_ABS_OLD, radau.S_ERROR_OLD]] = True     # NaN until a second step
        if not (np.all(np.isfinite(np.delete(w, np.arange(radau._S, radau._Z))))
                and np.all(np.isfinite(s) | (maybe_unset & np.isnan(s)))):
            raise StateError(f"field {prefix}w: the solver's values must be finite")
        if tuple(w[radau._K:radau._U]) != tuple(constants):
            raise StateError(f"field {prefix}w: the solver's model constants differ from the "
                             "parameters of this state")
        if u is None or tuple(w[radau._U:radau._S]) != tuple(u):
            raise StateError(f"field {prefix}w: the solver's inputs differ from the state's inputs")
        if s[radau.S_RTOL] != rtol:
            raise StateError(f"field {prefix}w: the solver's tolerance differs from rtol = {rtol}")
        for slot in (radau.S_CURRENT_JAC, radau.S_HAVE_LU, radau.S_HAVE_DENSE):
            if s[slot] not in (0.0, 1.0):
                raise StateError(f"field {prefix}w: solver flag {slot} = {s[slot]} (0 or 1 expected)")
        for slot in (radau.S_STEPS, radau.S_NFEV, radau.S_NJEV, radau.S_NLU):
            if not (0 <= s[slot] < 2.0 ** 53 and s[slot] == int(s[slot])):
                raise StateError(f"field {prefix}w: solver counter {slot} = {s[slot]} is not a count")
        if not (s[radau.S_H_ABS] > 0 and s[radau.S_NEWTON_TOL] > 0):
            raise StateError(f"field {prefix}w: the solver's step size and Newton tolerance must be positive")
        t_solver, t_old = s[radau.S_T], s[radau.S_T_OLD]
        dense = s[radau.S_HAVE_DENSE] != 0
        if not (t <= t_solver and (t >= t_old if dense else t == t_solver) and t_old <= t_solver):
            raise StateError(f"field {prefix}w: the solver's last step [{t_old!r}, {t_solver!r}] "
                             f"does not hold the state's time t = {t!r}")


class ScipyRadauSolver:
    name = "scipy-radau"

    def __init__(self, model, u, t0, z0, rtol):
        from scipy.integrate import Radau

        self._inputs = [tuple(u)]
        f = modal_rhs(model, self._inputs)
        self._rtol = rtol

        def rhs(t, z):
            return f(z.tolist())

        def jacobian(t, z):
            # Forward differences with the fixed relative step (see JACOBIAN_STEP).
            z = z.tolist()
            f0 = f(z)
            columns = []
            for j, zj in enumerate(z):
                zp = list(z)
                zp[j] = zj + JACOBIAN_STEP * max(abs(zj), JACOBIAN_SCALE)
                h = zp[j] - zj
                columns.append([(a - b) / h for a, b in zip(f(zp), f0)])
            return np.array(columns).T

        self._s = Radau(rhs, t0, np.array(z0), math.inf, rtol=rtol, atol=self._atol(z0), jac=jacobian)
        self._interpolant = None
        self.t = float(t0)
        self.y = list(z0)

    def _atol(self, z):
        return _atol_array(z, self._rtol)

    def restart(self, t0, z0, u):
        """Go on from (t0, z0) with new inputs, keeping the step size and Jacobian as first
        guesses: Radau is a one-step method, so nothing else carries over. Much cheaper than a new
        solver when inputs change every communication step."""
        self._inputs[0] = tuple(u)
        scipy_radau_warm_restart(self._s, t0, np.array(z0, dtype=float), self._atol(z0))
        self._interpolant = None
        self.t, self.y = float(t0), list(z0)

    def step(self):
        s = self._s
        message = s.step()
        if s.status == "failed" or not np.all(np.isfinite(s.y)):
            raise SolverFailure(message or "non-finite state")
        s.atol = self._atol(s.y)
        sol = s.sol
        self._interpolant = (float(sol.t_old), float(sol.h), sol.y_old.tolist(), sol.Q.tolist())
        self.t = float(s.t)
        self.y = s.y.tolist()

    def interpolate(self, t):
        if t == self.t:
            return list(self.y)
        t_old, h, y_old, Q = self._interpolant
        a = (t - t_old) / h
        a2 = a * a
        a3 = a2 * a
        return [y0 + q0 * a + q1 * a2 + q2 * a3 for y0, (q0, q1, q2) in zip(y_old, Q)]

    # --- saving and restoring: SciPy's Radau keeps its whole state in plain numbers and arrays
    # (beside the functions bound to this solver): the last step's time, state, derivative and
    # step sizes, the Jacobian and its LU factors, the Newton iterates Z, the previous error norm
    # and the dense output's coefficients Q. Saved all (as copies), a restore continues
    # bit-identically; nothing of it is an object, so it serializes as data (state_format.py).

    _FLOATS = ("t", "h_abs", "newton_tol")
    _OPTIONAL_FLOATS = ("t_old", "h_abs_old", "error_norm_old")
    _COUNTS = ("nfev", "njev", "nlu")

    def get_state(self):
        s = self._s
        n = s.n
        copy_of = (lambda a: None if a is None else np.array(a, copy=True))
        fields = {name: float(getattr(s, name)) for name in self._FLOATS}
        fields.update({name: None if getattr(s, name) is None else float(getattr(s, name))
                       for name in self._OPTIONAL_FLOATS})
        fields.update({name: int(getattr(s, name)) for name in self._COUNTS})
        fields.update({"y": copy_of(s.y), "y_old": copy_of(s.y_old), "f": copy_of(s.f),
                       "atol": np.array(np.broadcast_to(s.atol, (n,)), dtype=float),
                       "J": copy_of(s.J), "current_jac": bool(s.current_jac), "Z": copy_of(s.Z),
                       "Q": None if s.sol is None else copy_of(s.sol.Q)})
        for name in ("LU_real", "LU_complex"):
            lu = getattr(s, name)
            fields[f"{name}.lu"] = None if lu is None else np.array(lu[0], copy=True)
            fields[f"{name}.piv"] = None if lu is None else np.array(lu[1], dtype=np.int64)
        return fields

    @classmethod
    def check_state(cls, fields, prefix, constants, u, rtol, t):
        """Raise StateError unless ``fields`` (names under ``prefix``) are a state of SciPy's
        Radau on this model's N states at tolerance ``rtol`` that the integrator at time ``t``
        may continue from: every field of the right type and shape, finite, the counters counts,
        the LU pivots within [j, n) (LAPACK indexes with them), the step sizes positive, and the
        last step holding t."""
        from . import radau
        f, n = state_fields, radau.N
        names = (cls._FLOATS + cls._OPTIONAL_FLOATS + cls._COUNTS
                 + ("y", "y_old", "f", "atol", "J", "current_jac", "Z", "Q")
                 + tuple(f"{lu}.{part}" for lu in ("LU_real", "LU_complex") for part in ("lu", "piv")))
        f.require_names(fields, (prefix + name for name in names))
        g = {name: fields[prefix + name] for name in names}
        for name in cls._FLOATS:
            f.require_float(fields, prefix + name)
        for name in cls._OPTIONAL_FLOATS:
            if f.require(fields, prefix + name, (float, type(None)), "a float or none") is not None:
                f.require_float(fields, prefix + name)
        for name in cls._COUNTS:
            f.require_int(fields, prefix + name, 0, 2 ** 62)
        for name in ("y", "f", "atol"):
            f.require_array(fields, prefix + name, np.float64, (n,))
        f.require_array(fields, prefix + "J", np.float64, (n, n))
        f.require(fields, prefix + "current_jac", bool, "a boolean")
        # a step since the solver's (re)start leaves t_old and the dense output Q (a warm restart
        # clears both; y_old and Z, from before it, are then kept but not used)
        stepped = g["t_old"] is not None
        for name, shape in (("y_old", (n,)), ("Z", (3, n)), ("Q", (n, 3))):
            if f.require(fields, prefix + name, (np.ndarray, type(None)), "an array or none") is None:
                if stepped:
                    raise StateError(f"field {prefix}{name} is none although the solver has taken a step")
            else:
                if name == "Q" and not stepped:
                    raise StateError(f"field {prefix}Q is set although the solver has taken no step")
                f.require_array(fields, prefix + name, np.float64, shape)
        if (g["h_abs_old"] is None) != (g["error_norm_old"] is None):
            raise StateError(f"fields {prefix}h_abs_old and {prefix}error_norm_old: both set or both none")
        for name, dtype in (("LU_real", np.float64), ("LU_complex", np.complex128)):
            lu, piv = g[f"{name}.lu"], g[f"{name}.piv"]
            if (lu is None) != (piv is None):
                raise StateError(f"fields {prefix}{name}.lu and .piv: both set or both none")
            if lu is not None:
                f.require_array(fields, f"{prefix}{name}.lu", dtype, (n, n))
                f.require_array(fields, f"{prefix}{name}.piv", np.int64, (n,))
                if not np.all((piv >= np.arange(n)) & (piv < n)):
                    raise StateError(f"field {prefix}{name}.piv: the LU pivots must lie in [j, {n}) for row j")
        if not (g["h_abs"] > 0 and (g["h_abs_old"] is None or g["h_abs_old"] > 0)):
            raise StateError(f"field {prefix}h_abs: the solver's step sizes must be positive")
        if not (np.all(g["atol"] > 0) and (g["error_norm_old"] is None or g["error_norm_old"] >= 0)):
            raise StateError(f"field {prefix}atol: the absolute tolerances must be positive, the error norm "
                             "not negative")
        if g["newton_tol"] != max(10 * np.finfo(float).eps / rtol, min(0.03, rtol ** 0.5)):
            raise StateError(f"field {prefix}newton_tol = {g['newton_tol']!r}: not the Newton tolerance of "
                             f"rtol = {rtol}")
        t_solver, t_old = g["t"], g["t_old"]
        if not (t <= t_solver and (t_old <= t if stepped else t == t_solver)):
            raise StateError(f"field {prefix}t: the solver's last step [{t_old!r}, {t_solver!r}] does not "
                             f"hold the state's time t = {t!r}")

    def set_state(self, state):
        from scipy.integrate._ivp.radau import RadauDenseOutput

        s = self._s
        copy_of = (lambda a: None if a is None else np.array(a, copy=True))
        for name in self._FLOATS + self._OPTIONAL_FLOATS:
            setattr(s, name, None if state[name] is None else np.float64(state[name]))
        for name in self._COUNTS:
            setattr(s, name, int(state[name]))
        s.y, s.y_old, s.f, s.atol = (copy_of(state[k]) for k in ("y", "y_old", "f", "atol"))
        s.J, s.current_jac, s.Z = copy_of(state["J"]), bool(state["current_jac"]), copy_of(state["Z"])
        for name in ("LU_real", "LU_complex"):
            lu = state[f"{name}.lu"]
            setattr(s, name, None if lu is None else (copy_of(lu), np.array(state[f"{name}.piv"], dtype=np.int32)))
        s.status = "running"
        s.sol = None if state["Q"] is None else RadauDenseOutput(s.t_old, s.t, s.y_old, copy_of(state["Q"]))
        sol = s.sol
        self._interpolant = None if sol is None else (float(sol.t_old), float(sol.h), sol.y_old.tolist(), sol.Q.tolist())
        self.t, self.y = float(s.t), s.y.tolist()


class LsodaSolver:
    name = "lsoda"

    def __init__(self, model, u, t0, z0, rtol):
        from scipy.integrate import ode

        f = modal_rhs(model, [tuple(u)])
        self._rtol = rtol

        def rhs(t, z):
            return f(z.tolist())

        self._factor = LSODA_TOLERANCE_FACTOR
        self._ode = ode(rhs).set_integrator("lsoda", rtol=rtol * self._factor,
                                            atol=self._atol(z0) * self._factor, nsteps=1_000_000,
                                            first_step=LSODA_FIRST_STEP)
        self._ode.set_initial_value(np.array(z0, dtype=float), float(t0))
        self.t = float(t0)
        self.y = list(z0)
        self._t_prev = self.t
        self._nordsieck = None

    def _atol(self, z):
        return _atol_array(z, self._rtol)

    def _check(self):
        if not self._ode.successful():
            code = self._ode.get_return_code()
            raise SolverFailure(self._ode._integrator.messages.get(code, f"LSODA istate {code}"))

    def step(self):
        o = self._ode
        self._t_prev = self.t
        lsoda_single_step(o, self.t + 1e6)
        self._check()
        y = o.y.tolist()
        if not all(math.isfinite(v) for v in y):
            raise SolverFailure("non-finite state")
        self.t, self.y = float(o.t), y
        integ = o._integrator
        integ.call_args[1] = self._atol(y) * self._factor
        self._nordsieck = None

    def interpolate(self, t):
        """LSODA's own interpolant (its intdy), evaluated in Python: y(t) = sum_j yh_j s^j with
        s = (t - tn)/h over the Nordsieck array (rwork[20:], order iwork[14], step rwork[11]).
        A test checks it against LSODA's interpolation; it is cheaper than calling it."""
        if t == self.t:
            return list(self.y)
        if self._nordsieck is None:
            integ = self._ode._integrator
            n = len(self.y)
            nq = int(integ.iwork[14])
            yh = integ.rwork[20:20 + (nq + 1) * n].tolist()
            self._nordsieck = (float(integ.rwork[11]), [yh[j * n:(j + 1) * n] for j in range(nq, -1, -1)])
        h, rows = self._nordsieck
        s = (t - self.t) / h
        y = rows[0]
        for row in rows[1:]:
            y = [a * s + b for a, b in zip(y, row)]
        return y

    _ARRAYS = ("rwork", "iwork", "state_doubles", "state_ints")

    def get_state(self):
        integ = self._ode._integrator
        return {"opaque": InMemoryState(
            {"arrays": {k: getattr(integ, k).copy() for k in self._ARRAYS},
             "istate": integ.call_args[3], "atol": np.array(integ.call_args[1], copy=True),
             "t": self.t, "y": list(self.y), "t_prev": self._t_prev})}

    check_state = staticmethod(lambda fields, prefix, *_: _check_in_memory(fields, prefix, "lsoda"))

    def set_state(self, state):
        state = state["opaque"]
        integ = self._ode._integrator
        for k in self._ARRAYS:
            np.copyto(getattr(integ, k), state["arrays"][k])
        integ.call_args[3] = state["istate"]
        integ.call_args[1] = np.array(state["atol"], copy=True)
        integ.istate = state["istate"]
        integ.success = 1
        self.t, self.y, self._t_prev = state["t"], list(state["y"]), state["t_prev"]
        self._nordsieck = None
        self._ode._y = np.array(self.y)
        self._ode.t = self.t


class InMemoryState(dict):
    """LSODA's saved state: exact, but only for this process (fmi2GetFMUstate/fmi2SetFMUstate),
    never serialized. SciPy's C LSODA keeps, beside its numbers, integer offsets into its work
    arrays, the Nordsieck history's order and counters and the LU pivots of its Jacobian, in
    arrays whose meaning is private to its C code; a state read back from bytes could set them to
    anything, and the FMU cannot check every one of them, so that such bytes could make the C
    code read and write out of bounds (as pivots of 5e7 did in the compiled Radau before its
    check). The compiled Radau and SciPy's Radau keep states that can be checked in full."""
    not_serializable = ("the FMU state of solver 'lsoda' cannot be serialized: SciPy's C LSODA keeps integer "
                        "offsets and pivots into its work arrays that the FMU cannot check when they come back "
                        "as bytes (fmi2GetFMUstate and fmi2SetFMUstate work); to serialize states, use the "
                        "default solver (radau) or WCR_SOLVER=scipy-radau")


def _check_in_memory(fields, prefix, name):
    """LSODA's state is this process's own (saved by getFMUstate), never read back from bytes."""
    state_fields.require_names(fields, [prefix + "opaque"])
    if not isinstance(fields[prefix + "opaque"], InMemoryState):
        raise StateError(f"a serialized state of solver {name!r}: {InMemoryState.not_serializable}")


SOLVERS = {"radau": CompiledRadauSolver, "scipy-radau": ScipyRadauSolver, "lsoda": LsodaSolver}
