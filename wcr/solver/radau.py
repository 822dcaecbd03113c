"""Radau IIA of order 5, compiled with the robot's right-hand side (the default solver).

The method, its step-size control and its Newton iteration are those of Hairer & Wanner, "Solving
Ordinary Differential Equations II", Sec. IV.8, in the form SciPy's ``Radau`` implements them
(the same decisions step by step, so the two take the same steps up to round-off; a test checks
it). What differs is where it runs: SciPy spends about 0.4 ms of NumPy bookkeeping per step and
calls a Python right-hand side; here the whole step, the model included, is one compiled call of
a few microseconds. The solver's state is a handful of NumPy arrays, so saving and restoring it
is an exact copy.

The method's constants are derived below from its nodes (collocation at the Radau points), not
typed in, and a test checks them against their closed forms.
"""
from __future__ import annotations

import math

import numpy as np

from ..physics import jit
from ..physics.jit import helper, kernel
from ..physics.modal import from_modal, modal_atol, to_modal
from ..physics.model import CONSTANT_NAMES, forces, published_outputs, state_derivative
from ..physics.parameters import INPUT_NAMES
from .base import JACOBIAN_SCALE, JACOBIAN_STEP

N = 10                           # states
NEWTON_MAXITER = 6
MIN_FACTOR = 0.2                 # bounds of one step-size change
MAX_FACTOR = 10.0
EPS = float(np.finfo(np.float64).eps)


def _method_constants():
    """Nodes C, the eigen-decomposition of the inverse Butcher matrix (T, TI, MU_REAL, MU_COMPLEX),
    the error-estimate weights E (in terms of the stage increments Z) and the dense-output
    matrix P (Q = Z^T P gives y(t_old + x h) = y_old + sum_j Q_j x^(j+1))."""
    s6 = math.sqrt(6.0)
    c = np.array([(4 - s6) / 10, (4 + s6) / 10, 1.0])
    lagrange = np.linalg.inv(np.vander(c, 3, increasing=True))    # l_j(tau) = sum_k L[k, j] tau^k
    a = np.array([[sum(c[i] ** (q + 1) / (q + 1) * lagrange[q, j] for q in range(3))
                   for j in range(3)] for i in range(3)])           # a_ij = int_0^c_i l_j
    a_inv = np.linalg.inv(a)
    values, vectors = np.linalg.eig(a_inv)
    real = int(np.argmin(abs(values.imag)))
    pair = int(np.argmax(values.imag))
    t = np.column_stack([vectors[:, real].real, vectors[:, pair].real, vectors[:, pair].imag])
    ti = np.linalg.inv(t)
    block = ti @ a_inv @ t        # diag(mu_real, [[alpha, -beta], [beta, alpha]])
    mu_real = float(block[0, 0])
    mu_complex = complex(block[1, 1], block[2, 1])
    # Embedded third-order formula with weight gamma0 = 1/mu_real on f(y0): its weights b_hat on
    # the stages satisfy gamma0 0^(k-1) + sum b_hat_i c_i^(k-1) = 1/k for k = 1, 2, 3.
    gamma0 = 1.0 / mu_real
    rhs = np.array([1.0 - gamma0, 0.5, 1.0 / 3.0])
    b_hat = np.linalg.solve(np.vander(c, 3, increasing=True).T, rhs)
    e = (b_hat - a[2]) @ a_inv / gamma0
    p = np.linalg.inv(np.array([[ci ** (j + 1) for j in range(3)] for ci in c])).T
    return c, t, ti, mu_real, mu_complex, e, p


C, T, TI, MU_REAL, MU_COMPLEX, E, P = _method_constants()
TI_COMPLEX = TI[1] + 1j * TI[2]

# Slots of the solver's scalar section.
S_T, S_H_ABS, S_H_ABS_OLD, S_ERROR_OLD, S_RTOL, S_CURRENT_JAC, S_HAVE_LU, S_HAVE_DENSE, \
    S_T_OLD, S_NEWTON_TOL, S_STEPS, S_NFEV, S_NJEV, S_NLU = range(14)
N_SCALARS = 14

