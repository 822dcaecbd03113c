"""Statics of the normal forces: they carry F_a, and their moments balance the friction's."""
import math
import random

import pytest

from wcr import Model, Parameters


def random_states(n, seed):
    rng = random.Random(seed)
    for _ in range(n):
        x = [rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-7, 7),
             rng.uniform(-0.5, 0.5), rng.uniform(-0.05, 0.05), rng.uniform(-2, 2)]
        x += [rng.uniform(-30, 30) for _ in range(4)]
        u = [rng.uniform(-2, 2) for _ in range(4)] + [rng.uniform(20, 200)]
        yield x, u


@pytest.mark.parametrize("paper_signs", [False, True])
def test_normal_forces_sum_to_the_adhesion_force_at_every_evaluation(paper_signs):
    model = Model(paper_signs=paper_signs)
    for x, u in random_states(300, seed=1):
        F_N = model.evaluate(x, u).F_N
        assert sum(F_N) == pytest.approx(u[4], rel=1e-12)


def test_moments_of_the_normal_forces_balance_the_friction_acting_at_the_wall():
    # No pitch, no roll: about the body y axis sum x_i F_Ni = -H S_x, about x sum y_i F_Ni = -H S_y,
    # where the friction acts at the wall, a height H below the centre of mass.
    p = Parameters().replace(H=0.06, l_f=0.2, l_r=0.12)
    model = Model(p)
    for x, u in random_states(300, seed=2):
        e = model.evaluate(x, u)
        F1, F2, F3, F4 = e.F_N
        S_x, S_y = sum(e.F_x), sum(e.F_y)
        assert p.l_f * (F1 + F2) - p.l_r * (F3 + F4) == pytest.approx(-p.H * S_x, abs=1e-10)
        assert 0.5 * p.b * (F1 - F2 + F3 - F4) == pytest.approx(-p.H * S_y, abs=1e-10)


def test_friction_resultant_equals_mass_times_acceleration_plus_gravity():
    p = Parameters()
    model = Model(p)
    for x, u in random_states(100, seed=3):
        e = model.evaluate(x, u)
        psi = x[2]
        assert sum(e.F_x) == pytest.approx(p.m * (e.a_x + p.g * math.cos(psi)), abs=1e-9)
        assert sum(e.F_y) == pytest.approx(p.m * (e.a_y + p.g * math.sin(psi)), abs=1e-9)


def test_friction_gain_is_smooth_through_zero_slip():
    from wcr.physics.model import friction_gain
    k_s = 90.0
    phi0 = 2 * k_s / math.pi
    assert friction_gain(k_s, 0.0) == phi0
    for s in (1e-12, 1e-8, 1e-6, 1.1e-5, 1e-4):
        exact = (2 / math.pi) * math.atan(k_s * s) / s
        assert friction_gain(k_s, s) == pytest.approx(exact, rel=1e-14)


def test_friction_use_is_the_friction_force_over_its_elliptic_limit_and_stays_below_1():
    # Eq. 7: (F_xi / (mu_r F_Ni))^2 + (F_yi / (mu_s F_Ni))^2 = S_f(s_i)^2, S_f in [0, 1).
    p = Parameters()
    model = Model(p)
    for x, u in random_states(300, seed=3):
        e = model.evaluate(x, u)
        for i in range(4):
            ellipse = math.hypot(e.F_x[i] / (p.mu_r * e.F_N[i]), e.F_y[i] / (p.mu_s * e.F_N[i]))
            assert 0.0 <= e.S_f[i] < 1.0
            assert e.S_f[i] == pytest.approx(ellipse, rel=1e-9, abs=1e-15)


def test_a_wheel_at_rest_on_the_wall_uses_no_friction():
    assert Model().evaluate([0.0] * 10, [0.0] * 4 + [51.5]).S_f == (0.0, 0.0, 0.0, 0.0)
