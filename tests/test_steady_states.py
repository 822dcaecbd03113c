"""Steady states derived by hand from the equations, against long simulations of the core.

At psi = 0 with the same torque u on every wheel the motion is straight (v_y = omega = 0); in the
steady state the friction resultant holds gravity, S_x = m g, so the load transfer is constant:
    F_Nf = F_a l_r/(2L) - H m g/(2L),   F_Nr = F_a l_f/(2L) + H m g/(2L)        (Eqs. 1-4)
and each wheel's torque balance and friction law give, with s_i = r omega_i - v_x,
    F_xi = (u - c_r omega_i)/r = F_Ni mu_r (2/pi) atan(k_s s_i)                  (Eqs. 7, 9)
    2 F_xf + 2 F_xr = m g                                                        (Eq. 6)
Eliminating everything but the front wheel speed leaves one monotone scalar equation, solved here
to machine precision with brentq; nothing of the package's model code is used.
"""
import math

import pytest
from scipy.optimize import brentq

from wcr import Integrator, Model, Parameters
from wcr.physics.parameters import F_A_PAPER

P = Parameters()
L = P.l_f + P.l_r


def straight_steady_state(u, F_a=F_A_PAPER, p=P):
    mg = p.m * p.g
    F_Nf = F_a * p.l_r / (2 * L) - p.H * mg / (2 * L)
    F_Nr = F_a * p.l_f / (2 * L) + p.H * mg / (2 * L)

    def slip_for(F_x, F_N):                 # inverse of the friction law
        return math.tan(math.pi * F_x / (2 * p.mu_r * F_N)) / p.k_s

    def residual(w_f):
        F_xf = (u - p.c_r * w_f) / p.r
        v_x = p.r * w_f - slip_for(F_xf, F_Nf)
        F_xr = mg / 2 - F_xf
        w_r = (u - p.r * F_xr) / p.c_r
        return p.r * w_r - v_x - slip_for(F_xr, F_Nr)

    # F_xf must stay inside the friction limits of both axles.
    margin = 1e-9 * mg
    lo_F = max(-p.mu_r * F_Nf, mg / 2 - p.mu_r * F_Nr) + margin
    hi_F = min(p.mu_r * F_Nf, mg / 2 + p.mu_r * F_Nr) - margin
    w_hi, w_lo = (u - p.r * lo_F) / p.c_r, (u - p.r * hi_F) / p.c_r
    w_f = brentq(residual, w_lo, w_hi, xtol=1e-15, rtol=1e-15, maxiter=500)
    F_xf = (u - p.c_r * w_f) / p.r
    v_x = p.r * w_f - slip_for(F_xf, F_Nf)
    w_r = (u - p.r * (mg / 2 - F_xf)) / p.c_r
    return {"w_f": w_f, "w_r": w_r, "v_x": v_x, "s_xf": p.r * w_f - v_x, "s_xr": p.r * w_r - v_x,
            "F_Nf": F_Nf, "F_Nr": F_Nr}


def settle(u, psi0=0.0, t_end=10.0, F_a=F_A_PAPER):
    x0 = [0.0] * 10
    x0[2] = psi0
    it = Integrator(Model(), x0)
    it.advance(t_end, (u, u, u, u, F_a))
    return it


@pytest.mark.parametrize("u", [0.5, -0.5, 0.0])
def test_straight_motion_settles_to_the_hand_derived_steady_state(u):
    expected = straight_steady_state(u)
    it = settle(u)
    x = it.x
    e = it.evaluate()
    tol = 1e-6
    assert x[6] == pytest.approx(expected["w_f"], abs=tol)
    assert x[7] == pytest.approx(expected["w_f"], abs=tol)
    assert x[8] == pytest.approx(expected["w_r"], abs=tol)
    assert x[9] == pytest.approx(expected["w_r"], abs=tol)
    assert x[3] == pytest.approx(expected["v_x"], abs=tol)
    assert e.s_x[0] == pytest.approx(expected["s_xf"], abs=tol)
    assert e.s_x[2] == pytest.approx(expected["s_xr"], abs=tol)
    for i, key in enumerate(["F_Nf", "F_Nf", "F_Nr", "F_Nr"]):
        assert e.F_N[i] == pytest.approx(expected[key], abs=tol)


def test_without_torque_the_robot_slides_down_instead_of_holding_its_position():
    # One of the paper's claims ("it takes a finite time to preserve its final position"): with
    # u = 0 the wheels back-drive against their damping, so the robot descends at constant speed.
    expected = straight_steady_state(0.0)
    assert expected["v_x"] == pytest.approx(-0.072, abs=1e-3)
    it = settle(0.0)
    assert it.x[3] == pytest.approx(expected["v_x"], abs=1e-6)
    assert it.x[0] < -0.6                          # 10 s of sliding from X = 0


def test_lateral_creep_at_psi_half_pi_matches_the_regularised_friction_law():
    # Sideways to gravity with no torque, the wheels cannot resist by rolling; the lateral friction
    # of all four contacts together must carry m g, which with the atan law needs a creep speed
    #     mu_s F_a (2/pi) atan(k_s |v_y|) = m g   ->   v_y = -tan(pi m g / (2 mu_s F_a)) / k_s
    # (v_x = omega = 0 and the wheels stay still by the front-rear symmetry l_f = l_r).
    v_y = -math.tan(math.pi * P.m * P.g / (2 * P.mu_s * F_A_PAPER)) / P.k_s
    assert v_y == pytest.approx(-7.31e-3, abs=1e-5)
    it = settle(0.0, psi0=math.pi / 2, t_end=5.0)
    assert it.x[4] == pytest.approx(v_y, abs=1e-8)
    assert it.x[3] == pytest.approx(0.0, abs=1e-9)
    assert it.x[5] == pytest.approx(0.0, abs=1e-9)
    # The body y axis points up the wall at psi = pi/2, so the creep moves it down (-X).
    assert it.x[0] == pytest.approx(v_y * 5.0, rel=0.01)
