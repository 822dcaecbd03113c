"""The equations of the wall-climbing robot, grouped as the paper groups them (its Figure 2).

Wheel quantities are 4-tuples in the order 1 front-left, 2 front-right, 3 rear-left, 4 rear-right.
Everything is in SI units and plain floats and tuples, so that the same functions run in Python
(about 15 times cheaper than on NumPy arrays for 10 states) and compiled inside the solver
(radau.py; ``@jitable`` only registers them for that, see jit.py).

Two variants share this code (``../docs/model.md`` explains them):
* the consistent model (default), with the sign corrections of the project's specification;
* ``paper_signs=True``: the printed Eqs. 1-7, kept to show why they diverge.

Beyond the paper, both take an external force at the centre of mass (inputs F_dX, F_dY, world
frame; the equations E1-E4 of ``../docs/model.md``).
"""
from __future__ import annotations

import math
from math import atan, cos, sin, sqrt
from typing import NamedTuple, Sequence

from .jit import jitable
from .parameters import PAPER_INPUT_COUNT, Parameters

_TWO_OVER_PI = 2.0 / math.pi

#: Names of the published outputs of :meth:`Model.evaluate`, in order (besides the state).
OUTPUT_NAMES = (
    "s_x1", "s_x2", "s_x3", "s_x4", "s_y1", "s_y2", "s_y3", "s_y4",
    "F_N1", "F_N2", "F_N3", "F_N4", "F_x1", "F_x2", "F_x3", "F_x4",
    "F_y1", "F_y2", "F_y3", "F_y4", "a_x", "a_y", "S_f1", "S_f2", "S_f3", "S_f4",
)


# --- Eq. 8: wheel slips -----------------------------------------------------------------------

@jitable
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

@jitable
def friction_gain(k_s, s):
    """phi(s) = S_f(s)/s with S_f(s) = (2/pi) atan(k_s s), in s/m; smooth and even, phi(0) = 2 k_s/pi.

    Near s = 0 the quotient atan(z)/z is evaluated by its series, never as 0/0.
    """
    z = k_s * s
    if z < 1e-3:
        z2 = z * z
        return _TWO_OVER_PI * k_s * (1.0 - z2 * (1.0 / 3.0 - z2 * 0.2))
    return _TWO_OVER_PI * atan(z) / s


@jitable
def friction_use(k_s, s_x, s_y):
    """S_f(s_i) = (2/pi) atan(k_s s_i) of the four wheels, in [0, 1) (Eq. 7's friction curve).

    It is how much of the available friction each wheel uses: by Eq. 7,
    (F_xi / (mu_r F_Ni))^2 + (F_yi / (mu_s F_Ni))^2 = S_f(s_i)^2, so 0 is a freely rolling wheel
    and values near 1 a wheel that can give no more force (any more demand makes it slide).
    """
    return (_TWO_OVER_PI * atan(k_s * sqrt(s_x[0] * s_x[0] + s_y[0] * s_y[0])),
            _TWO_OVER_PI * atan(k_s * sqrt(s_x[1] * s_x[1] + s_y[1] * s_y[1])),
            _TWO_OVER_PI * atan(k_s * sqrt(s_x[2] * s_x[2] + s_y[2] * s_y[2])),
            _TWO_OVER_PI * atan(k_s * sqrt(s_x[3] * s_x[3] + s_y[3] * s_y[3])))


@jitable
def friction_coefficients(k_s, mu_r, mu_s, s_x, s_y, lateral_sign):
    """Friction force per newton of normal force, (k_xi, k_yi), from the slips (Eq. 7).

    F_xi = k_xi F_Ni and F_yi = k_yi F_Ni. ``lateral_sign`` is -1 in the consistent model (the
    lateral force opposes the sliding of the contact point) and +1 with the printed sign.
    """
    sx1, sx2, sx3, sx4 = s_x
    sy1, sy2, sy3, sy4 = s_y
    phi1 = friction_gain(k_s, sqrt(sx1 * sx1 + sy1 * sy1))
    phi2 = friction_gain(k_s, sqrt(sx2 * sx2 + sy2 * sy2))
    phi3 = friction_gain(k_s, sqrt(sx3 * sx3 + sy3 * sy3))
    phi4 = friction_gain(k_s, sqrt(sx4 * sx4 + sy4 * sy4))
    c = lateral_sign * mu_s
    return ((mu_r * phi1 * sx1, mu_r * phi2 * sx2, mu_r * phi3 * sx3, mu_r * phi4 * sx4),
            (c * phi1 * sy1, c * phi2 * sy2, c * phi3 * sy3, c * phi4 * sy4))


