"""The controller contract (docs/controllers.md, issue 23 items 1 and 5): the mission's checks
judge the robot's signals alone, read the mission from the SSP, and so judge a replacement
controller FMU the project did not write; the guide takes its waypoints also as FMI 2 arrays,
by one rule (issue 24, for masters that cannot set Strings)."""
import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from wcr.control.waypoint_arrays import WP_ARRAY_MAX, as_arrays, waypoints_of
from wcr.cosim import master, mission
from wcr.cosim.ssp import ComponentSpec, write_ssp

from test_plant_range import build_pythonfmu


# --- the judge on runs generated here ----------------------------------------------------

def _run_along(points, start=(0.0, 0.0), speed=0.1, h=0.05, linger=0.5, offset=0.0):
    """A recorded 'run' (structured array of REQUIRED_SIGNALS) that drives along the polyline at
    ``speed``, stays ``hold + linger`` s at each waypoint with a hold, ``offset`` m to the side."""
    track, t = [(0.0, *start)], 0.0
    here = start
    for X, Y, hold in points:
        length = math.hypot(X - here[0], Y - here[1])
        n = max(1, int(math.ceil(length / (speed * h))))
        for k in range(1, n + 1):
            t += h
            track.append((t, here[0] + (X - here[0]) * k / n, here[1] + (Y - here[1]) * k / n + offset))
        for _ in range(int(math.ceil((hold + linger) / h)) if hold > 0 else 0):
            t += h
            track.append((t, X, Y + offset))
        here = (X, Y)
    names = ["time"] + list(mission.REQUIRED_SIGNALS)
    result = np.zeros(len(track), dtype=[(n, float) for n in names])
    result["time"], result["robot.X"], result["robot.Y"] = np.array(track).T
    for i in range(1, 5):
        result[f"robot.u_r{i}"] = 0.15
        result[f"robot.F_N{i}"] = 20.0
    result["robot.F_a"] = 80.0
    return result


@pytest.fixture(scope="module")
def ssp(tmp_path_factory):
    return mission.write(tmp_path_factory.mktemp("judge") / "closed_loop.ssp")


def test_the_judge_passes_a_run_that_keeps_to_every_number_and_reads_the_mission_from_the_ssp(ssp):
    points = mission.parse_waypoints(mission.WAYPOINTS)
    assert mission.mission_of(ssp)["waypoints"] == points
    assert mission.judge(_run_along(points), ssp) == []
    columns = _run_along(points)
    assert mission.judge({name: columns[name] for name in columns.dtype.names}, ssp) == []   # a mapping too


def test_the_judge_names_each_miss_in_the_users_terms(ssp):
    points = mission.parse_waypoints(mission.WAYPOINTS)
    short = [(X, Y, hold - 2.0 if hold == 5 else hold) for X, Y, hold in points]     # a 3 s hold of 5
    misses = mission.judge(_run_along(short, linger=0.0), ssp)
    assert misses == [m for m in misses if "\n" not in m] and len(misses) == 1, misses
    assert misses[0].startswith("waypoint 2 (1, -1) was not held 5 s within 5 mm"), misses
    off = mission.judge(_run_along(points, offset=0.04), ssp)        # 4 cm beside the whole way
    assert any(m.startswith("the robot is 4.0 cm from the waypoint polyline") for m in off), off
    assert any("ends at" in m and "40.0 mm from the last waypoint" in m for m in off), off
    run = _run_along(points)
    run["robot.F_a"][10] = 200.0                                     # above F_a_max = 137.34 N
    run["robot.u_r3"][20:] = 0.15 + 20.0                             # one jump of 20 N m: within 30
    run["robot.F_N2"][30] = -1.0
    misses = mission.judge(run, ssp)
    assert "the thrust F_a the robot received left [39.49, 137.34] N: 80.00..200.00 N" in misses, misses
    assert not any(m.startswith("the torque of wheel") for m in misses), misses
    # (the row is at t = 30 h = 1.5 s)
    assert "a wheel lifted off (smallest normal force -1.00 N, wheel 2 at t = 1.5 s)" in misses, misses
    run["robot.u_r3"][40:] = 0.15                                    # and back: 40 N m in total
    assert "the torque of wheel 3 varies by 40.0 N m in total (limit 30 N m)" in mission.judge(run, ssp)


