"""The robot's range, not one robot (issue 23 item 3): the controllers' plant constants are written
from the robot's own values, the adhesion controller's thrust settings follow from the holding
criterion (wcr.control.holding), and a heavier robot on a slipperier wall holds from its first
step; a hold survives a 1 s, 50 N dip of the thrust (item 4)."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wcr import Integrator
from wcr.control.controllers import AdhesionController, MotionController
from wcr.control.holding import adhesion_settings, friction_thrust, normal_thrust, thrust_limits_of
from wcr.cosim import master, mission
from wcr.cosim.ssp import ComponentSpec, write_ssp
from wcr.physics.model import Model
from wcr.physics.parameters import Parameters


def test_the_friction_criterion_is_the_friction_ellipse_at_rest():
    # Hand-derived: facing up the longitudinal friction carries m g: F_a = m g / (mu_r S);
    # sideways the lateral: m g / (mu_s S); at 45 degrees the ellipse combines both.
    m, g, mu_r, mu_s, S = 1.75, 9.81, 0.5, 0.9, 0.45
    assert friction_thrust(m, g, mu_r, mu_s, S, psi=0.0) == pytest.approx(17.1675 / 0.225, rel=1e-12)   # 76.3 N
    assert friction_thrust(m, g, mu_r, mu_s, S, psi=math.pi / 2) == pytest.approx(17.1675 / 0.405, rel=1e-12)
    diagonal = friction_thrust(m, g, mu_r, mu_s, S, psi=math.pi / 4)
    assert diagonal == pytest.approx(17.1675 / S * math.sqrt(0.5 / 0.25 + 0.5 / 0.81), rel=1e-12)
    # no heading given: the least favourable one, here facing up or down
    worst = max(friction_thrust(m, g, mu_r, mu_s, S, psi=k * math.pi / 180) for k in range(360))
    assert friction_thrust(m, g, mu_r, mu_s, S) == pytest.approx(worst, rel=1e-9)


@pytest.mark.parametrize("m, mu_r", [(1.0, 0.9), (1.75, 0.5), (3.0, 0.3)])
def test_the_normal_force_criterion_keeps_the_margin_on_every_wheel_for_any_friction_that_holds_the_weight(m, mu_r):
    # The model's own load transfer (its constants: F_N = F_a share + alpha S_x + beta S_y,
    # Eqs. 1-4) with friction resultants (S_x, S_y) of magnitude m g in every direction: at
    # F_a = normal_thrust(margin) no wheel carries less than the margin, and the bound is tight
    # within a quarter of a wheel's share.
    p = Parameters(m=m, mu_r=mu_r)
    k = Model(p).constants
    margin = 5.0
    F_a = normal_thrust(p.m, p.g, p.H, p.l_f, p.l_r, p.b, margin)
    weight, least = p.m * p.g, math.inf
    for j in range(720):
        S_x, S_y = weight * math.cos(j * math.pi / 360), weight * math.sin(j * math.pi / 360)
        least = min(least, min(F_a * k[14 + i] + k[18 + i] * S_x + k[22 + i] * S_y for i in range(4)))
    assert margin - 1e-9 <= least <= margin + 0.25 * F_a / 4


def test_the_thrust_settings_follow_the_robot_not_the_paper_robots_numbers():
    paper, heavy = adhesion_settings(Parameters()), adhesion_settings(Parameters(m=2.5, mu_r=0.35))
    # F_a_start holds the weight at S_ref from the first step: m g / (min(mu_r, mu_s) S_ref)
    assert heavy["F_a_start"] == pytest.approx(2.5 * 9.81 / (0.35 * 0.45), abs=0.01)          # 155.7 N
    # F_a_min: friction just holds it (S = 1); F_a_max: it holds at S_manoeuvre = 0.25
    assert heavy["F_a_min"] == pytest.approx(2.5 * 9.81 / 0.35, abs=0.01)                    # 70.1 N
    assert heavy["F_a_max"] == pytest.approx(2.5 * 9.81 / (0.35 * 0.25), abs=0.01)           # 280.3 N
    # the paper robot's start value also survives the 50 N reserve at S_after = 0.8
    assert paper["F_a_start"] == pytest.approx(1.75 * 9.81 / (0.5 * 0.8) + 50.0, abs=0.01)   # 92.9 N
    for p in (Parameters(m=m, mu_r=mu) for m in (1.0, 2.0, 3.0) for mu in (0.3, 0.6, 0.9)):
        s = thrust_limits_of(p)
        assert s["F_a_min"] <= s["F_a_start"] <= s["F_a_max"] and 4 * s["margin"] < s["F_a_max"]
        assert p.m * p.g <= min(p.mu_r, p.mu_s) * s["F_a_min"] * (1 + 1e-12)      # holds at S <= 1


def test_holding_facing_up_the_adhesion_controller_keeps_the_reserve_hand_derived():
    # The reserve law F_a = F_a max(S_f) / S_after + reserve at rest facing up, where the wheels'
    # friction carries m g = F_a S mu_r: F_a = m g / (mu_r S_after) + reserve = 42.9 + 50 = 92.9 N
    # (the load transfer makes the wheels' uses differ by a few per cent).
    it = Integrator(Model(), [0.0] * 10)
    ad, mc = AdhesionController(), MotionController()
    e = it.model.evaluate(it.x, (0, 0, 0, 0, ad.F_a))
    for k in range(1500):
        x = it.x
        u = mc.step(0.01, 0.0, 0.0, x[3], x[2], x[5])
        F_a = ad.step(0.01, e.F_N, e.S_f)
        it.advance((k + 1) * 0.01, (*u, F_a))
        e = it.evaluate()
    assert F_a == pytest.approx(1.75 * 9.81 / (0.5 * ad.S_after) + ad.reserve, rel=0.03)
    assert F_a * max(e.S_f) / (F_a - ad.reserve) <= ad.S_after + 0.01     # a 50 N loss: S_f stays 0.8


def _values(ssp):
    return mission.parameter_values(ssp)


def test_the_controllers_plant_constants_are_written_from_the_robots_one_value(tmp_path):
    ssp = mission.write(tmp_path / "heavy.ssp", parameters={"robot.m": 2.5, "robot.r": 0.04, "robot.mu_r": 0.35})
    values = _values(ssp)
    for copy, source in mission.PLANT_CONSTANTS.items():
        assert values[copy] == values[source], copy
    assert values["motion.mass"] == 2.5 and values["motion.r"] == 0.04
    expected = adhesion_settings(Parameters(m=2.5, r=0.04, mu_r=0.35))
    assert {k: values[f"adhesion.{k}"] for k in expected} == pytest.approx(expected)
    # a controller value given explicitly is kept as given
    kept = _values(mission.write(tmp_path / "kept.ssp", parameters={"robot.m": 2.5, "adhesion.F_a_max": 300.0}))
    assert kept["adhesion.F_a_max"] == 300.0 and kept["motion.mass"] == 2.5


def test_overrides_of_the_robot_carry_the_controller_values_that_follow_it_in_an_ssp(tmp_path):
    # What `wcr cosim --set robot.m=2.5` needs: in a mission written here the controllers'
    # copies and the thrust settings follow; a value the SSP sets otherwise is kept.
    ssp = mission.write(tmp_path / "paper.ssp")
    follows = mission.follow_robot_in(ssp, {"robot.m": "2.5"})
    assert follows["robot.m"] == "2.5" and follows["motion.mass"] == 2.5
    assert follows["adhesion.F_a_start"] == adhesion_settings(Parameters(m=2.5))["F_a_start"]
    assert "motion.r" not in follows                                   # unchanged: r was not set
    custom = mission.write(tmp_path / "custom.ssp", parameters={"adhesion.F_a_max": 300.0})
    follows = mission.follow_robot_in(custom, {"robot.m": 2.5})
    assert "adhesion.F_a_max" not in follows and follows["adhesion.F_a_min"] == adhesion_settings(Parameters(m=2.5))["F_a_min"]


def test_the_motion_controller_follows_the_robots_mass_and_wheel_radius_in_a_run(tmp_path):
    # The first torque the robot receives (Jacobi: the motion controller's initial output, at
    # rest facing up with v_cmd = 0) is the gravity feed-forward r m g / 4 with the ROBOT's r, m.
    for m, r in ((1.75, 0.035), (2.5, 0.04)):
        ssp = mission.write(tmp_path / f"m{m}.ssp", parameters={"robot.m": m, "robot.r": r})
        result = master.simulate(ssp, 0.1, 0.05, "jacobi", record=list(mission.REQUIRED_SIGNALS))
        assert result["robot.u_r1"][1] == pytest.approx(r * m * 9.81 / 4, rel=1e-12)


def test_a_25_kg_robot_on_a_slippery_wall_holds_from_its_first_step_and_turns_its_first_corner_at_50_ms(tmp_path):
    # Issue 23: with F_a_start = 51.5 N it slid 10-18 cm in its first 0.4 s and its first
    # corner was 3.5 cm off at 50 ms. Now the start thrust holds it at S_ref.
    ssp = mission.write(tmp_path / "heavy.ssp", parameters={"robot.m": 2.5, "robot.mu_r": 0.35})
    result = master.simulate(ssp, 16.0, 0.05, "jacobi", record=list(mission.REQUIRED_SIGNALS))
    first = result[result["time"] <= 0.4 + 1e-9]
    assert first["robot.X"].min() > -0.002 and abs(first["robot.Y"]).max() < 0.002   # m: no slide down
    n = mission.measure(result, "1.0,0.0,0; 1.0,-1.0,0", (0.0, 0.0))
    assert n["path"] <= mission.PATH_BAND, n                                    # round the first corner
    assert n["reached"][1] is not None


THRUST_DIP = '''
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class ThrustDip(Fmi2Slave):
    """Passes the thrust on to the robot, less `depth` N for `duration` s from `delay` s after
    the guide first reports holding."""
    author = "wcr tests"
    description = "a dip of the thrust during a hold"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.F_a_in, self.holding, self.F_a_out, self.t_dip = 50.0, False, 50.0, -1.0
        self.depth, self.duration, self.delay = 50.0, 1.0, 0.5
        self.register_variable(Real("F_a_in", causality=Fmi2Causality.input))
        self.register_variable(Boolean("holding", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("F_a_out", causality=Fmi2Causality.output))
        self.register_variable(Real("t_dip", causality=Fmi2Causality.output))
        for name in ("depth", "duration", "delay"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.F_a_out = self.F_a_in

    def do_step(self, current_time, step_size):
        if self.holding and self.t_dip < 0:
            self.t_dip = current_time + self.delay
        dipping = 0 <= self.t_dip <= current_time + 1e-9 < self.t_dip + self.duration
        self.F_a_out = self.F_a_in - (self.depth if dipping else 0.0)
        return True
'''


def build_pythonfmu(tmp_path, name, source):
    """A pythonfmu FMU of the test's own, built into tmp_path in a child process."""
    script = tmp_path / f"{name}.py"
    script.write_text(source)
    done = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(tmp_path)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    return next(tmp_path.glob("*.fmu"))


