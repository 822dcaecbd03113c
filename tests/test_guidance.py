"""The waypoint guide for missions of the user's own (issue 23): generated polylines with legs in
any direction, holds anywhere, 3 cm to metres apart, any start heading, robots of 1-3 kg with
mu_r 0.3-0.9, either refused before the run with the reason or driven within every limit of
the missions; the hold timer does not depend on the master's rounding of time; a guide that
makes no progress says so.

The generated missions run in one process (wcr.cosim.inprocess: the robot's core and the
controllers of controllers.py exchanged as the master exchanges the FMUs, equal to the FMUs'
run as the first FMU test shows), and some through the FMUs with the project's master on an
SSP written by wcr.cosim.mission.write_mission. The larger sample is benchmarks/missions.py's
(its success rate and refusals are in docs/cosimulation.md).
"""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from wcr.control import generated
from wcr.control.controllers import (PlanError, WaypointGuide, drift, hold_headings, off_polyline, plan,
                                     plan_refusal, slide_path)
from wcr.cosim import inprocess, master, mission

robot_settings = generated.controller_settings


@st.composite
def missions(draw):
    """The generated family (wcr/control/generated.py), drawn by hypothesis."""
    return generated.generate(lambda low, high: draw(st.floats(low, high, allow_nan=False)))


def _judge(m, result, adhesion):
    """What mission m's run missed of the missions' limits (empty: all met), the thrust judged
    against this robot's own bounds."""
    n = mission.measure(result, m.text, m.start[:2])
    return mission.check(n, m.text, (adhesion["F_a_min"], adhesion["F_a_max"]))


def _refused_or_within_every_limit(m, step, algorithm):
    p, adhesion, guide = robot_settings(m)
    refusal = plan_refusal(list(m.waypoints), m.start, **guide)
    if refusal is not None:
        # refused before the run: the reason names the waypoint and the slide it would cost
        assert refusal.startswith("waypoint ") and " cm " in refusal, refusal
        event("refused before the run")
        return
    event("run")
    result = inprocess.run(m.waypoints, m.stop_time, step, algorithm, start=m.start, parameters=p, guide=guide,
                           adhesion=adhesion, stop_when_done=0.5, stop_when_stalled=True)
    assert _judge(m, result, adhesion) == [], str(m)
    assert result["guide.stalled"].max() == 0.0, str(m)