@jitable
def yaw_moment(b, l_f, l_r, F_x, F_y):
    """Moment of the friction forces about the centre of mass, N m, counter-clockwise > 0 (Eq. 7)."""
    return (l_f * (F_y[0] + F_y[1]) + 0.5 * b * (-F_x[0] + F_x[1] - F_x[2] + F_x[3])
            - l_r * (F_y[2] + F_y[3]))


# --- Eqs. 1-4: normal forces, with the algebraic loop through the friction solved exactly --------

@jitable
def normal_forces(F0, alpha, beta, k_x, k_y):
    """Normal forces F_Ni, N, and the friction resultants (S_x, S_y), N (Eqs. 1-4 with Eq. 7).

    The normal forces depend on the friction resultants (load transfer) and the friction on the
    normal forces: F_N = F0 + alpha S_x + beta S_y with S_x = sum k_xi F_Ni, S_y = sum k_yi F_Ni.
    That loop is linear, so it is solved here in closed form (a 2x2 system; no iteration, no delay).
    Sums run over (1 + 2) + (3 + 4) so that a left-right mirror of the inputs mirrors the result
    exactly.
    """
    f1, f2, f3, f4 = F0
    a1, a2, a3, a4 = alpha
    c1, c2, c3, c4 = beta
    x1, x2, x3, x4 = k_x
    y1, y2, y3, y4 = k_y
    kxa = (x1 * a1 + x2 * a2) + (x3 * a3 + x4 * a4)
    kxb = (x1 * c1 + x2 * c2) + (x3 * c3 + x4 * c4)
    kya = (y1 * a1 + y2 * a2) + (y3 * a3 + y4 * a4)
    kyb = (y1 * c1 + y2 * c2) + (y3 * c3 + y4 * c4)
    kx0 = (x1 * f1 + x2 * f2) + (x3 * f3 + x4 * f4)
    ky0 = (y1 * f1 + y2 * f2) + (y3 * f3 + y4 * f4)
    a11 = 1.0 - kxa
    a22 = 1.0 - kyb
    det = a11 * a22 - kxb * kya
    S_x = (kx0 * a22 + kxb * ky0) / det
    S_y = (a11 * ky0 + kya * kx0) / det
    F_N = (f1 + a1 * S_x + c1 * S_y, f2 + a2 * S_x + c2 * S_y,
           f3 + a3 * S_x + c3 * S_y, f4 + a4 * S_x + c4 * S_y)
    return F_N, S_x, S_y


# --- Eq. 6: body dynamics; Eq. 9: wheel dynamics; Eq. 5: kinematics -----------------------------

@jitable
def external_force(c, s, F_dX, F_dY):
    """(F_dx, F_dy), N: the external force on the centre of mass, given in the world frame
    (F_dX up the wall, F_dY across it), in the body frame at heading psi, with c = cos psi and
    s = sin psi (E1; projected as gravity is: body x is (cos psi, -sin psi) in (X, Y))."""
    return F_dX * c - F_dY * s, F_dX * s + F_dY * c


@jitable
def body_dynamics(m, I_z, g, psi, v_x, v_y, omega, S_x, S_y, M_z, F_dx, F_dy):
    """(v_x_dot, v_y_dot, omega_dot) in m/s2, m/s2, rad/s2 (Eq. 6 with E2); gravity is
    (-g cos psi, -g sin psi), the external force (F_dx, F_dy) in N acts at the centre of mass."""
    return (S_x / m + v_y * omega - g * cos(psi) + F_dx / m,
            S_y / m - v_x * omega - g * sin(psi) + F_dy / m,
            M_z / I_z)


@jitable
def wheel_dynamics(J_r, c_r, r, omega_r, u_r, F_x):
    """Wheel spin accelerations, rad/s2: J_r omega_ri_dot + c_r omega_ri = u_ri - r F_xi (Eq. 9)."""
    w1, w2, w3, w4 = omega_r
    return ((u_r[0] - c_r * w1 - r * F_x[0]) / J_r, (u_r[1] - c_r * w2 - r * F_x[1]) / J_r,
            (u_r[2] - c_r * w3 - r * F_x[2]) / J_r, (u_r[3] - c_r * w4 - r * F_x[3]) / J_r)


@jitable
def kinematics(psi, v_x, v_y, omega, yaw_sign):
    """(X_dot, Y_dot, psi_dot), m/s and rad/s (Eq. 5); psi_dot = yaw_sign * omega (-1 consistent)."""
    c = cos(psi)
    s = sin(psi)
    return v_x * c + v_y * s, -v_x * s + v_y * c, yaw_sign * omega


# --- all groups together ------------------------------------------------------------------------