# The solver's state is one float array ``w`` (so that a call passes few arguments: Numba's
# dispatch costs about 0.1 us per argument), the complex LU factors ``LUc`` and the pivots ``piv``.
# Sections of w, in order: model constants, inputs, scalars (slots above), state z, f(z), the
# previous step's z, dense-output coefficients Q (N x 3), Jacobian (N x N), real LU (N x N).
SECTIONS = (len(CONSTANT_NAMES), len(INPUT_NAMES), N_SCALARS, N, N, N, 3 * N, N * N, N * N)
OFFSETS = tuple(int(v) for v in np.cumsum((0,) + SECTIONS))
W_SIZE = OFFSETS[-1]
_K, _U, _S, _Z, _F, _ZOLD, _Q, _J, _LU, _END = OFFSETS
assert _K == 0                   # observe() passes w itself as the constants
assert len(INPUT_NAMES) == 7     # observe() and valid_at_end() read the inputs as a 7-tuple

#: Status codes of :func:`step`.
OK, STEP_TOO_SMALL, NOT_FINITE = 0, 1, 2


@helper
def rhs(k, u, z, out):
    """The robot's equations in modal coordinates: out = dz/dt at z."""
    d = to_modal(state_derivative(k, from_modal(z), u))
    for j in range(N):
        out[j] = d[j]


@helper
def jacobian(k, u, z, f0, J, s):
    """Forward-difference Jacobian at z (f0 = f(z)) into J."""
    zp = z.copy()
    fp = np.empty(N)
    for j in range(N):
        zj = z[j]
        zp[j] = zj + JACOBIAN_STEP * max(abs(zj), JACOBIAN_SCALE)
        h = zp[j] - zj
        rhs(k, u, zp, fp)
        for i in range(N):
            J[i, j] = (fp[i] - f0[i]) / h
        zp[j] = zj
    s[S_NFEV] += N
    s[S_NJEV] += 1


@helper
def lu_factor(A, piv):
    """LU decomposition with partial pivoting, in place (real or complex). Rows whose entry in a
    column is exactly zero are left untouched, so exact zeros of a block-triangular matrix stay
    exact."""
    n = A.shape[0]
    for j in range(n):
        p = j
        big = abs(A[j, j])
        for i in range(j + 1, n):
            if abs(A[i, j]) > big:
                big = abs(A[i, j])
                p = i
        piv[j] = p
        if p != j:
            for c in range(n):
                A[j, c], A[p, c] = A[p, c], A[j, c]
        d = A[j, j]
        if d == 0:
            continue
        for i in range(j + 1, n):
            if A[i, j] != 0:
                A[i, j] = A[i, j] / d
                m = A[i, j]
                for c in range(j + 1, n):
                    A[i, c] -= m * A[j, c]


@helper
def lu_solve(A, piv, b):
    """Solve with the factors of :func:`lu_factor`, overwriting b."""
    n = A.shape[0]
    for j in range(n):
        p = piv[j]
        if p != j:
            b[j], b[p] = b[p], b[j]
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= A[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= A[i, j] * b[j]
        b[i] = acc / A[i, i]


@helper
def _rms(v, scale):
    total = 0.0
    for j in range(v.shape[0]):
        q = v[j] / scale[j]
        total += q * q
    return math.sqrt(total / v.shape[0])


@helper
def _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old):
    if math.isnan(error_norm_old) or math.isnan(h_abs_old) or error_norm == 0:
        multiplier = 1.0
    else:
        multiplier = h_abs / h_abs_old * (error_norm_old / error_norm) ** 0.25
    return min(1.0, multiplier) * error_norm ** -0.25


