"""The controller FMUs' parameters and inputs have physical ranges (issue 13, D18), refused in the
user's terms; their waypoints are parsed strictly, with messages that say what is wrong and where.
The FMU calls run in child processes (controller_scenarios.py) whose exit status is checked."""
import functools
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_helpers import guarded, robot_fmu
from wcr.control import controllers
from wcr.control.controllers import MAX_WAYPOINTS, parse_waypoints
from wcr.fmi.variables import ADHESION_VARIABLES, GUIDE_VARIABLES, MOTION_VARIABLES, ROBOT_VARIABLES, range_refusal

SCENARIOS = Path(__file__).resolve().parent / "controller_scenarios.py"
OK, DISCARD, ERROR = 0, 2, 3


@functools.lru_cache(maxsize=None)
def run(name):
    out = subprocess.run([sys.executable, str(SCENARIOS), name], capture_output=True, text=True, timeout=600,
                         cwd=SCENARIOS.parent.parent)
    assert out.returncode == 0, f"host process died ({out.returncode}): {out.stderr[-3000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


CONTROLLERS = {"MotionController": MOTION_VARIABLES, "WaypointGuide": GUIDE_VARIABLES,
               "AdhesionController": ADHESION_VARIABLES}


def test_every_real_parameter_and_input_of_the_controllers_has_a_range_holding_its_start_value():
    for model, table in CONTROLLERS.items():
        for v in table:
            if v.type == "Real" and v.causality in ("parameter", "input"):
                assert v.range is not None, f"{model}.{v.name} has no range"
                low, high = v.range
                assert low < high and low <= v.start <= high, (model, v.name, v.range, v.start)


def test_the_controllers_limits_are_those_the_robot_accepts():
    robot = {v.name: v for v in ROBOT_VARIABLES}
    motion = {v.name: v for v in MOTION_VARIABLES}
    adhesion = {v.name: v for v in ADHESION_VARIABLES}
    assert motion["u_max"].range[1] == robot["u_r1"].range[1] == 50.0
    assert motion["mass"].range == robot["m"].range
    assert adhesion["F_a_max"].range[1] == robot["F_a"].range[1] == 5000.0
    assert adhesion["F_a_min"].range[0] > 0            # the robot refuses F_a <= 0


def test_the_model_descriptions_give_every_range_as_min_and_max():
    r = run("ranges_in_the_model_description")
    for model, table in {**CONTROLLERS, "WallClimbingRobot": ROBOT_VARIABLES}.items():
        for v in table:
            if v.type == "Real":
                expected = list(v.range) if v.range is not None else [None, None]
                assert r[model][v.name] == expected, (model, v.name)


@pytest.mark.parametrize("case,words", [
    ("MotionController: k_v negative", "k_v = -1 N.m.s/m: speed proportional gain, per wheel must lie within [0, 1000] N.m.s/m"),
    ("MotionController: T_psi zero", "T_psi = 0 s: heading time constant"),
    ("MotionController: u_max above the robot's torque range", "u_max = 60 N.m: torque limit per wheel must lie within [0.001, 50] N.m"),
    ("MotionController: mass nan", "mass = nan kg: robot mass used by the gravity feed-forward must be finite"),
    ("MotionController: k_i huge", "k_i = 1e+09 N.m/m: speed integral gain, per wheel must lie within [0, 1000] N.m/m"),
    ("MotionController: turn_max not below u_max", "turn_max = 2 N.m, u_max = 2 N.m: the limit of the turning torque must be below the torque limit per wheel"),
    # r m g / 4 = 0.035 m * 1.75 kg * 9.81 m/s2 / 4 = 0.150 N m
    ("MotionController: too little torque to hold on", "u_max - turn_max = 0.1 N.m: what a wheel has left for climbing while turning at the limit must exceed r mass g / 4 = 0.15 N.m"),
    ("WaypointGuide: v_max inf", "v_max = inf m/s: largest commanded speed must be finite"),
    ("WaypointGuide: tolerance zero", "tolerance = 0 m: distance from a leg's end at which it counts as driven must lie within [1e-05, 10] m"),
    ("WaypointGuide: heading_tolerance above pi", "heading_tolerance = 4 rad: heading error at which a hold may start must lie within [1e-05, 3.14] rad"),
    ("WaypointGuide: v_station above v_max", "v_station = 0.2 m/s, v_max = 0.15 m/s: the speed towards a holding point must not exceed the largest commanded speed"),
    ("AdhesionController: S_ref 1", "S_ref = 1: friction use to aim at (the largest wheel's) must lie within [0.01, 0.99]"),
    ("AdhesionController: F_a_max above the robot's range", "F_a_max = 6000 N: upper thrust limit must lie within [0.01, 5000] N"),
    ("AdhesionController: rate zero", "rate = 0 N/s: rate limit of the thrust must lie within [0.001, 1e+06] N/s"),
    ("AdhesionController: F_a_min not below F_a_max", "F_a_min = 120 N, F_a_max = 120 N: the lower thrust limit must be below the upper one"),
    ("AdhesionController: F_a_start outside the limits", "F_a_start = 20 N: the thrust at the start must lie within [F_a_min, F_a_max] = [39.49, 137.34] N"),
    ("AdhesionController: margin above F_a_max / 4", "margin = 31 N: the four normal forces share the thrust, so the smallest is at most F_a_max / 4 = 30 N"),
])
def test_controller_parameters_outside_their_ranges_or_disagreeing_are_refused_at_initialisation(case, words):
    r = run("parameter_refusals")[case]
    assert r["message"].startswith("initialisation refused: ") and words in r["message"], r["message"]
    assert r["status"] == DISCARD                   # and the next doStep is refused