#: Layout of the flat tuple of constants that :func:`forces` reads (``Model.constants``): the
#: parameters the equations use, the variant's signs, then the 4-vectors of Eqs. 1-4.
CONSTANT_NAMES = ("r", "b", "l_f", "l_r", "k_s", "mu_r", "mu_s", "m", "I_z", "g", "J_r", "c_r",
                  "lateral_sign", "yaw_sign",
                  *(f"share_{i}" for i in range(1, 5)), *(f"alpha_{i}" for i in range(1, 5)),
                  *(f"beta_{i}" for i in range(1, 5)), *(f"gravity_x{i}" for i in range(1, 5)),
                  *(f"gravity_y{i}" for i in range(1, 5)), *(f"external_x{i}" for i in range(1, 5)),
                  *(f"external_y{i}" for i in range(1, 5)))


@jitable
def forces(k, x, u):
    """Every equation group at state ``x`` and input ``u`` with constants ``k`` (CONSTANT_NAMES).

    Returns (s_x, s_y, F_N, F_x, F_y, (v_x_dot, v_y_dot, omega_dot), wheel accelerations,
    (X_dot, Y_dot, psi_dot)). ``x``, ``u`` and ``k`` are indexable (tuples, lists or arrays), so
    the same function runs in Python and compiled.
    """
    r, b, l_f, l_r, k_s, mu_r, mu_s = k[0], k[1], k[2], k[3], k[4], k[5], k[6]
    m, I_z, g, J_r, c_r, lateral_sign, yaw_sign = k[7], k[8], k[9], k[10], k[11], k[12], k[13]
    psi, v_x, v_y, omega = x[2], x[3], x[4], x[5]
    omega_r = (x[6], x[7], x[8], x[9])
    u_r = (u[0], u[1], u[2], u[3])
    F_a = u[4]
    s_x, s_y = wheel_slips(r, b, l_f, l_r, v_x, v_y, omega, omega_r)                  # Eq. 8
    k_x, k_y = friction_coefficients(k_s, mu_r, mu_s, s_x, s_y, lateral_sign)         # Eq. 7
    c, s = cos(psi), sin(psi)
    F_dx, F_dy = external_force(c, s, u[5], u[6])                                     # E1
    # Eqs. 1-4: F_N = F0 + alpha S_x + beta S_y. F0 is the adhesion force's share per wheel plus,
    # with the printed signs only, a gravity term and the external force's like term (E4; their
    # coefficients are exactly 0 otherwise).
    F0 = (F_a * k[14] + k[26] * c + k[30] * s + k[34] * F_dx + k[38] * F_dy,
          F_a * k[15] + k[27] * c + k[31] * s + k[35] * F_dx + k[39] * F_dy,
          F_a * k[16] + k[28] * c + k[32] * s + k[36] * F_dx + k[40] * F_dy,
          F_a * k[17] + k[29] * c + k[33] * s + k[37] * F_dx + k[41] * F_dy)
    alpha = (k[18], k[19], k[20], k[21])
    beta = (k[22], k[23], k[24], k[25])
    F_N, S_x, S_y = normal_forces(F0, alpha, beta, k_x, k_y)
    F_x = (k_x[0] * F_N[0], k_x[1] * F_N[1], k_x[2] * F_N[2], k_x[3] * F_N[3])
    F_y = (k_y[0] * F_N[0], k_y[1] * F_N[1], k_y[2] * F_N[2], k_y[3] * F_N[3])
    M_z = yaw_moment(b, l_f, l_r, F_x, F_y)                                             # Eq. 7
    body = body_dynamics(m, I_z, g, psi, v_x, v_y, omega, S_x, S_y, M_z, F_dx, F_dy)    # Eq. 6, E2
    wheels = wheel_dynamics(J_r, c_r, r, omega_r, u_r, F_x)                            # Eq. 9
    pose = kinematics(psi, v_x, v_y, omega, yaw_sign)                                  # Eq. 5
    return s_x, s_y, F_N, F_x, F_y, body, wheels, pose


@jitable
def state_derivative(k, x, u):
    """dx/dt as a 10-tuple in the order of the state (X, Y, psi, v_x, v_y, omega, omega_r1..4)."""
    _, _, _, _, _, body, wheels, pose = forces(k, x, u)
    return (pose[0], pose[1], pose[2], body[0], body[1], body[2],
            wheels[0], wheels[1], wheels[2], wheels[3])


@jitable
def body_acceleration(x, body):
    """(a_x, a_y), m/s2: the body-frame acceleration of the centre of mass, which is not the time
    derivative of (v_x, v_y) in a rotating frame."""
    return body[0] - x[5] * x[4], body[1] + x[5] * x[3]