@pytest.fixture(scope="module")
def thrust_dip(tmp_path_factory):
    return build_pythonfmu(tmp_path_factory.mktemp("dip"), "thrust_dip", THRUST_DIP)


@pytest.mark.parametrize("robot", [{}, {"robot.m": 2.5, "robot.mu_r": 0.35}], ids=["paper robot", "2.5 kg, mu_r 0.35"])
def test_a_hold_rejects_a_1_s_50_N_dip_of_the_thrust_within_5_mm(tmp_path, thrust_dip, robot):
    # A disturbance FMU of the test's own between the adhesion controller and the robot takes
    # 50 N off the thrust for 1 s, 0.5 s into the hold at the end of a 0.3 m climb. Before the
    # thrust reserve (F_a 79 N at the hold) the paper robot moved 16 mm; measured now 2.0 mm.
    waypoints = "0.3,0,5"
    components = mission.components(mission.BUILD_DIR, waypoints, robot)
    components.insert(3, ComponentSpec("dip", thrust_dip, {"depth": 50.0, "duration": 1.0, "delay": 0.5}))
    connections = [c for c in mission.CONNECTIONS if c != ("adhesion", "F_a", "robot", "F_a")]
    connections += [("adhesion", "F_a", "dip", "F_a_in"), ("dip", "F_a_out", "robot", "F_a"),
                    ("guide", "holding", "dip", "holding")]
    ssp = write_ssp(tmp_path / "dip.ssp", "dip", components, connections, 12.0, 0.01)
    result = master.simulate(ssp, 12.0, 0.01, "jacobi", record=list(mission.REQUIRED_SIGNALS) + ["dip.t_dip", "adhesion.F_a"])
    t, start = result["time"], result["dip.t_dip"][-1]
    assert 3.0 < start < 10.0                                               # the dip happened in the hold
    dipped = (t > start + 0.02) & (t < start + 1.0)        # the robot gets the dip two steps later
    assert (result["adhesion.F_a"][dipped] - result["robot.F_a"][dipped]).min() >= 44.0   # N
    window = (t >= start) & (t <= start + 3.0)
    i0 = np.searchsorted(t, start)
    moved = np.hypot(result["robot.X"][window] - result["robot.X"][i0], result["robot.Y"][window] - result["robot.Y"][i0])
    assert moved.max() <= 0.005                                             # m
    assert np.hypot(result["robot.X"][window] - 0.3, result["robot.Y"][window]).max() <= mission.HOLD_RADIUS


def test_the_documented_thrust_settings_are_the_criterions():
    # docs/controllers.md's table of the holding criterion's settings for three robots
    text = (Path(__file__).resolve().parent.parent / "docs" / "controllers.md").read_text()
    rows = {name: line for line in text.splitlines() for name in ("F_a_min", "F_a_start", "F_a_max", "rate")
            if line.startswith(f"| `{name}` |")}
    for m, mu_r in ((1.75, 0.5), (2.5, 0.35), (3.0, 0.3)):
        settings = adhesion_settings(Parameters(m=m, mu_r=mu_r))
        for name, line in rows.items():
            unit = "N/s" if name == "rate" else "N"
            assert f"{settings[name]:g} {unit}" in line, (m, mu_r, name, settings[name], line)