@helper
def _newton(k, u, y, h, Z0, scale, tol, LU, LUc, piv, Z, s):
    """Simplified Newton iteration for the collocation system; Z holds the result.
    Returns (converged, iterations, convergence rate (nan if unknown))."""
    m_real = MU_REAL / h
    m_complex = MU_COMPLEX / h
    W = np.zeros((3, N))
    for a in range(3):
        for b in range(3):
            for j in range(N):
                W[a, j] += TI[a, b] * Z0[b, j]
    Z[:, :] = Z0
    F = np.empty((3, N))
    stage = np.empty(N)
    f_real = np.empty(N)
    f_complex = np.empty(N, dtype=np.complex128)
    scale3 = np.empty(3 * N)
    dW = np.empty(3 * N)
    for j in range(N):
        scale3[j] = scale3[N + j] = scale3[2 * N + j] = scale[j]
    dW_norm_old = math.nan
    rate = math.nan
    converged = False
    iteration = 0
    for iteration in range(NEWTON_MAXITER):
        finite = True
        for i in range(3):
            for j in range(N):
                stage[j] = y[j] + Z[i, j]
            rhs(k, u, stage, F[i])
            for j in range(N):
                if not math.isfinite(F[i, j]):
                    finite = False
        s[S_NFEV] += 3
        if not finite:
            break
        for j in range(N):
            f_real[j] = (F[0, j] * TI[0, 0] + F[1, j] * TI[0, 1] + F[2, j] * TI[0, 2]) - m_real * W[0, j]
            f_complex[j] = ((F[0, j] * TI_COMPLEX[0] + F[1, j] * TI_COMPLEX[1] + F[2, j] * TI_COMPLEX[2])
                            - m_complex * (W[1, j] + 1j * W[2, j]))
        lu_solve(LU, piv[0], f_real)
        lu_solve(LUc, piv[1], f_complex)
        for j in range(N):
            dW[j] = f_real[j]
            dW[N + j] = f_complex[j].real
            dW[2 * N + j] = f_complex[j].imag
        dW_norm = _rms(dW, scale3)
        if not math.isnan(dW_norm_old):
            rate = dW_norm / dW_norm_old
        if not math.isnan(rate) and (rate >= 1 or rate ** (NEWTON_MAXITER - iteration) / (1 - rate) * dW_norm > tol):
            break
        for j in range(N):
            W[0, j] += dW[j]
            W[1, j] += dW[N + j]
            W[2, j] += dW[2 * N + j]
        for a in range(3):
            for j in range(N):
                Z[a, j] = T[a, 0] * W[0, j] + T[a, 1] * W[1, j] + T[a, 2] * W[2, j]
        if dW_norm == 0 or (not math.isnan(rate) and rate / (1 - rate) * dW_norm < tol):
            converged = True
            break
        dW_norm_old = dW_norm
    return converged, iteration + 1, rate


@helper
def _views(w):
    """(k, u, s, z, f, z_old, Q, J, LU): the sections of the state array w, as views."""
    return (w[_K:_U], w[_U:_S], w[_S:_Z], w[_Z:_F], w[_F:_ZOLD], w[_ZOLD:_Q],
            w[_Q:_J].reshape((N, 3)), w[_J:_LU].reshape((N, N)), w[_LU:_END].reshape((N, N)))


