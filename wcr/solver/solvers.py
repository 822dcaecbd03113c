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
LSODA has none: it starts anew) and ``get_state()``/``set_state()`` (exact).
"""
from __future__ import annotations

import copy
import math
import os
import types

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
        self._buffer = np.zeros(n)
        self._out = np.zeros(n + len(OUTPUT_NAMES))
        kernels.start(self.w, float(t0), np.array(z0, dtype=float), float(rtol))
        self.t = float(t0)
        self.y = list(z0)

    def restart(self, t0, z0, u):
        self.w[self._radau._U:self._radau._S] = u
        self._k.restart(self.w, float(t0), np.array(z0, dtype=float))
        self.t = float(t0)
        self.y = list(z0)

    def step(self):
        status = self._k.step(self.w, self.LUc, self.piv)
        if status == self._radau.STEP_TOO_SMALL:
            raise SolverFailure("the step size fell below the resolution of time")
        if status == self._radau.NOT_FINITE:
            raise SolverFailure("non-finite state")
        self.t = float(self._scalars[self._radau.S_T])
        self.y = self._z.tolist()

    def interpolate(self, t):
        if t == self.t:
            return list(self.y)
        self._k.interpolate(self.w, t, self._buffer)
        return self._buffer.tolist()

    def observe(self, t):
        """State and published outputs at t (see radau.observe), as a list of floats."""
        self._observe(self.w, t, self._out)
        return self._out.tolist()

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

    def get_state(self):
        # Everything but the bound functions (which close over this solver); the dense output
        # is data: Radau starts each Newton iteration from it.
        inner = {k: copy.deepcopy(v) for k, v in vars(self._s).items()
                 if not isinstance(v, types.FunctionType)}
        return {"opaque": {"inner": inner, "interpolant": copy.deepcopy(self._interpolant),
                           "t": self.t, "y": list(self.y)}}

    check_state = staticmethod(lambda fields, prefix, *_: _check_in_memory(fields, prefix, "scipy-radau"))

    def set_state(self, state):
        state = state["opaque"]
        vars(self._s).update(copy.deepcopy(state["inner"]))
        self._interpolant = copy.deepcopy(state["interpolant"])
        self.t, self.y = state["t"], list(state["y"])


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
        return {"opaque": {"arrays": {k: getattr(integ, k).copy() for k in self._ARRAYS},
                           "istate": integ.call_args[3], "atol": np.array(integ.call_args[1], copy=True),
                           "t": self.t, "y": list(self.y), "t_prev": self._t_prev}}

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


def _check_in_memory(fields, prefix, name):
    """SciPy's solvers keep Python objects in their state: such a state is this process's own
    (saved by getFMUstate), never read back from bytes."""
    state_fields.require_names(fields, [prefix + "opaque"])
    if not isinstance(fields[prefix + "opaque"], dict):
        raise StateError(f"a serialized state of solver {name!r}: only the compiled Radau's state "
                         "can be serialized")


SOLVERS = {"radau": CompiledRadauSolver, "scipy-radau": ScipyRadauSolver, "lsoda": LsodaSolver}