def test_the_controllers_default_parameters_are_accepted():
    r = run("parameter_refusals")
    for model in CONTROLLERS:
        assert r[f"{model}: defaults"] == {"message": "", "status": OK}


def test_controller_inputs_outside_their_ranges_are_refused_and_change_nothing():
    r = run("input_refusals")
    words = {"MotionController": ["v_x = 1e+09 m/s: measured forward speed (robot output v_x) must lie within [-100, 100] m/s",
                                  "v_x = -101 m/s", "v_x = nan m/s: measured forward speed (robot output v_x) must be finite",
                                  "v_x = inf m/s"],
             "WaypointGuide": ["X = 2e+06 m: measured position up the wall (robot output X) must lie within [-1e+06, 1e+06] m",
                               "X = -inf m", "X = nan m"],
             "AdhesionController": ["S_f1 = 1.5: measured friction use of wheel 1 (front left), 0..1 (robot output S_f1) must lie within [0, 1]",
                                    "S_f1 = -0.1", "S_f1 = nan"]}
    guarded_build = guarded(robot_fmu())
    for model, expected in words.items():
        for case, text in zip(r[model]["cases"], expected):
            if guarded_build:          # refused at the setter, the value ignored: the step goes on
                assert case["set_status"] == ERROR and case["set_message"].startswith("setReal refused: " + text), case
                assert "(the value was ignored: " in case["set_message"] and "status" not in case, case
            else:                      # pythonfmu's binary alone: the next doStep refuses it
                assert case["status"] == DISCARD and case["message"].startswith("doStep at t = 0.1 s refused: " + text), case
        # the corrected step equals that of an instance that never saw the bad values, bit for bit
        assert r[model]["after"] == r[model]["expected"] and r[model]["after"][0] == OK


def test_a_step_long_enough_to_overflow_a_controller_is_refused_and_nothing_applied():
    r = run("astronomical_step")
    assert r["status"] == DISCARD
    assert ("a step of 1e+304 s makes the controller's speed integral overflow to inf: nothing of it was "
            "applied") in r["message"]
    assert r["after"] == r["expected"] and r["after"][0] == OK


def test_at_the_edges_of_their_ranges_the_controllers_stay_within_their_limits_and_their_work_is_bounded():
    r = run("inputs_at_the_edges_of_their_ranges")     # 2,000 steps each, inputs flipping end to end
    for model, case in r.items():
        assert case["message"] == "" and case["statuses"] == [OK], (model, case)
        assert case["seconds_per_step"] < 0.01, (model, case)     # a hang guard, not a benchmark (about 1e-4 s)
    motion = r["MotionController"]              # u_max = 50 N.m, turn_max = 49 N.m
    assert all(-50.0 <= motion["low"][n] and motion["high"][n] <= 50.0 for n in motion["low"])
    assert motion["high"]["u_r1"] == 50.0 and motion["low"]["u_r1"] == -50.0      # the limits are reached
    guide = r["WaypointGuide"]                  # v_max = 10 m/s, accel = 100 m/s2: 1 m/s per 10 ms step
    assert -10.0 <= guide["low"]["v_cmd"] and guide["high"]["v_cmd"] <= 10.0
    assert 0.0 <= guide["low"]["manoeuvre"] and guide["high"]["manoeuvre"] <= 1.0
    assert all(abs(v) < 1e7 for v in (guide["low"]["psi_cmd"], guide["high"]["psi_cmd"]))
    adhesion = r["AdhesionController"]          # F_a within [F_a_min, F_a_max] = [0.01, 5000] N
    assert 0.01 <= adhesion["low"]["F_a"] and adhesion["high"]["F_a"] == 5000.0


