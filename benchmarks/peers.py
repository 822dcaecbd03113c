"""What a user would write without this project: the same equations on NumPy arrays, integrated
with scipy.integrate.solve_ivp. Parameters and cases come from wcr (one source), the code is the
straightforward vectorised version a scientist would write."""
import numpy as np
from scipy.integrate import solve_ivp

from wcr.physics.cases import Case
from wcr.physics.parameters import Parameters


def make_rhs(p: Parameters, u: np.ndarray, F_a: float):
    L = p.l_f + p.l_r
    xw = np.array([p.l_f, p.l_f, -p.l_r, -p.l_r])          # wheel positions in the body frame
    yw = np.array([p.b / 2, -p.b / 2, p.b / 2, -p.b / 2])
    F0 = F_a * np.array([p.l_r, p.l_r, p.l_f, p.l_f]) / (2 * L)
    alpha = p.H / (2 * L) * np.array([-1.0, -1.0, 1.0, 1.0])
    beta = p.H / (p.b * L) * np.array([-p.l_r, p.l_r, -p.l_f, p.l_f])

    def rhs(t, x):
        X, Y, psi, vx, vy, om = x[:6]
        w = x[6:]
        sx = p.r * w - vx + yw * om
        sy = vy + xw * om
        s = np.hypot(sx, sy)
        phi = np.where(s > 1e-12, (2 / np.pi) * np.arctan(p.k_s * s) / np.maximum(s, 1e-300), 2 * p.k_s / np.pi)
        kx = p.mu_r * phi * sx
        ky = -p.mu_s * phi * sy
        A = np.array([[1 - kx @ alpha, -(kx @ beta)], [-(ky @ alpha), 1 - ky @ beta]])
        Sx, Sy = np.linalg.solve(A, np.array([kx @ F0, ky @ F0]))
        FN = F0 + alpha * Sx + beta * Sy
        Fx, Fy = kx * FN, ky * FN
        Mz = np.sum(xw * Fy - yw * Fx)
        c, sn = np.cos(psi), np.sin(psi)
        dx = np.empty(10)
        dx[0] = vx * c + vy * sn
        dx[1] = -vx * sn + vy * c
        dx[2] = -om
        dx[3] = Sx / p.m + vy * om - p.g * c
        dx[4] = Sy / p.m - vx * om - p.g * sn
        dx[5] = Mz / p.I_z
        dx[6:] = (u - p.c_r * w - p.r * Fx) / p.J_r
        return dx

    return rhs


def solve_case(case: Case, method: str, rtol: float, atol: float = None, p: Parameters = None):
    """Integrate a case segment by segment with solve_ivp; return (final state, steps, fevals).

    ``atol`` None: solve_ivp's own default (1e-6), as a user writes it; it is also the absolute
    tolerance the FMU's solver uses at rtol 1e-6 (rtol times one SI unit, modal.modal_atol).
    (Until 2026-12-20 it was rtol * 1e-3 = 1e-9: 2114 steps instead of 279 on Case 1, 25 times
    the time, for a pose error of 2.6e-10 m instead of 3.4e-10 m: a peer slowed by a tolerance
    1000 times tighter than the FMU's.)"""
    p = p or Parameters()
    x = np.array(case.initial_state())
    starts = [seg.start for seg in case.segments] + [case.stop_time]
    steps = fevals = 0
    for seg, t0, t1 in zip(case.segments, starts[:-1], starts[1:]):
        rhs = make_rhs(p, np.array(seg.torques), case.F_a)
        options = {} if atol is None else {"atol": atol}
        sol = solve_ivp(rhs, (t0, t1), x, method=method, rtol=rtol, **options)
        if not sol.success:
            raise RuntimeError(sol.message)
        x = sol.y[:, -1]
        steps += len(sol.t) - 1
        fevals += sol.nfev
    return x, steps, fevals