@jitable
def published_outputs(k, x, u):
    """The values of :data:`OUTPUT_NAMES`, in order, at state ``x`` and input ``u``."""
    s_x, s_y, F_N, F_x, F_y, body, _, _ = forces(k, x, u)
    a_x, a_y = body_acceleration(x, body)
    S_f = friction_use(k[4], s_x, s_y)
    return (s_x[0], s_x[1], s_x[2], s_x[3], s_y[0], s_y[1], s_y[2], s_y[3],
            F_N[0], F_N[1], F_N[2], F_N[3], F_x[0], F_x[1], F_x[2], F_x[3],
            F_y[0], F_y[1], F_y[2], F_y[3], a_x, a_y, S_f[0], S_f[1], S_f[2], S_f[3])


def full_inputs(u: Sequence[float]) -> Sequence[float]:
    """All inputs (u_r1..u_r4, F_a, F_dX, F_dY): ``u`` itself, or, for the paper's five inputs
    (u_r1..u_r4, F_a) alone, those with no external force (F_dX = F_dY = 0 N)."""
    if len(u) == PAPER_INPUT_COUNT:
        return (*u, 0.0, 0.0)
    return u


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
    S_f: tuple

    def outputs(self) -> tuple:
        """The values of :data:`OUTPUT_NAMES`, in order."""
        return (*self.s_x, *self.s_y, *self.F_N, *self.F_x, *self.F_y, self.a_x, self.a_y, *self.S_f)


class Model:
    """The robot's equations for one parameter set and variant.

    ``x`` is the state (X, Y, psi, v_x, v_y, omega, omega_r1..4) and ``u`` the inputs
    (u_r1..u_r4 in N m, F_a, F_dX, F_dY in N), both sequences of floats; the paper's five
    inputs alone (u_r1..u_r4, F_a) mean no external force (see :func:`full_inputs`).
    """

    def __init__(self, parameters: Parameters | None = None, paper_signs: bool = False):
        p = parameters if parameters is not None else Parameters()
        self.parameters = p
        self.paper_signs = bool(paper_signs)
        L = p.l_f + p.l_r
        # sigma: sign of the CoM acceleration in the load-transfer terms (a_xc = sigma a_x);
        # lam: sign of the lateral load-transfer term. Consistent: (+1, -1); printed: (-1, +1).
        sigma, lam = (-1.0, 1.0) if paper_signs else (1.0, -1.0)
        lateral_sign = 1.0 if paper_signs else -1.0
        yaw_sign = 1.0 if paper_signs else -1.0
        share = (p.l_r / (2 * L), p.l_r / (2 * L), p.l_f / (2 * L), p.l_f / (2 * L))
        longitudinal = (-1.0, -1.0, 1.0, 1.0)
        lateral = (p.l_r, -p.l_r, p.l_f, -p.l_f)
        alpha = tuple(sigma * p.H / (2 * L) * e for e in longitudinal)
        beta = tuple(lam * sigma * p.H / (p.b * L) * e for e in lateral)
        # With a_xc = -a_x the gravity terms no longer cancel into S_x: they stay as a load term.
        gravity_x = tuple((1 - sigma) * p.m * p.g * p.H / (2 * L) * e for e in longitudinal)
        gravity_y = tuple(lam * (1 - sigma) * p.m * p.g * p.H / (p.b * L) * e for e in lateral)
        # The external force acts at the centre of mass as gravity does: the load term's
        # m g_x becomes m g_x - F_dx (E4), so its coefficients are gravity's over -m g.
        external_x = tuple(-(1 - sigma) * p.H / (2 * L) * e for e in longitudinal)
        external_y = tuple(-lam * (1 - sigma) * p.H / (p.b * L) * e for e in lateral)
        self.constants = (p.r, p.b, p.l_f, p.l_r, p.k_s, p.mu_r, p.mu_s, p.m, p.I_z, p.g, p.J_r,
                          p.c_r, lateral_sign, yaw_sign, *share, *alpha, *beta, *gravity_x,
                          *gravity_y, *external_x, *external_y)
        assert len(self.constants) == len(CONSTANT_NAMES)

    def derivatives(self, t: float, x: Sequence[float], u: Sequence[float]) -> list:
        """dx/dt at state ``x`` and input ``u`` (``t`` is unused: the model is autonomous)."""
        return list(state_derivative(self.constants, x, full_inputs(u)))

    def evaluate(self, x: Sequence[float], u: Sequence[float]) -> Evaluation:
        """State derivative and every published output at state ``x`` and input ``u``."""
        s_x, s_y, F_N, F_x, F_y, body, wheels, pose = forces(self.constants, x, full_inputs(u))
        a_x, a_y = body_acceleration(x, body)
        return Evaluation([*pose, *body, *wheels], s_x, s_y, F_N, F_x, F_y, a_x, a_y,
                          friction_use(self.parameters.k_s, s_x, s_y))