def test_the_judge_says_in_one_line_which_robot_signals_it_lacks(ssp):
    run = _run_along(mission.parse_waypoints(mission.WAYPOINTS))
    names = [n for n in run.dtype.names if n != "robot.F_N3"]
    misses = mission.judge(run[names], ssp)
    assert len(misses) == 1 and misses[0].startswith("the run did not record robot.F_N3: "), misses


def test_the_judge_takes_parameter_overrides_by_the_guides_one_rule(ssp):
    # The SSP gives the waypoints twice (String and arrays, wp_count = 3). A String given over it
    # replaces both (the master binds wp_count = 0 with it), so the run along the SSP's own
    # waypoints misses the given mission, with wp_count = 0 given or not; the arrays win only
    # where wp_count is given too.
    points = mission.parse_waypoints(mission.WAYPOINTS)
    run = _run_along(points)
    for given in ({"guide.waypoints": "0.5,0.5,0"}, {"guide.waypoints": "0.5,0.5,0", "guide.wp_count": "0"}):
        misses = mission.judge(run, ssp, given)
        assert any("from the last waypoint" in m for m in misses), (given, misses)
    assert mission.judge(run, ssp, {"guide.waypoints": "0.5,0.5,0", "guide.wp_count": "3"}) == []
    # the start pose and the thrust bounds come from the bindings too
    moved = mission.judge(_run_along(points, start=(0.1, 0.0)), ssp, {"robot.X_start": "0.1"})
    assert moved == []
    assert mission.judge(run, ssp, {"adhesion.F_a_max": 70.0})[0].startswith(
        "the thrust F_a the robot received left [39.49, 70] N"), mission.judge(run, ssp, {"adhesion.F_a_max": 70.0})


coordinate = st.floats(-3.0, 3.0, allow_nan=False).map(lambda v: round(v, 3))
missions = st.lists(st.tuples(coordinate, coordinate, st.sampled_from([0.0, 0.0, 0.5, 2.0])), min_size=1, max_size=6)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(points=missions, start=st.tuples(coordinate, coordinate), side=st.floats(-1.0, 1.0))
def test_for_generated_missions_the_judge_passes_a_run_on_the_polyline_and_names_one_beside_it(ssp, points, start, side):
    # Runs generated along any polyline (legs of any direction and length, holds anywhere, any
    # start): on it the checks pass; 4-6 cm beside it they name the polyline and the end.
    # The mission is given as overrides of the SSP's bindings, as `wcr cosim --set` does.
    text = "; ".join(f"{X!r},{Y!r},{hold!r}" for X, Y, hold in points)
    overrides = {"guide.waypoints": text, "guide.wp_count": 0, "robot.X_start": start[0], "robot.Y_start": start[1]}
    assert mission.judge(_run_along(points, start), ssp, overrides) == []
    offset = math.copysign(0.04 + 0.02 * abs(side), side)
    misses = mission.judge(_run_along(points, start, offset=offset), ssp, overrides)
    assert any(m.startswith("the robot is ") and "from the waypoint polyline" in m for m in misses) or \
        all(math.hypot(X - start[0], Y - start[1]) < 1e-9 for X, Y, _ in points), misses
    assert any("from the last waypoint" in m for m in misses), misses


@given(points=st.lists(st.tuples(coordinate, coordinate, st.floats(0.0, 1e7)), min_size=1, max_size=WP_ARRAY_MAX))
def test_the_array_form_gives_back_any_mission_the_string_gives(points):
    values = as_arrays(points)
    text = "; ".join(f"{X!r},{Y!r},{hold!r}" for X, Y, hold in points)
    assert waypoints_of("0,0,0", values["wp_count"], values.__getitem__) == waypoints_of(text, 0, values.get)