@kernel("void(f8[::1], f8, f8[::1], f8)")
def start(w, t0, z0, rtol):
    """A new solver at (t0, z0) (w holds the constants and inputs): first step size by Hairer's
    rule (order 3, as SciPy), the Jacobian at z0."""
    k, u, s, y, f, _, _, J, _ = _views(w)
    s[:] = 0.0
    s[S_T] = t0
    s[S_RTOL] = rtol
    s[S_H_ABS_OLD] = s[S_ERROR_OLD] = math.nan
    s[S_NEWTON_TOL] = max(10 * EPS / rtol, min(0.03, rtol ** 0.5))
    y[:] = z0
    rhs(k, u, y, f)
    atol = modal_atol(y, rtol)
    scale = np.empty(N)
    for j in range(N):
        scale[j] = atol[j] + abs(y[j]) * rtol
    d0 = _rms(y, scale)
    d1 = _rms(f, scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    y1 = y + h0 * f
    f1 = np.empty(N)
    rhs(k, u, y1, f1)
    d2 = _rms(f1 - f, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** 0.25
    s[S_H_ABS] = min(100 * h0, h1)
    s[S_NFEV] += 2
    jacobian(k, u, y, f, J, s)
    s[S_CURRENT_JAC] = 1.0


@kernel("void(f8[::1], f8, f8[::1])")
def restart(w, t0, z0):
    """Go on from (t0, z0) with the inputs now in w: the step size and the Jacobian are kept as
    first guesses (Radau is a one-step method; nothing else carries over)."""
    k, u, s, y, f, _, _, _, _ = _views(w)
    s[S_T] = t0
    y[:] = z0
    rhs(k, u, y, f)
    s[S_NFEV] += 1
    s[S_H_ABS_OLD] = s[S_ERROR_OLD] = math.nan
    s[S_HAVE_LU] = 0.0
    s[S_HAVE_DENSE] = 0.0
    s[S_CURRENT_JAC] = 0.0


@kernel("i8(f8[::1], c16[:, ::1], i8[:, ::1])")
def step(w, LUc, piv):
    """One accepted step of Radau IIA (or a status code saying why there is none)."""
    return _one_step(w, LUc, piv)


@helper
def _one_step(w, LUc, piv):
    """:func:`step` (callable from compiled code: :func:`advance`)."""
    k, u, s, y, f, y_old, Q, J, LU = _views(w)
    t = s[S_T]
    rtol = s[S_RTOL]
    min_step = 10 * abs(np.nextafter(t, np.inf) - t)
    h_abs = s[S_H_ABS]
    h_abs_old = s[S_H_ABS_OLD]
    error_norm_old = s[S_ERROR_OLD]
    if h_abs < min_step:
        h_abs = min_step
        h_abs_old = error_norm_old = math.nan
    atol = modal_atol(y, rtol)
    scale = np.empty(N)
    Z0 = np.zeros((3, N))
    Z = np.empty((3, N))
    stage = np.empty(N)
    y_new = np.empty(N)
    error = np.empty(N)
    ZE = np.empty(N)
    rejected = False
    n_iter = 0
    rate = math.nan
    error_norm = 0.0
    safety = 0.0
    while True:
        if not h_abs >= min_step:       # (NaN included: no step size, no step)
            return STEP_TOO_SMALL
        t_new = t + h_abs
        if not math.isfinite(t_new):    # beyond the largest time: no step (it looped for ever)
            return NOT_FINITE
        h = t_new - t
        h_abs = abs(h)
        if s[S_HAVE_DENSE] != 0:
            for i in range(3):
                _interpolate(w, t + h * C[i], stage)     # the last step's polynomial, extended
                for j in range(N):
                    Z0[i, j] = stage[j] - y[j]
        else:
            Z0[:, :] = 0.0
        for j in range(N):
            scale[j] = atol[j] + abs(y[j]) * rtol
        converged = False
        while not converged:
            if s[S_HAVE_LU] == 0:
                for i in range(N):
                    for j in range(N):
                        LU[i, j] = -J[i, j]
                        LUc[i, j] = -J[i, j]
                    LU[i, i] += MU_REAL / h
                    LUc[i, i] += MU_COMPLEX / h
                lu_factor(LU, piv[0])
                lu_factor(LUc, piv[1])
                s[S_HAVE_LU] = 1.0
                s[S_NLU] += 2
            converged, n_iter, rate = _newton(k, u, y, h, Z0, scale, s[S_NEWTON_TOL], LU, LUc,
                                              piv, Z, s)
            if not converged:
                if s[S_CURRENT_JAC] != 0:
                    break
                jacobian(k, u, y, f, J, s)
                s[S_CURRENT_JAC] = 1.0
                s[S_HAVE_LU] = 0.0
        if not converged:
            h_abs *= 0.5
            s[S_HAVE_LU] = 0.0
            continue
        for j in range(N):
            y_new[j] = y[j] + Z[2, j]
            ZE[j] = (Z[0, j] * E[0] + Z[1, j] * E[1] + Z[2, j] * E[2]) / h
            error[j] = f[j] + ZE[j]
        lu_solve(LU, piv[0], error)
        for j in range(N):
            scale[j] = atol[j] + max(abs(y[j]), abs(y_new[j])) * rtol
        error_norm = _rms(error, scale)
        safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
        if rejected and error_norm > 1:
            for j in range(N):
                stage[j] = y[j] + error[j]
            rhs(k, u, stage, error)
            s[S_NFEV] += 1
            for j in range(N):
                error[j] += ZE[j]
            lu_solve(LU, piv[0], error)
            error_norm = _rms(error, scale)
        if error_norm > 1:
            factor = _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old)
            h_abs *= max(MIN_FACTOR, safety * factor)
            s[S_HAVE_LU] = 0.0
            rejected = True
        else:
            break
    recompute_jac = n_iter > 2 and rate > 1e-3
    factor = _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old)
    factor = min(MAX_FACTOR, safety * factor)
    if not recompute_jac and factor < 1.2:
        factor = 1.0
    else:
        s[S_HAVE_LU] = 0.0
    for j in range(N):
        if not math.isfinite(y_new[j]):
            return NOT_FINITE
    y_old[:] = y
    y[:] = y_new
    rhs(k, u, y, f)
    s[S_NFEV] += 1
    if recompute_jac:
        jacobian(k, u, y, f, J, s)
        s[S_CURRENT_JAC] = 1.0
    else:
        s[S_CURRENT_JAC] = 0.0
    s[S_H_ABS_OLD] = s[S_H_ABS]
    s[S_ERROR_OLD] = error_norm
    s[S_H_ABS] = h_abs * factor
    s[S_T_OLD] = t
    s[S_T] = t_new
    for j in range(N):
        Q[j, 0] = Z[0, j] * P[0, 0] + Z[1, j] * P[1, 0] + Z[2, j] * P[2, 0]
        Q[j, 1] = Z[0, j] * P[0, 1] + Z[1, j] * P[1, 1] + Z[2, j] * P[2, 1]
        Q[j, 2] = Z[0, j] * P[0, 2] + Z[1, j] * P[1, 2] + Z[2, j] * P[2, 2]
    s[S_HAVE_DENSE] = 1.0
    s[S_STEPS] += 1
    return OK