# --- waypoints ----------------------------------------------------------------------------------

FORMAT = "expected X,Y,hold (three numbers separated by commas, in m, m and s)"


@pytest.mark.parametrize("case,words", [
    ("empty", "waypoints is empty: give at least one waypoint 'X,Y,hold'"),
    ("blank", f"waypoint 1 is empty (two ';' with nothing between): {FORMAT}"),
    ("two values", f"waypoint 2 ('1.0,-1.0'): {FORMAT}, found 2 values"),
    ("four values", f"waypoint 1 ('1.0,0.0,0,7'): {FORMAT}, found 4 values"),
    ("not a number", f"waypoint 2 ('1.0,abc,5'): Y = 'abc' is not a number: {FORMAT}"),
    ("underscore", "waypoint 1 ('1_0,0,0'): X = '1_0' is not a number"),
    ("nan", "waypoint 1 ('1.0,nan,0'): Y = nan: the position across the wall must be a finite number of m"),
    ("inf", "waypoint 1 ('inf,0,0'): X = inf: the position up the wall must be a finite number of m"),
    ("overflow", "waypoint 1 ('1e999,0,0'): X = 1e999 m: the position up the wall must lie within [-1e+06, 1e+06] m"),
    ("negative hold", "waypoint 2 ('1.0,-1.0,-5'): hold = -5 s: the hold time must not be negative"),
    ("far away", "waypoint 1 ('1.0,2e6,0'): Y = 2e6 m: the position across the wall must lie within [-1e+06, 1e+06] m"),
    ("empty in the middle", "waypoint 2 is empty (two ';' with nothing between)"),
    ("percent", f"waypoint 1 ('%s%s%s%n%d'): {FORMAT}, found 1 value"),
    ("non-ASCII", "waypoints: character 9 (in waypoint 2) is '\u30fb' (U+30FB): write 'X,Y,hold; X,Y,hold; ...' with ASCII digits"),
    ("fullwidth digit", "waypoints: character 8 (in waypoint 2) is '\uff11' (U+FF11)"),
    ("too many", f"waypoints: 1001 waypoints, at most {MAX_WAYPOINTS}"),
])
def test_every_malformed_waypoints_string_is_refused_saying_what_and_where(case, words):
    r = run("waypoint_refusals")[case]
    assert r["message"].startswith("initialisation refused: " + words), r["message"]
    assert r["status"] == DISCARD
    assert r["seconds"] < 5                         # a hang guard, not a benchmark


def test_the_longest_waypoints_text_a_string_may_hold_is_read_quickly():
    r = run("waypoint_refusals")["longest text"]   # 1000 waypoints padded to 65,536 characters
    assert r["message"] == "" and r["status"] == OK and r["seconds"] < 5


def test_waypoints_are_read_as_written():
    assert parse_waypoints("1,0,0; 1,-1,5") == [(1.0, 0.0, 0.0), (1.0, -1.0, 5.0)]
    assert parse_waypoints("+1.,-.5,1e3;\n 0.2,-1.0,1;") == [(1.0, -0.5, 1000.0), (0.2, -1.0, 1.0)]
    assert len(parse_waypoints(";".join(["1,0,0"] * MAX_WAYPOINTS))) == MAX_WAYPOINTS


@pytest.mark.parametrize("text", ["1,\u0661,0", "1,0,0 ;1,0,\u00b2", "1,0,0\x00"])
def test_digits_python_would_accept_but_the_format_does_not_are_refused(text):
    # float() reads the Arabic-Indic digit one and superscript two; NUL is no separator
    with pytest.raises(ValueError, match=r"waypoints: character \d+ \(in waypoint \d\) is"):
        parse_waypoints(text)


def test_the_missions_read_their_waypoints_with_the_guides_parser():
    from wcr.cosim import mission
    from wcr.fmi import controller_slaves
    from wcr.control import waypoint_arrays
    # the guide reads its String (or its arrays, by the one rule) through waypoint_arrays
    assert mission.parse_waypoints is controllers.parse_waypoints is waypoint_arrays.parse_waypoints
    assert controller_slaves.waypoints_of is waypoint_arrays.waypoints_of


def test_a_range_refusal_names_the_variable_value_unit_and_range():
    k_s = next(v for v in MOTION_VARIABLES if v.name == "k_r")
    assert range_refusal(k_s, 0.5) is None
    assert range_refusal(k_s, -0.5) == ("k_r = -0.5 N.m.s/rad: yaw-rate proportional gain (differential torque) "
                                        "must lie within [0, 1000] N.m.s/rad")
    assert range_refusal(k_s, math.nan) == "k_r = nan N.m.s/rad: yaw-rate proportional gain (differential torque) must be finite"