# The generality proof of issue 23: generated missions (the family of wcr/control/generated.py)
# either are refused before the run with the reason or meet every limit of the missions. A few
# examples per run, drawn the same way each time (derandomize) so the suite stays reproducible;
# benchmarks/missions.py runs the larger sample and writes its rate into docs/cosimulation.md.
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@settings(max_examples=16, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(m=missions())
def test_a_generated_mission_at_50_ms_is_refused_with_its_reason_or_meets_every_number(m, algorithm):
    _refused_or_within_every_limit(m, 0.05, algorithm)


@settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(m=missions())
def test_a_generated_mission_at_10_ms_is_refused_with_its_reason_or_meets_every_number(m):
    _refused_or_within_every_limit(m, 0.01, "gauss-seidel")


def test_a_refused_turn_driven_anyway_slides_about_as_far_as_the_plan_predicts():
    # facing sideways 3.3 cm from a hold (2.25 kg, mu_r 0.35): the drift of the turn to face up
    # or down is far longer than the leg, so most of the turn is made at the point, in place;
    # the plan predicts the slide from holding.turn_slide and refuses it (limit 2 cm). Driven
    # anyway (no limit), the robot leaves the 3 cm corridor by about the predicted amount
    # (8 cm predicted, 7.8 cm measured).
    m = generated.Mission(((0.0, 0.033, 0.0),), (0.0, 0.0, 1.56), 2.25, 0.35)
    p, adhesion, guide = robot_settings(m)
    refusal = plan_refusal(list(m.waypoints), m.start, **guide)
    assert refusal is not None and "for the hold slides the robot about" in refusal, refusal
    predicted = float(refusal.split("about ")[1].split(" cm")[0]) / 100
    result = inprocess.run(m.waypoints, m.stop_time, 0.05, "jacobi", start=m.start, parameters=p,
                           guide={**guide, "slide_margin": 1.0}, adhesion=adhesion, stop_when_done=0.5)
    measured = mission.measure(result, m.text, m.start[:2])["path"]
    assert measured > mission.PATH_BAND and abs(measured - predicted) < 0.3 * predicted, (measured, predicted)


@pytest.mark.parametrize("sweep, m, mu_r", [(False, 3.0, 0.3), (False, 1.0, 0.9), (True, 3.0, 0.9), (True, 1.75, 0.9)])
def test_the_documented_missions_meet_every_number_across_the_robots_range(sweep, m, mu_r):
    # the shipped missions with robots at the corners of the range (1-3 kg, mu_r 0.3-0.9), each
    # with the thrust settings and slide a mission binds for it, at 50 ms within the missions'
    # own stop times (the sweep with 3 kg and mu_r 0.3, which meets every number as judged but
    # whose guide reports done only after its 180 s, docs/cosimulation.md, is left to
    # benchmarks/missions.py --corners for the suite's time; 2.7 cm from the polyline on the
    # waypoint mission is that robot's closest)
    text, stop = (mission.SWEEP_WAYPOINTS, mission.SWEEP_STOP_TIME) if sweep else (mission.WAYPOINTS, mission.STOP_TIME)
    robot = generated.Mission(tuple(mission.parse_waypoints(text)), (0.0, 0.0, 0.0), m, mu_r)
    p, adhesion, guide = robot_settings(robot)
    result = inprocess.run(robot.waypoints, stop, 0.05, "jacobi", parameters=p, guide=guide, adhesion=adhesion,
                           stop_when_done=0.5)
    assert _judge(robot, result, adhesion) == [], str(robot)


#: Two missions of the family that the guide accepts, and one it refuses, run through the FMUs.
DIAGONAL_HOLD = generated.Mission(((0.4, -0.4, 2.0),), (0.0, 0.0, 0.0), 2.2, 0.4)
TRAVERSE_HOLD = generated.Mission(((0.3, 0.0, 0.0), (0.3, -0.4, 1.5)), (0.0, 0.0, 0.0), 1.3, 0.8)
SIDEWAYS_HOLD = generated.Mission(((0.0, 0.0, 3.0),), (0.0, 0.0, math.pi / 2), 1.75, 0.5)


def _ssp(tmp_path, m):
    p, adhesion, guide = robot_settings(m)
    # the adhesion controller's settings follow the robot's values (mission.follow_robot)
    return mission.write_mission(tmp_path / "generated.ssp", m.text, m.start, m.stop_time, 0.05,
                                 robot={"m": m.m, "mu_r": m.mu_r}, guide=guide)


@pytest.mark.parametrize("m, algorithm", [(DIAGONAL_HOLD, "jacobi"), (TRAVERSE_HOLD, "gauss-seidel")])
def test_generated_missions_through_the_fmus_meet_every_number_and_equal_the_in_process_run(tmp_path, m, algorithm):
    p, adhesion, guide = robot_settings(m)
    assert plan_refusal(list(m.waypoints), m.start, **guide) is None
    result = master.simulate(_ssp(tmp_path, m), m.stop_time, 0.05, algorithm, record=list(mission.RECORD))
    assert _judge(m, result, adhesion) == [], str(m)
    mine = inprocess.run(m.waypoints, m.stop_time, 0.05, algorithm, start=m.start, parameters=p, guide=guide,
                         adhesion=adhesion)
    # the same laws and the same exchange, SSP's initial exchange included (the in-process runner
    # repeats the master's): until the guide reports done 1.3e-14 m and 2.3e-13 m measured, the
    # round-off of the two processes' arithmetic. Standing after it, the thrust follows the most
    # used wheel (a max over four uses that trade places at rest) and that round-off grows, to
    # 1.1e-6 m in 30 s (Jacobi)
    done = int(np.argmax(result["guide.done"] > 0.5))
    assert done > 0
    for name, bound in (("robot.X", 1e-9), ("robot.Y", 1e-9), ("robot.F_a", 1e-6), ("robot.u_r1", 1e-7),
                        ("robot.u_r2", 1e-7), ("guide.psi_cmd", 1e-9)):
        assert np.abs(mine[name][:done + 1] - result[name][:done + 1]).max() < bound, name
    for name in ("robot.X", "robot.Y"):
        assert np.abs(mine[name] - result[name]).max() < 1e-5, name


def test_a_mission_the_robot_cannot_drive_is_refused_at_the_first_step_with_the_reason(tmp_path):
    # facing sideways at its start, the robot must turn a quarter to hold there: that turn
    # slides it 10 cm downhill (docs/cosimulation.md) and there is no leg to make it on
    with pytest.raises(PlanError, match=r"waypoint 1 \(0, 0\): holding needs the robot to face up or down"):
        plan([(0.0, 0.0, 3.0)], (0.0, 0.0), math.pi / 2)
    with pytest.raises(master.CosimError) as refused:
        master.simulate(_ssp(tmp_path, SIDEWAYS_HOLD), 1.0, 0.05, record=["robot.X", "robot.Y"])
    assert refused.value.component == "guide" and refused.value.time == 0.0
    assert "the mission cannot be driven from the start (0, 0) m, psi = 1.5708 rad: waypoint 1" in str(refused.value)


def test_a_turn_is_planned_on_the_leg_whose_drift_runs_forwards():
    # up then across: the turn onto the traverse is made at its start (the creep carries the
    # robot along it); across then up: on the end of the traverse, where the creep carries it
    # into the corner, not below the foot of the leg up (the drift model, controllers.drift)
    up_across = plan([(1.0, 0.0, 0.0), (1.0, -1.0, 0.0), (1.0, -1.0, 0.0)], (0.0, 0.0), 0.0)
    assert up_across[0].profile is None
    across_up = plan([(0.0, -1.0, 0.0), (1.0, -1.0, 0.0)], (0.0, 0.0), math.pi / 2)
    assert across_up[0].profile is not None and across_up[0].profile[0][1] == across_up[1].heading


@pytest.mark.parametrize("jitter", [0.0, 1e-9, -1e-9, "rounded"])
def test_a_hold_ends_at_the_step_nearest_its_time_whatever_the_masters_rounding(jitter):
    # a 5 s hold at 10 ms steps ends after exactly 500 steps, whether the master hands over
    # h exactly, a hair long or short, or as differences of times rounded to nanoseconds
    # (OMSimulator ended such a hold one step early)
    g = WaypointGuide([(0.0, 0.0, 5.0)])
    steps = 0
    while not g.done and steps < 1000:
        if jitter == "rounded":
            h = round((steps + 1) * 0.01 * 1e9) / 1e9 - round(steps * 0.01 * 1e9) / 1e9
        else:
            h = 0.01 + jitter
        g.step(h, 0.0, 0.0, 0.0)
        steps += 1
    assert steps == 500


def test_a_guide_without_progress_reports_stalled_after_stall_time_and_says_why():
    # the step at time t sees the robot where it is at t; the robot does not move: the step
    # that sees it at 5 s has seen 5 s without 1 mm of approach
    g = WaypointGuide([(1.0, 0.0, 0.0)], stall_time=5.0)
    for k in range(100):                             # seeing it at 0, 0.05, ..., 4.95 s
        g.step(0.05, 0.0, 0.0, 0.0)
        assert not g.stalled and g.stall_reason == ""
    g.step(0.05, 0.0, 0.0, 0.0)                      # at 5 s
    assert g.stalled
    assert g.stall_reason.startswith("no progress for 5.0 s towards the end of the leg to waypoint 1 (1, 0) m")
    g.step(0.05, 0.002, 0.0, 0.0)                    # 2 mm closer: progress again
    assert not g.stalled
    # a step longer than stall_time / HOLD_SLACK (120 s at stall_time = 30 s) stalls
    # after one step without progress, for that step's length, not at its first "for 0.0 s"
    # (red team 13, --step 1000)
    g = WaypointGuide([(1.0, 0.0, 0.0)], stall_time=30.0)
    g.step(1000.0, 0.0, 0.0, 0.0)
    assert not g.stalled and g.stall_reason == ""
    g.step(1000.0, 0.0, 0.0, 0.0)
    assert g.stalled and g.stall_reason.startswith("no progress for 1000.0 s towards the end of the leg to waypoint 1")


def test_the_guide_fmu_reports_stalled_in_its_output_and_message():
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from wcr.fmi.build import BUILD_DIR, ensure_all
    ensure_all(BUILD_DIR)
    fmu = BUILD_DIR / "WaypointGuide.fmu"
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    folder = extract(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="guide")
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setString([vr["waypoints"]], ["1.0,0.0,0"])
    s.setReal([vr["stall_time"]], [2.0])
    s.exitInitializationMode()
    flags = []
    for k in range(60):                               # 3 s at 50 ms, the robot standing still
        s.doStep(k * 0.05, 0.05)
        flags.append(s.getBoolean([vr["stalled"]])[0])
    message = s.getString([vr["message"]])[0].decode()
    s.terminate()
    s.freeInstance()
    assert flags.index(True) == 40                    # the step from 2.0 s, which sees 2 s without progress
    assert all(flags[40:]) and message.startswith("no progress for 2.9 s towards the end of the leg to waypoint 1 "
                                                  "(1, 0) m") and message.endswith("(stall_time = 2 s)")


def _turn_slide_bench():
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "turn_slide.py"
    spec = importlib.util.spec_from_file_location("turn_slide_bench", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("psi_a, psi_b", [(math.pi / 2, 0.0), (0.0, math.pi / 2)])
def test_turn_in_place_slides_as_the_plan_predicts(psi_a, psi_b):
    # a quarter turn in place between sideways and up (2 kg, mu_r 0.6, the thrust raised for the
    # manoeuvre, the heading ramped at the guide's turn rate; benchmarks/turn_slide.py measures
    # 30 such turns): the plan's model (holding.turn_slide times the creep direction, integrated
    # over the turn) predicts the displacement within 0.25 rad of its direction and its size
    # within -20 % / +60 % (measured 1.04 turning towards up, 1.31 turning away from it: the
    # model under-predicts a turn that starts facing up or down)
    bench = _turn_slide_bench()
    row = bench.compare(psi_a, psi_b, 2.0, 0.6, 0.05)
    assert row["angle"] < 0.25, row
    assert 0.8 < row["ratio"] < 1.6, row
    # and it slides downhill, by centimetres
    assert row["measured"][0] < -0.03, row


@pytest.mark.parametrize("waypoints, start, m, mu_r", [
    # facing 0.47 rad from up, 3.3 cm from a hold across the wall: the profile of the turn to
    # face up starts before the leg does, so the robot turns on from its own heading (the plan
    # used to count a turn onto the leg and back, 10 cm, and refuse it)
    (((0.0, -0.033, 0.0),), (0.0, 0.0, 0.469), 2.61, 0.53),
    # facing 2.91 rad (nearly down), a hold 31 cm up, then legs of 5 and 7 cm (the plan used to
    # refuse the corner between them, 4 cm predicted)
    (((0.307, 0.0, 1.9), (0.27, 0.035, 0.0), (0.337, 0.014, 0.0)), (0.0, 0.0, 2.911), 1.3, 0.71),
])
def test_a_short_leg_entered_further_round_than_its_turn_is_driven_within_every_limit(waypoints, start, m, mu_r):
    _planned_and_driven_within_every_limit(waypoints, start, m, mu_r)


def test_a_robot_facing_exactly_sideways_may_hold_facing_down_when_that_turn_drifts_forwards():
    # facing exactly sideways (psi = -pi/2, body x along +Y) up and down are both a quarter
    # turn away: the hold may face either (each the short way round); from psi = -1 down is
    # -pi, 2.14 rad away (not +pi, 4.14 rad the long way round)
    assert sorted(hold_headings(-math.pi / 2)) == pytest.approx([-math.pi, 0.0], abs=1e-12)
    assert sorted(hold_headings(math.pi / 2)) == pytest.approx([0.0, math.pi], abs=1e-12)
    assert hold_headings(-1.0) == pytest.approx([0.0, -math.pi], abs=1e-12)
    # by hand: at psi the creep is (X, Y) = (-sin^2 psi, -sin psi cos psi) per unit (downhill
    # along body y); on the line along -Y (tangent (0, -1), normal (1, 0)), the speed along the
    # heading (cos psi, -sin psi) that cancels the creep's part across it, (sin^2 psi) / cos psi,
    # adds sin psi (sin^2 psi) / cos psi along the line, so the drift is
    # sin psi cos psi + sin^3 psi / cos psi: 0.3 rad past sideways towards down (psi = -pi/2 - 0.3,
    # cos psi < 0) it is +3.23 (forwards), towards up (psi = -pi/2 + 0.3) -3.23 (backwards)
    for offset, sign in ((-0.3, 1.0), (0.3, -1.0)):
        psi = -math.pi / 2 + offset
        s, c = math.sin(psi), math.cos(psi)
        assert drift(psi, (0.0, -1.0), stopping=True) == pytest.approx(s * c + s ** 3 / c, rel=1e-12)
        assert math.copysign(1.0, drift(psi, (0.0, -1.0), stopping=True)) == sign
    # so a robot driven backwards along -Y facing exactly +Y (from psi = -1.6 the leg's backward
    # heading is -pi/2 to the last bit) turns to face down on the end of the leg, where the creep
    # carries it into the hold; facing up it would slide backwards (22 cm: the plan refused it)
    tasks = plan([(0.0, -0.4, 1.0)], (0.0, 0.0), -1.6)
    assert tasks[0].heading == -math.pi / 2 and tasks[0].direction == -1.0
    assert tasks[1].kind == "hold" and tasks[1].heading == pytest.approx(-math.pi, abs=1e-12)
    assert tasks[0].profile is not None and tasks[0].profile[0][1] == tasks[1].heading
    # and driven (a 1.3 kg robot with mu_r = 0.8, 50 ms, Jacobi) it meets every number of the missions
    m = generated.Mission(((0.0, -0.4, 1.0),), (0.0, 0.0, -1.6), 1.3, 0.8)
    p, adhesion, guide = robot_settings(m)
    assert plan_refusal(list(m.waypoints), m.start, **guide) is None
    result = inprocess.run(m.waypoints, m.stop_time, 0.05, "jacobi", start=m.start, parameters=p, guide=guide,
                           adhesion=adhesion, stop_when_done=0.5)
    assert result["guide.done"][-1] > 0.5
    assert _judge(m, result, adhesion) == []


def test_held_on_a_leg_up_a_turn_drifts_down_it_while_in_place_its_creep_partly_cancels():
    # by hand: on the vertical line (tangent (1, 0), normal (0, 1)) the speed along the heading
    # (cos psi, -sin psi) that cancels the creep's part across it, (-sin psi cos psi) / sin psi,
    # adds -cos^2 psi along the line: with the creep's own -sin^2 psi the drift is -1 at every
    # heading (away from the line's own heading): held on a leg up, a turn always slides it down
    for psi in (0.3, 0.8, 1.2, math.pi / 2, 2.0, 2.8, -0.5, -2.5):
        assert drift(psi, (1.0, 0.0)) == pytest.approx(-1.0, abs=1e-12)
    # in place the creep (-sin^2 psi, -sin psi cos psi) per radian integrates over a quarter turn
    # from sideways to up to (-pi/4, -1/2), 0.93 of the 1.57 the held turn slides down the leg;
    # the plan's path counts it up to the leg's heading (standing at the start, the robot would
    # have to move backwards along its heading to hold the line there too, so it creeps), and its
    # 48 midpoint samples land within 1e-4 of it
    path = slide_path(math.pi / 2, 0.0, (1.0, 0.0), 1.0, (0.0, 0.0), safety=1.0)
    assert path[-1] == pytest.approx((-math.pi / 4, -0.5), abs=1e-4)
    # its distance from the leg (behind the start, below it) is its distance from the start
    assert off_polyline(path, [(0.0, 0.0), (1.0, 0.0)]) == pytest.approx(math.hypot(*path[-1]), abs=1e-12)


def _planned_and_driven_within_every_limit(waypoints, start, m, mu_r):
    """The mission is planned (not refused) and, driven in process at 50 ms (Jacobi), done
    within every limit of the mission's check."""
    mission_ = generated.Mission(waypoints, start, m, mu_r)
    p, adhesion, guide = robot_settings(mission_)
    assert plan_refusal(list(mission_.waypoints), mission_.start, **guide) is None
    result = inprocess.run(mission_.waypoints, mission_.stop_time, 0.05, "jacobi", start=mission_.start,
                           parameters=p, guide=guide, adhesion=adhesion, stop_when_done=0.5)
    assert result["guide.done"][-1] > 0.5
    assert _judge(mission_, result, adhesion) == []


@pytest.mark.parametrize("waypoints, start, m, mu_r", [
    # half a radian off a leg up at the start: held on the leg the turn would slide the robot
    # 2.6 cm down it (the plan refused it, 3 cm); the guide turns it in place (the speed that
    # would hold it on the leg drives it backwards), 1.0 cm off the polyline predicted
    (((0.5, 0.0, 0.0),), (0.0, 0.0, 0.5), 2.0, 0.6),
    # a 4.5 cm traverse between two holds facing down (1.09 kg): the robot swings out towards
    # the traverse and back, the creep carrying it across (the plan refused it, 10 cm predicted)
    (((0.0, 0.0, 1.0), (0.0, 0.045, 1.0)), (0.0, 0.0, math.pi), 1.09, 0.58),
])
def test_a_turn_the_plan_used_to_over_refuse_is_driven_within_every_limit(waypoints, start, m, mu_r):
    _planned_and_driven_within_every_limit(waypoints, start, m, mu_r)


@st.composite
def shaped_missions(draw):
    """The red team's shapes (wcr/control/generated.py's shaped: squares, zig-zags, legs straight
    back, spirals, repeated and close waypoints, starts away from the first waypoint, holds
    everywhere; the legs of metres are left to benchmarks/missions.py --shapes for the suite's time)."""
    shapes = tuple(s for s in generated.SHAPES if s != "long")
    return generated.shaped(lambda low, high: draw(st.floats(low, high, allow_nan=False)), shapes)


@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(m=shaped_missions())
def test_a_mission_of_the_red_teams_shapes_at_50_ms_is_refused_with_its_reason_or_meets_every_number(m):
    _refused_or_within_every_limit(m, 0.05, "jacobi")


@pytest.mark.parametrize("waypoints, start, m, mu_r", [
    # a closed rectangle with holds: the traverse into the hold at (-0.31, 0), with a leg up after
    # it, used to reach the corner at 0.08 m/s with 0.87 rad of its turn left and slide 4.5 cm
    # below it (the speed outran the ramped heading command of the turn's profile)
    (((0.0, -1.145, 2.4), (-0.31, -1.145, 2.1), (-0.31, 0.0, 3.0), (0.0, 0.0, 1.0)), (0.0, 0.0, 3.142), 2.9, 0.88),
    # a leg straight back along itself and again, holds at both ends: 4.7 cm below the start
    (((0.05, 0.365, 1.1), (0.0, 0.0, 1.5), (0.05, 0.365, 0.0), (0.0, 0.0, 0.0)), (0.0, 0.0, 1.881), 1.35, 0.72),
])
def test_a_turn_made_on_the_end_of_a_traverse_is_done_before_the_corner(waypoints, start, m, mu_r):
    _planned_and_driven_within_every_limit(waypoints, start, m, mu_r)


def test_a_start_turn_past_sideways_onto_a_traverse_is_refused_with_the_slide_it_has():
    # from psi = 1.99 (0.42 rad past sideways, facing partly down) onto a traverse along -Y with
    # holds (2.38 kg, mu_r 0.34): standing, the robot cannot hold the line while it turns (that
    # would take a speed backwards along the leg), so it creeps in place to the leg's heading;
    # the plan's path counts that creep to the end of the turn (it used to stop 0.15 rad short:
    # 1.8 cm predicted, accepted, 3.06 cm measured off the polyline). Driven anyway the robot
    # leaves the polyline by the predicted amount within 30 %
    m = generated.Mission(((0.0, -0.807, 2.7), (0.0, -1.233, 2.3)), (0.0, 0.0, 1.99), 2.38, 0.34)
    p, adhesion, guide = robot_settings(m)
    refusal = plan_refusal(list(m.waypoints), m.start, **guide)
    assert refusal is not None and "there is no leg before it to make the turn on" in refusal, refusal
    predicted = float(refusal.split("about ")[1].split(" cm")[0]) / 100
    result = inprocess.run(m.waypoints, 20.0, 0.05, "jacobi", start=m.start, parameters=p,
                           guide={**guide, "slide_margin": 1.0}, adhesion=adhesion)
    measured = mission.measure(result, m.text, m.start[:2])["path"]
    assert abs(measured - predicted) < 0.3 * predicted, (measured, predicted)


def test_a_hold_where_the_robot_stands_a_little_off_facing_up_is_turned_to_in_place_and_held():
    # a hold at the start, the robot 0.1 rad off facing up: a turn in place leaves it 0.8 mm
    # across the vertical through the point (the plan's estimate, 2.1 times the creep), which
    # facing up it cannot take back; within 2.5 mm the plan accepts it (it used to refuse it,
    # 'slides it about 0 cm'), and the hold is met within 5 mm (measured 1.0 mm)
    _planned_and_driven_within_every_limit(((0.0, 0.0, 2.0),), (0.0, 0.0, 0.1), 2.0, 0.6)
    # 0.3 rad off, it would leave the robot 6.9 mm across: refused, saying so
    refusal = plan_refusal([(0.0, 0.0, 2.0)], (0.0, 0.0, 0.3))
    assert refusal is not None and "across the vertical through the point (at most 2.5 mm" in refusal, refusal


def test_a_hold_starts_only_once_the_robot_is_slow_on_the_point():
    # a leg straight back up to the start with a hold there (2.53 kg, mu_r 0.39, 50 ms,
    # Gauss-Seidel): the robot came through the point at 4.4 mm/s, started its hold there,
    # overshot and ended 5.2 mm off. The hold now waits until it is slower than HOLD_SPEED on the
    # point (2.5 mm/s; it comes onto it at about 1.4 mm/s), and the end is within 5 mm
    m = generated.Mission(((-0.682, 0.0, 0.0), (0.0, 0.0, 1.2)), (0.0, 0.0, -0.273), 2.53, 0.39)
    p, adhesion, guide = robot_settings(m)
    assert plan_refusal(list(m.waypoints), m.start, **guide) is None
    result = inprocess.run(m.waypoints, m.stop_time, 0.05, "gauss-seidel", start=m.start, parameters=p, guide=guide,
                           adhesion=adhesion, stop_when_done=0.5)
    assert result["guide.done"][-1] > 0.5 and _judge(m, result, adhesion) == []
    held = np.nonzero(result["guide.holding"] > 0.5)[0][0]
    assert math.hypot(result["robot.v_x"][held - 1], result["robot.v_y"][held - 1]) <= 0.0025


def test_a_hold_turned_at_the_end_of_a_leg_nearly_down_is_judged_on_the_vertical_from_the_heading_it_arrives_with():
    # a hold facing up at the end of a 14 cm leg nearly down (driven backwards at heading 0.25):
    # no drift carries the robot along that leg as it turns, so the hold makes the turn, holding
    # it on the vertical through the point, where the drift is -1 per radian (by hand: slide x
    # (0.25 + ARRIVAL) = 0.0748 x 0.35 = 2.6 cm > 2 cm). The red team's robot arrived at 0.34 rad
    # and slid 2.5 cm (3.1 cm off the polyline); the leg's drift had predicted 1.5 cm, accepted
    waypoints = [(0.04, 0.129, 0.0), (0.074, 0.242, 0.0), (-0.063, 0.277, 0.6), (-0.011, 0.4, 1.8)]
    refusal = plan_refusal(waypoints, (0.0, 0.0, -0.885), slide=0.0748)
    assert refusal is not None and refusal.startswith("waypoint 3 (-0.063, 0.277): turning to face up or down"), refusal
    assert float(refusal.split("about ")[1].split(" cm")[0]) == pytest.approx(100 * 0.0748 * (0.25 + 0.1), abs=0.5)


def test_a_turn_onto_a_leg_shorter_than_its_drift_then_a_leg_straight_back_is_planned_from_the_heading_the_robot_has():
    # Found by a fresh-clone run of the hypothesis test above: up 1 m, 3.2 cm across, 1 m straight
    # back. The turn onto the 3.2 cm leg outlasts it (0.84 of 1.57 rad at its end); the turn on
    # the end of that leg onto the leg back was judged from the leg's planned heading, i.e. as no
    # turn at all, and the robot made the rest in place at the corner: 5.8-5.9 cm off the
    # polyline. Judged from the heading it has there, the plan puts that rest on the short leg's
    # end, where its drift carries the robot into the corner: 0.83 cm off, every number met.
    _planned_and_driven_within_every_limit(((1.0, 0.0, 0.0), (1.0, 0.032, 0.0), (1.0, -0.968, 1.0)),
                                           (0.0, 0.0, 0.0), 1.0, 0.5)
