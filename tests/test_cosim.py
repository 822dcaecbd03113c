"""The controllers on their own, and the SSP master's error reporting."""
import math
import zipfile

import pytest

from wcr import Integrator, Model
from wcr.control.controllers import AdhesionController, MotionController, leg_heading, parse_waypoints, plan
from wcr.cosim.master import CosimError, load


def test_motion_controller_reaches_the_commanded_speed_without_overshoot_beyond_20_percent():
    it = Integrator(Model(), [0.0] * 10)
    mc = MotionController()
    h, v_cmd, speeds = 0.01, 0.05, []
    for k in range(300):
        x = it.x
        u = mc.step(h, v_cmd, 0.0, x[3], x[2], x[5])
        it.advance((k + 1) * h, (*u, 51.5))
        speeds.append(it.x[3])
    assert max(speeds) <= 1.2 * v_cmd
    settled = next(k for k in range(len(speeds)) if all(abs(v - v_cmd) < 0.1 * v_cmd for v in speeds[k:]))
    assert settled * h < 2.0                       # within 10 % after less than 2 s
    assert abs(speeds[-1] - v_cmd) < 0.002


def test_motion_controller_turns_to_a_commanded_heading_and_settles():
    it = Integrator(Model(), [0.0] * 10)
    mc = MotionController()
    h, psis = 0.01, []
    for k in range(1500):
        x = it.x
        u = mc.step(h, 0.0, 0.5, x[3], x[2], x[5])
        it.advance((k + 1) * h, (*u, 51.5))
        psis.append(it.x[2])
    assert max(psis) < 0.5 + 0.15                  # overshoot below 30 %
    assert abs(psis[-1] - 0.5) < 0.02


def test_adhesion_controller_brings_the_largest_friction_use_to_its_reference_while_holding():
    # Holding still facing up, the wheels carry m g by longitudinal friction: with S_f = S_ref
    # on every wheel, F_a = m g / (mu_r S_ref) = 17.17 / (0.5 * 0.45) = 76.3 N (hand-derived;
    # the load transfer makes the front and rear wheels differ by a few per cent).
    it = Integrator(Model(), [0.0] * 10)
    ad, mc = AdhesionController(reserve=0.0), MotionController()     # the friction law alone
    e = it.model.evaluate(it.x, (0, 0, 0, 0, ad.F_a))
    for k in range(1500):
        x = it.x
        u = mc.step(0.01, 0.0, 0.0, x[3], x[2], x[5])
        F_a = ad.step(0.01, e.F_N, e.S_f)
        it.advance((k + 1) * 0.01, (*u, F_a))
        e = it.evaluate()
    assert max(e.S_f) == pytest.approx(ad.S_ref, abs=0.01)
    assert F_a == pytest.approx(1.75 * 9.81 / (0.5 * ad.S_ref), rel=0.05)


def test_adhesion_controller_raises_the_thrust_for_a_manoeuvre_within_its_rate_and_limits():
    ad = AdhesionController()
    before = ad.F_a
    values = [ad.step(0.01, (20.0,) * 4, (0.3,) * 4, manoeuvre=1.0) for _ in range(300)]
    steps = [b - a for a, b in zip([before] + values, values)]
    assert max(steps) <= ad.rate * 0.01 + 1e-12            # N per 10 ms
    assert values[-1] == pytest.approx(ad.F_a_max, abs=0.01)
    assert max(values) <= ad.F_a_max
    low = [ad.step(0.01, (20.0,) * 4, (0.0,) * 4, manoeuvre=0.0) for _ in range(3000)]
    # nothing demands friction: the least thrust that keeps the reserve (50 N above F_a_min)
    assert low[-1] == pytest.approx(max(ad.F_a_min, ad.reserve), abs=0.1)
    assert min(low) >= ad.F_a_min


def test_the_guide_drives_backwards_instead_of_turning_round():
    tasks = plan([(-0.5, 0.0, 0.0)], (0.0, 0.0), 0.0)      # facing up, the leg goes down
    assert tasks[0].kind == "drive" and tasks[0].direction == -1.0 and tasks[0].heading == 0.0