@helper
def _interpolate(w, t, out):
    """out = the modal state at t (indexing w directly: making its section views costs more than
    the interpolation, and this runs at every communication step)."""
    t_new = w[_S + S_T]
    if t == t_new or w[_S + S_HAVE_DENSE] == 0:
        for j in range(N):
            out[j] = w[_Z + j]
        return
    t_old = w[_S + S_T_OLD]
    x = (t - t_old) / (t_new - t_old)
    x2 = x * x
    x3 = x2 * x
    for j in range(N):
        q = _Q + 3 * j
        out[j] = w[_ZOLD + j] + w[q] * x + w[q + 1] * x2 + w[q + 2] * x3


@kernel("void(f8[::1], f8, f8[::1])")
def interpolate(w, t, out):
    """The modal state at t within the last step (the step's end point exactly at its end)."""
    _interpolate(w, t, out)


@kernel("void(f8[::1], f8, f8[::1])")
def observe(w, t, out):
    """The state and every published output at t within the last step: out[:10] is the state
    (X, Y, psi, ...), out[10:] the values of model.OUTPUT_NAMES."""
    _observe(w, t, out)


@kernel("void(f8[::1], f8[::1], f8[::1])")
def observe_many(w, times, out):
    """:func:`observe` at each of ``times`` (within the last step): row k of ``out`` (its
    out.size // times.size values from k times that many on) for times[k], the same numbers."""
    if times.size == 0:
        return
    width = out.size // times.size
    for k in range(times.size):
        _observe(w, times[k], out[k * width:(k + 1) * width])


@helper
def _observe(w, t, out):
    _interpolate(w, t, out)
    x = from_modal(out)
    u = (w[_U], w[_U + 1], w[_U + 2], w[_U + 3], w[_U + 4], w[_U + 5], w[_U + 6])
    values = published_outputs(w, x, u)         # the constants are w's first section
    for j in range(N):
        out[j] = x[j]
    for j in range(len(values)):
        out[N + j] = values[j]


@kernel("b1(f8[::1], f8)")
def valid_at_end(w, sliding_limit):
    """False if at the last step's end a normal force is not positive or a contact slides sideways
    faster than ``sliding_limit`` (m/s): the cheap test the integrator makes at every step before
    it locates a violation with the Python model."""
    return _valid_at_end(w, sliding_limit)


@helper
def _valid_at_end(w, sliding_limit):
    """:func:`valid_at_end` (callable from compiled code: :func:`advance`)."""
    x = from_modal(w[_Z:_F])
    u = (w[_U], w[_U + 1], w[_U + 2], w[_U + 3], w[_U + 4], w[_U + 5], w[_U + 6])
    _, s_y, F_N, _, _, _, _, _ = forces(w, x, u)
    for i in range(4):
        if not F_N[i] > 0 or abs(s_y[i]) > sliding_limit:
            return False
    return True