def test_the_waypoint_arrays_win_when_wp_count_is_set_and_hold_what_the_string_holds():
    points = [(0.5, -0.25, 0.0), (1e6, -1e6, 1e7)]
    values = as_arrays(points)
    assert values["wp_count"] == 2 and values["wp_X[2]"] == 1e6 and values["wp_hold[2]"] == 1e7
    assert waypoints_of("0,0,0", 2, values.__getitem__) == points
    assert waypoints_of("0,0,0", 0, values.__getitem__) == [(0.0, 0.0, 0.0)]
    with pytest.raises(ValueError, match=r"wp_hold\[1\] = -1\.0 s: the hold time of waypoint 1"):
        waypoints_of("", 1, {"wp_X[1]": 0.0, "wp_Y[1]": 0.0, "wp_hold[1]": -1.0}.__getitem__)
    with pytest.raises(ValueError, match=f"from 1 to {WP_ARRAY_MAX}"):
        waypoints_of("", WP_ARRAY_MAX + 1, values.get)
    with pytest.raises(ValueError, match=f"at most {WP_ARRAY_MAX}"):
        as_arrays([(0.0, 0.0, 0.0)] * (WP_ARRAY_MAX + 1))


def test_the_guide_fmu_drives_to_the_arrays_waypoints_not_the_strings(tmp_path):
    # A master that drops the String (OMSimulator) still gives the mission through the arrays;
    # given both, the arrays win (wp_count >= 1): the robot climbs to 0.15 m, not 0.4 m.
    arrays = {f"guide.{k}": v for k, v in as_arrays([(0.15, 0.0, 1.0)]).items()}
    ssp = mission.write(tmp_path / "arrays.ssp", parameters={"guide.waypoints": "0.4,0,1", **arrays})
    result = master.simulate(ssp, 8.0, 0.05, "jacobi", record=list(mission.REQUIRED_SIGNALS))
    assert abs(result["robot.X"][-1] - 0.15) <= 0.005 and abs(result["robot.Y"][-1]) <= 0.005
    assert mission.judge(result, ssp) == []


# --- a replacement controller of the test's own ------------------------------------------

MINIMAL_MOTION = '''
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class MinimalMotion(Fmi2Slave):
    """A motion controller written to docs/controllers.md's contract and nothing else: a
    proportional-integral speed law with the gravity feed-forward, a proportional-derivative
    heading law."""
    author = "wcr tests"
    description = "a minimal motion controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.v_cmd = self.psi_cmd = self.v_x = self.psi = self.omega = 0.0
        self.u_r1 = self.u_r2 = self.u_r3 = self.u_r4 = 0.0
        self.mass, self.r, self.c_r, self.g = 1.75, 0.035, 0.1, 9.81
        self.k_v, self.k_i, self.k_psi, self.k_omega, self.feed_forward = 1.0, 5.0, 0.5, 0.5, 1.0
        self.integral = 0.0
        for name in ("v_cmd", "psi_cmd", "v_x", "psi", "omega"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for i in range(1, 5):
            self.register_variable(Real(f"u_r{i}", causality=Fmi2Causality.output))
        for name in ("mass", "r", "c_r", "g", "k_v", "k_i", "k_psi", "k_omega", "feed_forward"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))

    def _law(self):
        common = (self.feed_forward * self.r * self.mass * self.g * math.cos(self.psi) / 4
                  + self.c_r * self.v_cmd / self.r + self.k_v * (self.v_cmd - self.v_x) + self.integral)
        error = math.atan2(math.sin(self.psi_cmd - self.psi), math.cos(self.psi_cmd - self.psi))
        turn = max(-0.5, min(0.5, self.k_psi * error - self.k_omega * -self.omega))   # psi_dot = -omega
        left, right = common + turn, common - turn
        self.u_r1, self.u_r2, self.u_r3, self.u_r4 = left, right, left, right

    def exit_initialization_mode(self):
        self._law()                 # the first step's torques, from the inputs' start values

    def do_step(self, current_time, step_size):
        self.integral += self.k_i * (self.v_cmd - self.v_x) * step_size
        self._law()                 # from the inputs held over the step; published at its end
        return True
'''


@pytest.fixture(scope="module")
def minimal_motion(tmp_path_factory):
    return build_pythonfmu(tmp_path_factory.mktemp("minimal"), "minimal_motion", MINIMAL_MOTION)


def _with_motion(tmp_path, fmu, parameters, waypoints="0.4,0,2"):
    components = mission.components(mission.BUILD_DIR, waypoints)
    values = mission.follow_robot({})
    plant = {k.split(".", 1)[1]: v for k, v in values.items() if k in mission.PLANT_CONSTANTS}
    components[1] = ComponentSpec("motion", fmu, {**plant, **parameters})
    return write_ssp(tmp_path / "minimal.ssp", "minimal", components, mission.CONNECTIONS, 12.0, 0.05)


