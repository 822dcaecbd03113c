"""The modal coordinates of the robot's left-right mirror symmetry, in which the solvers work.

First the components a mirror leaves alone (X, v_x, the mean wheel speed, front minus rear), then
those it flips (Y, psi, v_y, omega, left minus right, the cross term). At a mirror-symmetric state
the Jacobian is then block triangular with an exactly zero lower-left block, so Newton's
corrections keep the flipped components exactly zero: symmetric torques give exactly
Y = psi = omega = 0, not round-off noise. The map is exact where the flipped components vanish.
"""
from __future__ import annotations

from .jit import jitable

#: Absolute tolerance per unit of relative tolerance (m, m/s, rad, rad/s alike). A smaller floor
#: (1e-3 was tried) lets round-off in the small modal components stall Newton's iteration at tight
#: tolerances (measured: 50,000 steps instead of 1,300 on Case 2 at rtol 1e-10).
ATOL_PER_RTOL = 1.0


@jitable
def to_modal(x):
    w1, w2, w3, w4 = x[6], x[7], x[8], x[9]
    return (x[0], x[3], 0.25 * (w1 + w2 + w3 + w4), 0.25 * (w1 + w2 - w3 - w4),
            x[1], x[2], x[4], x[5], 0.25 * (w1 - w2 + w3 - w4), 0.25 * (w1 - w2 - w3 + w4))


@jitable
def from_modal(z):
    mean, front, left, cross = z[2], z[3], z[8], z[9]
    return (z[0], z[4], z[5], z[1], z[6], z[7],
            mean + left + front + cross, mean - left + front - cross,
            mean + left - front - cross, mean - left - front + cross)


@jitable
def modal_atol(z, rtol):
    """Absolute tolerances of the modal components.

    The wheel-difference components are resolved only to the round-off of the wheel speeds
    themselves, so their tolerance follows the wheel speeds' size, as it would in the wheels' own
    coordinates; the rest are rtol times one SI unit.
    """
    wheels = max(1.0, abs(z[2]) + abs(z[3]) + abs(z[8]) + abs(z[9]))
    atol = rtol * ATOL_PER_RTOL
    return (atol, atol, atol, atol * wheels, atol, atol, atol, atol, atol * wheels, atol * wheels)