def test_the_guide_turns_a_corner_the_way_its_creep_runs_along_the_new_leg():
    # Facing down, the next leg goes right (-Y): either quarter turn is as short; turning
    # clockwise to face left (3 pi/2) and driving backwards, the downhill creep of the turn
    # runs along the leg (-Y); turning to face right it would run back (+Y), so the plan
    # (which integrates that drift, controllers.drift) drives it backwards.
    tasks = plan([(0.0, -0.3, 0.0)], (0.0, 0.0), math.pi)
    assert tasks[0].heading == pytest.approx(1.5 * math.pi) and tasks[0].direction == -1.0
    tasks = plan([(1.0, 0.0, 0.0), (1.0, -1.0, 0.0)], (0.0, 0.0), 0.0)    # facing up, then right
    assert tasks[1].heading == pytest.approx(0.5 * math.pi) and tasks[1].direction == 1.0
    assert tasks[0].profile is None              # turned at the start of the leg to the right
    assert leg_heading((0.0, 0.0), (0.0, -0.3), math.pi)[0] == pytest.approx(0.5 * math.pi)   # the nearer


def test_waypoints_are_validated_in_the_users_terms():
    assert parse_waypoints("1,0,0; 1,-1,5") == [(1.0, 0.0, 0.0), (1.0, -1.0, 5.0)]
    with pytest.raises(ValueError, match=r"waypoint 2 \('1,-1'\): expected X,Y,hold \(three numbers"):
        parse_waypoints("1,0,0; 1,-1")


def _broken_copy(tmp_path, old, new, member="SystemStructure.ssd"):
    from wcr.cosim import mission
    src = zipfile.ZipFile(mission.write(tmp_path / "closed_loop.ssp"))
    path = tmp_path / "broken.ssp"
    with zipfile.ZipFile(path, "w") as z:
        for n in src.namelist():
            data = src.read(n)
            if n == member:
                assert old.encode() in data, (old, member)
                data = data.replace(old.encode(), new.encode(), 1)
            z.writestr(n, data)
    return path


def test_an_unknown_variable_in_a_connection_is_named(tmp_path):
    path = _broken_copy(tmp_path, 'endConnector="v_cmd"', 'endConnector="v_command"')
    with pytest.raises(CosimError, match="component 'motion' has no variable 'v_command'"):
        load(path)


def test_a_connection_to_a_missing_component_is_named(tmp_path):
    path = _broken_copy(tmp_path, 'startElement="guide"', 'startElement="guidance"')
    with pytest.raises(CosimError, match="there is no component 'guidance'"):
        load(path)


def test_the_systems_parameter_set_takes_precedence_over_a_components_binding(tmp_path):
    # SSP 1.0: a system's binding (resources/closed_loop.ssv, hierarchical names) wins over the
    # component's own; both carry the same values as written, so here the .ssv is changed.
    path = _broken_copy(tmp_path, '<ssv:Parameter name="robot.rtol">\n      <ssv:Real value="1e-06"/>',
                        '<ssv:Parameter name="robot.rtol">\n      <ssv:Real value="1e-08"/>', "resources/closed_loop.ssv")
    assert load(path).parameters["robot"]["rtol"] == 1e-08


def test_a_system_parameter_that_names_no_component_is_named(tmp_path):
    path = _broken_copy(tmp_path, 'name="robot.rtol"', 'name="robt.rtol"', "resources/closed_loop.ssv")
    with pytest.raises(CosimError, match="'robt.rtol' is not 'component.variable' of a component"):
        load(path)


def test_the_guide_turns_onto_a_leg_that_goes_up_on_the_end_of_the_leg_before():
    # Across to the right, then up: turning at the foot of the up leg would creep below it, so
    # the turn is made on the end of the across leg (its profile), counter-clockwise to face up,
    # forwards, the creep carrying the robot along the across leg into the corner.
    tasks = plan([(0.0, -0.3, 0.0), (1.0, -0.3, 0.0)], (0.0, 0.0), 0.5 * math.pi)
    assert [t.kind for t in tasks] == ["drive", "drive", "hold"]
    assert tasks[0].profile is not None and tasks[1].profile is None
    assert tasks[0].profile[0][1] == tasks[1].heading == pytest.approx(0.0) and tasks[1].direction == 1.0
    # Facing left and driving backwards to the right: the clockwise quarter turn (to face up)
    # would creep back along the across leg, so the guide turns to face down and drives up
    # backwards.
    tasks = plan([(0.0, -0.3, 0.0), (1.0, -0.3, 0.0)], (0.0, 0.0), 1.5 * math.pi)
    assert tasks[1].heading == pytest.approx(math.pi) and tasks[1].direction == -1.0
