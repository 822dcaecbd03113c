"""The four-contact model's validity: bounded friction cannot lift a wheel of the paper's robot,
a tall one lifts at once, and bad parameters or inputs are refused in the user's terms."""
import math

import pytest

from wcr import InputError, Integrator, LiftOff, Model, ParameterError, Parameters

P = Parameters()


def friction_bound_on_normal_force(p):
    # |S_x| <= mu_r F_a and |S_y| <= mu_s F_a (each contact's friction is bounded by mu F_N), so
    # F_Ni >= F_a (min(l_f, l_r)/(2L) - H mu_r/(2L) - max(l_f, l_r) H mu_s/(b L)).
    L = p.l_f + p.l_r
    return min(p.l_f, p.l_r) / (2 * L) - p.H * p.mu_r / (2 * L) - max(p.l_f, p.l_r) * p.H * p.mu_s / (p.b * L)


def test_a_weak_adhesion_force_makes_the_robot_slide_not_lift():
    bound = friction_bound_on_normal_force(P)
    assert bound == pytest.approx(0.2015, abs=1e-3)
    F_a = 12.0                                     # far too weak to hold 1.75 kg
    for psi0, torques in ((0.0, (2.0, 2.0, 2.0, 2.0)), (0.7, (2.0, -2.0, 2.0, -2.0))):
        x0 = [0.0] * 10
        x0[2] = psi0
        it = Integrator(Model(P), x0)
        smallest = 1.0
        for k in range(1, 201):
            it.advance(0.01 * k, (*torques, F_a))
            smallest = min(smallest, min(it.evaluate().F_N) / F_a)
        assert smallest >= bound - 1e-9
        assert it.x[0] < -0.5 * 9.81 * 2.0 ** 2 * 0.3   # it slides down the wall


def test_a_tall_robot_lifts_its_front_wheels_within_microseconds():
    it = Integrator(Model(P.replace(H=0.5)), [0.0] * 10)
    with pytest.raises(LiftOff) as info:
        it.advance(1.0, (2.0, 2.0, 2.0, 2.0, 51.5))
    exc = info.value
    assert exc.wheels == (1, 2)
    assert 0 < exc.time < 1e-4
    assert "wheel 1 (front left" in str(exc) and "wheel 2 (front right" in str(exc)
    assert f"t = {exc.time:.9g} s" in str(exc)
    assert it.t == 0.0 and it.x == (0.0,) * 10       # state kept at the last valid point
    # The state carried is the last one at which all wheels still touched.
    assert min(it.model.evaluate(exc.state, (2.0, 2.0, 2.0, 2.0, 51.5)).F_N) > 0


@pytest.mark.parametrize("name,value,words", [
    ("m", -1.0, "m = -1.0 kg: mass of the robot must be positive"),
    ("I_z", 0.0, "I_z = 0.0 kg.m2"),
    ("r", math.nan, "r = nan m: wheel radius must be finite"),
    ("mu_s", -0.1, "mu_s = -0.1 1: lateral (sliding) friction coefficient must not be negative"),
    ("c_r", math.inf, "c_r = inf"),
    ("H", 0.0, "H = 0.0 m"),
])
def test_invalid_parameters_are_refused_naming_the_parameter(name, value, words):
    with pytest.raises(ParameterError) as info:
        Parameters(**{name: value})
    assert words in str(info.value)


def test_a_zero_wheelbase_is_refused():
    with pytest.raises(ParameterError, match="l_f \\+ l_r = 0.0 m"):
        Parameters(l_f=0.0, l_r=0.0)


@pytest.mark.parametrize("F_a,words", [(-3.0, "F_a = -3 N: the adhesion force must be positive"),
                                       (0.0, "F_a = 0 N"), (math.nan, "F_a = nan")])
def test_non_positive_or_non_finite_adhesion_is_refused_before_integrating(F_a, words):
    it = Integrator(Model(P), [0.0] * 10)
    with pytest.raises(InputError) as info:
        it.advance(1.0, (0, 0, 0, 0, F_a))
    assert words in str(info.value)
    assert it.t == 0.0


def test_non_finite_torque_is_refused():
    it = Integrator(Model(P), [0.0] * 10)
    with pytest.raises(InputError, match="u_r3 = inf: inputs must be finite"):
        it.advance(1.0, (0, 0, math.inf, 0, 51.5))