def test_a_minimal_motion_controller_of_the_users_own_meets_the_mission_judged_from_the_robot(tmp_path, minimal_motion):
    ssp = _with_motion(tmp_path, minimal_motion, {})
    result = master.simulate(ssp, 12.0, 0.05, "jacobi", record=list(mission.REQUIRED_SIGNALS))
    assert mission.judge(result, ssp) == []
    assert abs(result["robot.X"][-1] - 0.4) <= 0.005


def test_the_judge_reports_what_a_broken_replacement_misses(tmp_path, minimal_motion):
    # without the gravity feed-forward and with a weak speed gain the robot does not climb to
    # the waypoint in time: the judge says so from the robot's pose alone
    ssp = _with_motion(tmp_path, minimal_motion, {"feed_forward": 0.0, "k_v": 0.05, "k_i": 0.0})
    result = master.simulate(ssp, 12.0, 0.05, "jacobi", record=list(mission.REQUIRED_SIGNALS))
    misses = mission.judge(result, ssp)
    assert any(m.startswith("the robot ends at") for m in misses), misses
    assert any(m.startswith("waypoint 1 (0.4, 0) was") for m in misses), misses


# --- a replacement guide of the user's own, put in place of ours as docs/controllers.md says ---

#: A guide written from docs/controllers.md's table alone (inputs X, Y, psi, v_x, v_y; outputs
#: v_cmd, psi_cmd, manoeuvre; the mission in the String parameter ``waypoints``): legs up and down
#: one vertical line, facing up all the way (backwards to go down), so no turn and manoeuvre 0;
#: a hold counted as the sum of its steps. ``hold_share`` < 1 makes it leave its holds early.
MINIMAL_GUIDE = '''
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String


class MinimalGuide(Fmi2Slave):
    author = "wcr tests"
    description = "a minimal guide: one vertical line, facing up, holds"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.X = self.Y = self.psi = self.v_x = self.v_y = 0.0
        self.v_cmd = self.psi_cmd = self.manoeuvre = 0.0
        self.waypoints = "0.3,0,1"
        self.v_max, self.k_x, self.hold_share = 0.08, 0.6, 1.0
        self.points, self.k, self.held = [], 0, 0.0
        for name in ("X", "Y", "psi", "v_x", "v_y"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("v_cmd", "psi_cmd", "manoeuvre"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        self.register_variable(String("waypoints", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for name in ("v_max", "k_x", "hold_share"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.points = [tuple(float(v) for v in w.split(",")) for w in self.waypoints.split(";") if w.strip()]

    def do_step(self, current_time, step_size):
        X, Y, hold = self.points[self.k]
        self.v_cmd = max(-self.v_max, min(self.v_max, self.k_x * (X - self.X)))
        # facing up, body x = (cos psi, -sin psi): a small heading to the right (psi > 0) moves -Y forwards
        self.psi_cmd = -math.copysign(1.0, self.v_cmd) * math.atan((Y - self.Y) / 0.15) * min(1.0, abs(self.v_cmd) / 0.02)
        if abs(X - self.X) < 0.002 or self.held > 0.0:
            self.held += step_size
            if self.held >= self.hold_share * hold - step_size / 4 and self.k + 1 < len(self.points):
                self.k, self.held = self.k + 1, 0.0
        return True
'''


@pytest.fixture(scope="module")
def minimal_guide(tmp_path_factory):
    return build_pythonfmu(tmp_path_factory.mktemp("minimal_guide"), "minimal_guide", MINIMAL_GUIDE)


def _folder_with(tmp_path, replacements: dict):
    """A folder of the mission's FMUs as ``wcr build --out DIR`` leaves it (copied, with its
    manifest, from the build folder) in which the user has copied FMUs of their own over ours
    (``replacements``: file name -> their FMU)."""
    import json
    import shutil
    from wcr.fmi.build import MANIFEST
    mission.write(tmp_path / "fresh.ssp")                     # the build folder's FMUs, current
    folder = tmp_path / "fmus"
    folder.mkdir(mode=0o755)
    manifest = json.loads((mission.BUILD_DIR / MANIFEST).read_text())
    (folder / MANIFEST).write_text(json.dumps({n: manifest[n] for n in mission.FMU_FILES.values()}))
    for name in mission.FMU_FILES.values():
        shutil.copyfile(replacements.get(name, mission.BUILD_DIR / name), folder / name)
    return folder