#: What advance returns besides the steps it took (advance's result is 8 * steps + one of them):
#: t_end reached; the last step's end failed valid_at_end; ``limit`` steps taken short of t_end.
REACHED, INVALID_END, AT_LIMIT = 0, 1, 2
_FAILED = 3                     # + step's status: that step was not taken


@kernel("i8(f8[::1], c16[:, ::1], i8[:, ::1], f8, f8, i8)")
def advance(w, LUc, piv, t_end, sliding_limit, limit):
    """Steps of :func:`step`, each followed by :func:`valid_at_end`, until the solver's time
    reaches t_end, at most ``limit`` of them: what the integrator's loop does step by step, in
    one call (the same numbers). Returns 8 * (steps taken) + REACHED, INVALID_END (the last
    step taken ended where valid_at_end is false: the integrator locates the violation),
    AT_LIMIT, or _FAILED + step's status (a step that was not taken, w as step left it)."""
    taken = 0
    while w[_S + S_T] < t_end:
        if taken >= limit:
            return 8 * taken + AT_LIMIT
        status = _one_step(w, LUc, piv)
        if status != OK:
            return 8 * taken + _FAILED + status
        taken += 1
        if not _valid_at_end(w, sliding_limit):
            return 8 * taken + INVALID_END
    return 8 * taken + REACHED


@kernel("i8(f8[:, ::1], c16[:, :, ::1], i8[:, :, ::1], i8, i8, f8)")
def look_ahead(W, LUC, PIV, have, count, sliding_limit):
    """The solver's next steps taken ahead, the inputs held: row j of W, LUC, PIV is its whole
    state after the step from row j - 1 (row 0 its state now), for j = have, ..., count - 1.
    Each step is :func:`advance`'s, with its valid_at_end test; the first that fails or ends
    where the test fails is not kept (its row holds the failed attempt and is not counted), so
    the rows hold only steps that advance would take and go on from. Returns how many rows hold
    a state."""
    j = have
    while j < count:
        W[j, :] = W[j - 1]
        LUC[j, :, :] = LUC[j - 1]
        PIV[j, :, :] = PIV[j - 1]
        if _one_step(W[j], LUC[j], PIV[j]) != OK or not _valid_at_end(W[j], sliding_limit):
            return j
        j += 1
    return j


@kernel("i8(f8[:, ::1], i8, i8, b1, f8, f8, f8, i8, f8[::1], f8[::1])")
def observe_ahead(W, lo, hi, counted, start, size, first, count, times, out):
    """:func:`observe` at the times a master's next steps will reach within the steps in rows lo,
    ..., hi - 1 of W (the solver's state now, then its steps taken ahead: look_ahead), each time
    from the interpolant of the first of them that reaches it, at most ``count`` times, into
    times[k] and row k of ``out`` (its out.size // times.size values from k times that many on);
    returns how many. ``counted``: a master that counts its steps, start + k * size for k =
    first, first + 1, ... (``first`` a whole number); else one that adds them up: first, first +
    size, first + size + size, ... The same times as the robot slave's _next_times makes in
    Python, the same numbers as observe."""
    width = out.size // times.size
    k = first
    point = start + k * size if counted else first
    n = 0
    for j in range(lo, hi):
        w = W[j]
        t_max = w[_S + S_T]
        while point <= t_max and n < count:
            times[n] = point
            _observe(w, point, out[n * width:(n + 1) * width])
            n += 1
            if counted:
                k += 1.0
                point = start + k * size
            else:
                point = point + size
    return n


@kernel("void(f8[::1], f8, f8[::1])")
def state_at(w, t, out):
    """out[:10] = the state (X, Y, psi, ...) at t within the last step, as :func:`observe` gives
    it (without the outputs)."""
    _interpolate(w, t, out)
    x = from_modal(out)
    for j in range(N):
        out[j] = x[j]


#: The entry points, compiled together with everything they call.
ENTRY_POINTS = ("start", "restart", "step", "interpolate", "observe", "observe_many", "valid_at_end",
                "advance", "state_at", "observe_ahead", "look_ahead")
#: The extension module the FMU's build compiles them into (jit.compile_ahead_of_time).
EXTENSION = "_radau_aot"


def compiled():
    """The entry points compiled (see jit.compiled: ahead of time, else by Numba), or None."""
    return jit.compiled(__name__, {name: globals()[name] for name in ENTRY_POINTS}, EXTENSION)
