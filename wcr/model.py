"""The equations of the wall-climbing robot, grouped as the paper groups them (its Figure 2).

Wheel quantities are 4-tuples in the order 1 front-left, 2 front-right, 3 rear-left, 4 rear-right.
Everything is in SI units and plain Python floats: for a 10-state system a float right-hand side is
about 15 times cheaper than the same on numpy arrays, and the integrator calls it thousands of times.

Two variants share this code (``../docs/model.md`` explains them):
* the consistent model (default), with the sign corrections of the project's specification;
* ``paper_signs=True``: the printed Eqs. 1-7, kept to show why they diverge.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence

from .parameters import Parameters

_TWO_OVER_PI = 2.0 / math.pi

#: Names of the published outputs of :meth:`Model.evaluate`, in order (besides the state).
OUTPUT_NAMES = (
    "s_x1", "s_x2", "s_x3", "s_x4", "s_y1", "s_y2", "s_y3", "s_y4",
    "F_N1", "F_N2", "F_N3", "F_N4", "F_x1", "F_x2", "F_x3", "F_x4",
    "F_y1", "F_y2", "F_y3", "F_y4", "a_x", "a_y",
)


# --- Eq. 8: wheel slips -----------------------------------------------------------------------

def wheel_slips(r, b, l_f, l_r, v_x, v_y, omega, omega_r):
    """Longitudinal and lateral slip velocities of the four contact points, m/s (Eq. 8).

    s_xi > 0: the wheel surface runs backwards over the wall faster than the body moves (driving);
    s_yi: leftward sliding velocity of the contact point.
    """
    half_b_omega = 0.5 * b * omega
    w1, w2, w3, w4 = omega_r
    s_x = (r * w1 - v_x + half_b_omega, r * w2 - v_x - half_b_omega,
           r * w3 - v_x + half_b_omega, r * w4 - v_x - half_b_omega)
    s_yf = v_y + l_f * omega
    s_yr = v_y - l_r * omega
    return s_x, (s_yf, s_yf, s_yr, s_yr)


# --- Eq. 7: friction and yaw moment ---------------------------------------------------------

def friction_gain(k_s, s):
    """phi(s) = S_f(s)/s with S_f(s) = (2/pi) atan(k_s s), in s/m; smooth and even, phi(0) = 2 k_s/pi.

    Near s = 0 the quotient atan(z)/z is evaluated by its series, never as 0/0.
    """
    z = k_s * s
    if z < 1e-3:
        z2 = z * z
        return _TWO_OVER_PI * k_s * (1.0 - z2 * (1.0 / 3.0 - z2 * 0.2))
    return _TWO_OVER_PI * math.atan(z) / s


def friction_coefficients(k_s, mu_r, mu_s, s_x, s_y, lateral_sign):
    """Friction force per newton of normal force, (k_xi, k_yi), from the slips (Eq. 7).

    F_xi = k_xi F_Ni and F_yi = k_yi F_Ni. ``lateral_sign`` is -1 in the consistent model (the
    lateral force opposes the sliding of the contact point) and +1 with the printed sign.
    """
    k_x = []
    k_y = []
    for sx, sy in zip(s_x, s_y):
        phi = friction_gain(k_s, math.sqrt(sx * sx + sy * sy))
        k_x.append(mu_r * phi * sx)
        k_y.append(lateral_sign * mu_s * phi * sy)
    return k_x, k_y


def yaw_moment(b, l_f, l_r, F_x, F_y):
    """Moment of the friction forces about the centre of mass, N m, counter-clockwise > 0 (Eq. 7)."""
    return (l_f * (F_y[0] + F_y[1]) + 0.5 * b * (-F_x[0] + F_x[1] - F_x[2] + F_x[3])
            - l_r * (F_y[2] + F_y[3]))


# --- Eqs. 1-4: normal forces, with the algebraic loop through the friction solved exactly --------

def normal_forces(F0, alpha, beta, k_x, k_y):
    """Normal forces F_Ni, N, and the friction resultants (S_x, S_y), N (Eqs. 1-4 with Eq. 7).

    The normal forces depend on the friction resultants (load transfer) and the friction on the
    normal forces: F_N = F0 + alpha S_x + beta S_y with S_x = sum k_xi F_Ni, S_y = sum k_yi F_Ni.
    That loop is linear, so it is solved here in closed form (a 2x2 system; no iteration, no delay).
    """
    kxa = kxb = kya = kyb = kx0 = ky0 = 0.0
    for kx, ky, f0, a, c in zip(k_x, k_y, F0, alpha, beta):
        kxa += kx * a
        kxb += kx * c
        kya += ky * a
        kyb += ky * c
        kx0 += kx * f0
        ky0 += ky * f0
    a11 = 1.0 - kxa
    a22 = 1.0 - kyb
    det = a11 * a22 - kxb * kya
    S_x = (kx0 * a22 + kxb * ky0) / det
    S_y = (a11 * ky0 + kya * kx0) / det
    F_N = tuple(f0 + a * S_x + c * S_y for f0, a, c in zip(F0, alpha, beta))
    return F_N, S_x, S_y


# --- Eq. 6: body dynamics; Eq. 9: wheel dynamics; Eq. 5: kinematics -----------------------------

def body_dynamics(m, I_z, g, psi, v_x, v_y, omega, S_x, S_y, M_z):
    """(v_x_dot, v_y_dot, omega_dot) in m/s2, m/s2, rad/s2 (Eq. 6); gravity is (-g cos psi, -g sin psi)."""
    return (S_x / m + v_y * omega - g * math.cos(psi),
            S_y / m - v_x * omega - g * math.sin(psi),
            M_z / I_z)


def wheel_dynamics(J_r, c_r, r, omega_r, u_r, F_x):
    """Wheel spin accelerations, rad/s2: J_r omega_ri_dot + c_r omega_ri = u_ri - r F_xi (Eq. 9)."""
    return tuple((u - c_r * w - r * fx) / J_r for w, u, fx in zip(omega_r, u_r, F_x))


def kinematics(psi, v_x, v_y, omega, yaw_sign):
    """(X_dot, Y_dot, psi_dot), m/s and rad/s (Eq. 5); psi_dot = yaw_sign * omega (-1 consistent)."""
    c = math.cos(psi)
    s = math.sin(psi)
    return v_x * c + v_y * s, -v_x * s + v_y * c, yaw_sign * omega


class Evaluation(NamedTuple):
    """Everything the model computes at one state and input."""
    derivatives: list
    s_x: tuple
    s_y: tuple
    F_N: tuple
    F_x: tuple
    F_y: tuple
    a_x: float
    a_y: float

    def outputs(self) -> tuple:
        """The values of :data:`OUTPUT_NAMES`, in order."""
        return (*self.s_x, *self.s_y, *self.F_N, *self.F_x, *self.F_y, self.a_x, self.a_y)


class Model:
    """The robot's equations for one parameter set and variant.

    ``x`` is the state (X, Y, psi, v_x, v_y, omega, omega_r1..4) and ``u`` the inputs
    (u_r1..u_r4 in N m, F_a in N), both sequences of floats.
    """

    def __init__(self, parameters: Parameters | None = None, paper_signs: bool = False):
        p = parameters if parameters is not None else Parameters()
        self.parameters = p
        self.paper_signs = bool(paper_signs)
        L = p.l_f + p.l_r
        # sigma: sign of the CoM acceleration in the load-transfer terms (a_xc = sigma a_x);
        # lam: sign of the lateral load-transfer term. Consistent: (+1, -1); printed: (-1, +1).
        sigma, lam = (-1.0, 1.0) if paper_signs else (1.0, -1.0)
        self._lateral_sign = 1.0 if paper_signs else -1.0
        self._yaw_sign = 1.0 if paper_signs else -1.0
        self._axle_share = (p.l_r / (2 * L), p.l_r / (2 * L), p.l_f / (2 * L), p.l_f / (2 * L))
        longitudinal = (-1.0, -1.0, 1.0, 1.0)
        lateral = (p.l_r, -p.l_r, p.l_f, -p.l_f)
        self._alpha = tuple(sigma * p.H / (2 * L) * e for e in longitudinal)
        self._beta = tuple(lam * sigma * p.H / (p.b * L) * e for e in lateral)
        # With a_xc = -a_x the gravity terms no longer cancel into S_x: they stay as a load term.
        self._gravity_x = tuple((1 - sigma) * p.m * p.g * p.H / (2 * L) * e for e in longitudinal)
        self._gravity_y = tuple(lam * (1 - sigma) * p.m * p.g * p.H / (p.b * L) * e for e in lateral)

    def load_terms(self, psi: float, F_a: float):
        """(F0, alpha, beta) of F_N = F0 + alpha S_x + beta S_y, Eqs. 1-4."""
        if self.paper_signs:
            c, s = math.cos(psi), math.sin(psi)
            F0 = tuple(F_a * share + gx * c + gy * s for share, gx, gy
                       in zip(self._axle_share, self._gravity_x, self._gravity_y))
        else:
            F0 = tuple(F_a * share for share in self._axle_share)
        return F0, self._alpha, self._beta

    def evaluate(self, x: Sequence[float], u: Sequence[float]) -> Evaluation:
        """State derivative and every published output at state ``x`` and input ``u``."""
        p = self.parameters
        _, _, psi, v_x, v_y, omega = x[:6]
        omega_r = x[6:10]
        s_x, s_y = wheel_slips(p.r, p.b, p.l_f, p.l_r, v_x, v_y, omega, omega_r)
        k_x, k_y = friction_coefficients(p.k_s, p.mu_r, p.mu_s, s_x, s_y, self._lateral_sign)
        F0, alpha, beta = self.load_terms(psi, u[4])
        F_N, S_x, S_y = normal_forces(F0, alpha, beta, k_x, k_y)
        F_x = tuple(k * f for k, f in zip(k_x, F_N))
        F_y = tuple(k * f for k, f in zip(k_y, F_N))
        M_z = yaw_moment(p.b, p.l_f, p.l_r, F_x, F_y)
        v_x_dot, v_y_dot, omega_dot = body_dynamics(p.m, p.I_z, p.g, psi, v_x, v_y, omega, S_x, S_y, M_z)
        wheels_dot = wheel_dynamics(p.J_r, p.c_r, p.r, omega_r, u[:4], F_x)
        X_dot, Y_dot, psi_dot = kinematics(psi, v_x, v_y, omega, self._yaw_sign)
        derivatives = [X_dot, Y_dot, psi_dot, v_x_dot, v_y_dot, omega_dot, *wheels_dot]
        # Body-frame accelerations of the centre of mass (not the time derivatives of v_x, v_y).
        a_x = v_x_dot - omega * v_y
        a_y = v_y_dot + omega * v_x
        return Evaluation(derivatives, s_x, s_y, F_N, F_x, F_y, a_x, a_y)

    def derivatives(self, t: float, x: Sequence[float], u: Sequence[float]) -> list:
        """dx/dt at state ``x`` and input ``u`` (``t`` is unused: the model is autonomous)."""
        return self.evaluate(x, u).derivatives