WAYPOINTS_UP_AND_DOWN = "0.3,0,4; 0.45,0,1; 0.2,0,1"


def test_a_guide_of_the_users_own_in_a_folder_of_fmus_runs_in_place_of_ours_and_is_judged_from_the_robot(
        tmp_path, minimal_guide):
    # docs/controllers.md: copy your FMU over ours in a `wcr build --out DIR` folder and run
    # `wcr cosim DIR --waypoints ... --check`. Before, wcr cosim rebuilt ours over the user's
    # file (it was not what wcr had built there) and ran ours.
    folder = _folder_with(tmp_path, {"WaypointGuide.fmu": minimal_guide})
    theirs = minimal_guide.read_bytes()
    out = tmp_path / "run.csv"
    done = subprocess.run([sys.executable, "-m", "wcr.cli", "cosim", str(folder), "--waypoints", WAYPOINTS_UP_AND_DOWN,
                           "--set", "robot.m=2.4", "--set", "robot.mu_r=0.4", "--stop-time", "35", "--step", "0.05",
                           "--check", "--output", str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "check: the mission was met" in done.stderr
    assert (folder / "WaypointGuide.fmu").read_bytes() == theirs          # never built over
    with zipfile.ZipFile(folder / mission.SSP_NAME) as z:                 # and it is what ran
        assert z.read("resources/WaypointGuide.fmu") == theirs
    rows = np.genfromtxt(out, delimiter=",", names=True, deletechars="")
    assert math.hypot(rows["robot.X"][-1] - 0.2, rows["robot.Y"][-1]) <= 0.005       # 0.1 mm measured
    assert np.all(rows["robot.psi"][1:] == rows["robot.psi"][1:])                     # (no NaN)
    # the same guide leaving its holds after a quarter of their time: the judge says so from the
    # pose alone (the robot comes within 5 mm about 1.5 s before the guide starts its hold); the
    # --set and --waypoints of the runs are written into no file
    written = (folder / mission.SSP_NAME).read_bytes()
    done = subprocess.run([sys.executable, "-m", "wcr.cli", "cosim", str(folder), "--waypoints", WAYPOINTS_UP_AND_DOWN,
                           "--set", "guide.hold_share=0.25", "--stop-time", "30", "--step", "0.05", "--check"],
                          capture_output=True, text=True, timeout=300)
    misses = [line for line in done.stderr.splitlines() if line.startswith("miss: ")]
    assert done.returncode == 1, done.stderr[-2000:]
    assert misses and misses[0].startswith("miss: waypoint 1 (0.3, 0) was not held 4 s within 5 mm"), misses
    assert (folder / mission.SSP_NAME).read_bytes() == written and (folder / "WaypointGuide.fmu").read_bytes() == theirs
    # an SSP there that wcr did not write as it is and that carries another guide (say one the
    # user wrote with ours): refused in one line, not replaced, not run
    (folder / mission.SSP_NAME).write_bytes((tmp_path / "fresh.ssp").read_bytes())
    done = subprocess.run([sys.executable, "-m", "wcr.cli", "cosim", str(folder), "--stop-time", "1"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and done.stderr.strip().splitlines()[-1] == (
        f"wcr cosim: error: {folder / mission.SSP_NAME} carries another WaypointGuide.fmu than "
        f"{folder / 'WaypointGuide.fmu'}, and wcr did not write it as it is: remove it (wcr cosim {folder} then "
        "writes it from the folder's FMUs) or run it by name"), done.stderr
    assert (folder / mission.SSP_NAME).read_bytes() == (tmp_path / "fresh.ssp").read_bytes()


def test_a_users_guide_in_a_mission_written_from_python_meets_it_in_both_masters(tmp_path, minimal_guide):
    # mission.write_mission with build_dir the user's folder: the mission (waypoints, a 2.4 kg
    # robot with mu_r = 0.4) bound in the SSP for masters without --set; ours and libcosim agree.
    folder = _folder_with(tmp_path, {"WaypointGuide.fmu": minimal_guide})
    ssp = mission.write_mission(tmp_path / "mine.ssp", WAYPOINTS_UP_AND_DOWN, stop_time=35.0, step=0.05,
                                robot={"m": 2.4, "mu_r": 0.4}, build_dir=folder)
    result = master.simulate(ssp, 35.0, 0.05, "jacobi", record=list(mission.REQUIRED_SIGNALS))
    assert mission.judge(result, ssp) == []
    assert mission.mission_of(ssp)["F_a_bounds"] == (58.86, 235.44)      # the 2.4 kg robot's (holding criterion)
    libcosim = pytest.importorskip("libcosimpy.CosimExecution", reason="OSP libcosim (pip install libcosimpy) is not installed")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    ex = libcosim.CosimExecution.from_ssp_file(str(ssp), step_size=int(0.05 * 1e9))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    robot = ex.slave_index_from_instance_name("robot")
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(robot)}
    assert ex.simulate_until(int(35.0 * 1e9)), "libcosim stopped early"
    X, Y = observer.last_real_values(robot, [refs["X"], refs["Y"]])
    # 0.0000 mm measured between the two Jacobi masters; the limit is issue 23's 5 mm
    assert math.hypot(X - result["robot.X"][-1], Y - result["robot.Y"][-1]) <= 0.005


def test_a_replacement_that_lacks_what_the_contract_needs_is_refused_in_one_line_naming_it(tmp_path, minimal_guide):
    # a motion controller without u_r4, a guide that takes its waypoints under another name
    for sub in ("m", "g", "h"):
        (tmp_path / sub).mkdir()
    no_u4 = build_pythonfmu(tmp_path / "m", "no_u4", MINIMAL_MOTION.replace('range(1, 5)', 'range(1, 4)')
                            .replace("self.u_r1, self.u_r2, self.u_r3, self.u_r4 = left, right, left, right",
                                     "self.u_r1, self.u_r2, self.u_r3 = left, right, left"))
    folder = _folder_with(tmp_path, {"MotionController.fmu": no_u4})
    done = subprocess.run([sys.executable, "-m", "wcr.cli", "cosim", str(folder), "--stop-time", "1"],
                          capture_output=True, text=True, timeout=300)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) <= 2 and "Traceback" not in done.stderr, done.stderr
    assert lines[-1].endswith("(your own motion) has no output 'u_r4', which the mission connects to robot.u_r4 "
                              "(what a replacement must provide: docs/controllers.md)"), lines
    assert not (folder / mission.SSP_NAME).exists()
    blind = build_pythonfmu(tmp_path / "g", "blind", MINIMAL_GUIDE.replace("waypoints", "route"))
    with pytest.raises(ValueError, match=r"\(your own guide\) has no parameter 'waypoints'"):
        mission.write_mission(tmp_path / "x.ssp", "0.3,0,1", build_dir=_folder_with(tmp_path / "h", {"WaypointGuide.fmu": blind}))


def test_an_fmu_of_ours_the_user_edited_in_a_folder_of_fmus_is_run_as_theirs_never_built_over(tmp_path):
    # red team 12: the motion controller with its modelDescription.xml edited (another start of
    # k_v there; here a comment), in a `wcr build --out DIR` folder: wcr cosim DIR rebuilt ours over it (it carried our code)
    # and reported the mission met with FMUs the user had not given
    with zipfile.ZipFile(mission.BUILD_DIR / "MotionController.fmu") as src:
        infos = [(info, src.read(info.filename)) for info in src.infolist()]
    edited = tmp_path / "edited.fmu"
    with zipfile.ZipFile(edited, "w", zipfile.ZIP_DEFLATED) as out:
        for info, data in infos:
            if info.filename == "modelDescription.xml":
                data = data.replace(b"<ModelVariables>", b"<!-- the user's edit --><ModelVariables>", 1)
                assert b"the user's edit" in data
            out.writestr(info, data)
    folder = _folder_with(tmp_path, {"MotionController.fmu": edited})
    theirs = edited.read_bytes()
    done = subprocess.run([sys.executable, "-m", "wcr.cli", "cosim", str(folder), "--waypoints", "0.3,0,1",
                           "--stop-time", "0.5", "--step", "0.05"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (folder / "MotionController.fmu").read_bytes() == theirs                  # never built over
    with zipfile.ZipFile(folder / mission.SSP_NAME) as z:                            # and it is what ran
        assert z.read("resources/MotionController.fmu") == theirs
