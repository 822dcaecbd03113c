"""The controllers on their own, and the SSP master's error reporting."""
import math
import zipfile

import pytest

from wcr import Integrator, Model
from wcr.control.controllers import AdhesionController, MotionController, parse_waypoints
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


def test_adhesion_controller_keeps_the_smallest_normal_force_above_its_margin_while_turning():
    it = Integrator(Model(), [0.0] * 10)
    ad = AdhesionController(margin=10.0)
    mc = MotionController()
    smallest = math.inf
    e = it.model.evaluate(it.x, (0, 0, 0, 0, ad.F_a))
    for k in range(1000):
        x = it.x
        u = mc.step(0.01, 0.05, 0.3 * math.sin(0.01 * k), x[3], x[2], x[5])
        F_a = ad.step(0.01, e.F_N)
        it.advance((k + 1) * 0.01, (*u, F_a))
        e = it.evaluate()
        if k > 100:
            smallest = min(smallest, min(e.F_N))
    assert smallest > 10.0 - 0.5
    assert ad.F_a < 51.5                           # and spends less than the paper's thrust


def test_waypoints_are_validated_in_the_users_terms():
    assert parse_waypoints("1,0,0; 1,-1,5") == [(1.0, 0.0, 0.0), (1.0, -1.0, 5.0)]
    with pytest.raises(ValueError, match="waypoint 2 = '1,-1': expected 'X,Y,hold'"):
        parse_waypoints("1,0,0; 1,-1")


def _broken_copy(tmp_path, old, new):
    from wcr.cosim import mission
    src = zipfile.ZipFile(mission.write(tmp_path / "closed_loop.ssp"))
    path = tmp_path / "broken.ssp"
    with zipfile.ZipFile(path, "w") as z:
        for n in src.namelist():
            data = src.read(n)
            if n == "SystemStructure.ssd":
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
