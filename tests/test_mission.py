"""The missions in closed loop meet every number of issue 15 through the project's master, with
both algorithms, at 10 ms and 50 ms, and OSP libcosim ends where the project's master ends.

The 1 ms runs (ten times the cost) are left to ``python examples/closed_loop.py --all``."""
import importlib.util
import math
from pathlib import Path

import pytest

from wcr.cosim import master, mission

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def ssp():
    return mission.write()


@pytest.fixture(scope="module")
def runs(ssp):
    """The mission's numbers, per (step, algorithm), each run once."""
    cache = {}

    def get(step, algorithm):
        if (step, algorithm) not in cache:
            result = master.simulate(ssp, mission.STOP_TIME, step, algorithm, record=list(mission.RECORD))
            cache[step, algorithm] = (result, mission.measure(result))
        return cache[step, algorithm]
    return get


def _assert_every_number(n, holds=(2, 3), stop_time=mission.STOP_TIME):
    assert n["path"] <= 0.03, n                              # m from the waypoint polyline, always
    assert set(n["holds"]) == set(holds), n                  # each holding waypoint was held ...
    assert max(n["holds"].values()) <= 0.005, n              # ... within 5 mm
    assert n["end"] <= 0.005, n                              # m from the last waypoint
    assert max(n["torque_variation"]) <= 30.0, n             # N m per wheel over the mission
    assert n["F_N_min"] > 0, n                               # no wheel lifts off
    low, high = mission.ADHESION["F_a_min"], mission.ADHESION["F_a_max"]   # the holding criterion's
    assert low - 1e-9 <= n["F_a"][0] and n["F_a"][1] <= high + 1e-9, n
    assert n["S_f_max"] < 1.0 and n["done"] is not None and n["done"] <= stop_time, n


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("step", [0.01, 0.05])
def test_the_mission_meets_every_number(runs, step, algorithm):
    _, n = runs(step, algorithm)
    _assert_every_number(n)
    assert mission.check(n) == []


def test_the_robot_receives_the_controllers_commands_as_recorded(runs):
    # The CSV records the robot's inputs as it receives them: with Jacobi each is the
    # controller's output of the step before, and the torque pairs of a side are equal.
    result, _ = runs(0.01, "jacobi")
    assert (result["robot.u_r1"] == result["robot.u_r3"]).all()
    assert (result["robot.u_r2"] == result["robot.u_r4"]).all()
    # the first step's thrust (row 1: row 0 is before the master's first exchange) is the
    # adhesion controller's F_a_start, the holding criterion's: the weight held at S_after = 0.8
    # after a loss of the 50 N reserve, m g / (min(mu_r, mu_s) S_after) + 50 N (docs/controllers.md)
    assert result["robot.F_a"][1] == mission.ADHESION["F_a_start"] == pytest.approx(1.75 * 9.81 / (0.5 * 0.8) + 50.0, abs=0.01)


def test_holding_facing_up_or_down_the_torques_carry_gravity_and_the_damping_of_the_wheels_slip(runs):
    # At rest facing up or down (the guide holds so), Eq. 9 summed over the wheels:
    # sum u = r sum F_x + c_r sum omega_r, with sum F_x = m g cos(psi) and omega_r = s_x / r, where
    # the slip follows from the wheel's friction use, |s_x| = tan(pi S_f / 2) / k_s (Eq. 7 inverted;
    # no lateral slip facing up or down), its sign that of cos(psi).
    result, _ = runs(0.01, "jacobi")
    r, m, g, c_r, k_s = 0.035, 1.75, 9.81, 0.1, 90.0
    c = math.cos(result["robot.psi"][-1])
    assert abs(c) > 0.9999
    slips = [math.tan(math.pi * result[f"robot.S_f{i}"][-1] / 2) / k_s for i in range(1, 5)]
    total = sum(result[f"robot.u_r{i}"][-1] for i in range(1, 5))
    assert total == pytest.approx(math.copysign(r * m * g + c_r * sum(slips) / r, c), rel=0.01)


@pytest.fixture(scope="module")
def sweep():
    """The inspection sweep's SSP and the project's master's 10 ms Jacobi run of it."""
    ssp = mission.write(sweep=True)
    return ssp, master.simulate(ssp, mission.SWEEP_STOP_TIME, 0.01, "jacobi", record=list(mission.RECORD))


def test_the_inspection_sweep_meets_every_number(sweep):
    _, result = sweep
    n = mission.measure(result, mission.SWEEP_WAYPOINTS)
    _assert_every_number(n, holds=(5,), stop_time=mission.SWEEP_STOP_TIME)
    assert mission.check(n, mission.SWEEP_WAYPOINTS) == []


def _example():
    spec = importlib.util.spec_from_file_location("closed_loop_example", ROOT / "examples" / "closed_loop.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_libcosim_ends_within_5_mm_of_the_projects_master(ssp, runs):
    _, n = runs(0.01, "jacobi")
    X, Y = _example().run_libcosim(ssp, mission.STOP_TIME, 0.01)
    assert math.hypot(X - n["end_position"][0], Y - n["end_position"][1]) <= 0.005


def test_the_documented_numbers_are_those_the_example_measures(runs):
    # docs/cosimulation.md's table is written by examples/closed_loop.py --all --write-docs;
    # its 10 ms Jacobi row of the mission is recomputed here.
    example = _example()
    _, n = runs(0.01, "jacobi")
    text = example.DOC.read_text()
    table = text[text.index(example.BEGIN):text.index(example.END)]
    assert example.table_row("closed_loop", "wcr", "jacobi", 0.01, n) in table.splitlines()


def test_the_example_exits_non_zero_when_a_number_is_missed(tmp_path, monkeypatch):
    example = _example()
    monkeypatch.setattr(example.mission, "PATH_BAND", 1e-4)
    monkeypatch.setattr(example, "MISSIONS", {"closed_loop": example.MISSIONS["closed_loop"]})
    assert example.main(["--out", str(tmp_path), "--step", "0.05", "--no-libcosim"]) == 1
    assert (tmp_path / "closed_loop.png").stat().st_size > 20_000
    header = (tmp_path / "closed_loop.csv").read_text().splitlines()[0].split(",")
    assert {"time", "robot.X", "robot.Y", "robot.psi", "robot.F_a", "robot.F_N1", "robot.u_r4"} <= set(header)


FMPY_SSP = """
import fmpy.ssp.simulation as fs
from wcr.cosim import mission
stepped, original = [], fs.do_step
def do_step(component, time, step_size):
    stepped.append(component.name)
    try:
        original(component, time, step_size)
    except Exception:
        v = component.variables["message"]
        print("refused:", component.name, component.fmu.getString([v.valueReference])[0].decode())
        raise
fs.do_step = do_step
try:
    fs.simulate_ssp(str(mission.write()), stop_time=0.02, step_size=0.01)
except Exception as exc:
    print("stepped:", ",".join(stepped))
"""


def test_fmpy_simulate_ssp_reads_the_mission_and_stops_only_at_the_zero_thrust_it_feeds_first():
    # The SSD declares no String connectors, so fmpy's simulate_ssp (which reads every declared
    # output and knows no String) instantiates and steps all four FMUs. It feeds every input 0
    # before the first exchange (SSP 1.0 connectors carry no start value), and the robot refuses
    # F_a = 0 N: that first step is what keeps fmpy from running the mission (docs/cosimulation.md).
    import subprocess
    import sys
    done = subprocess.run([sys.executable, "-c", FMPY_SSP], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert "Unsupported type" not in done.stdout + done.stderr
    assert "stepped: guide,motion,adhesion,robot" in done.stdout, done.stdout + done.stderr[-2000:]
    # through the FMU's guard the setReal itself is refused (fmi2Error), else the doStep after it
    assert ("refused: robot setReal refused: F_a = 0 N: the adhesion force must be positive" in done.stdout or
            "refused: robot doStep at t = 0 s refused: F_a = 0 N: the adhesion force must be positive" in done.stdout)


@pytest.fixture(scope="module")
def fmpy_mission(ssp):
    from wcr.cosim import fmpy_ssp
    return fmpy_ssp.simulate(ssp, mission.STOP_TIME, 0.01, record=list(mission.RECORD))


def test_fmpy_simulate_ssp_with_the_workarounds_runs_the_mission_as_the_projects_jacobi_master(fmpy_mission, runs):
    # fmpy's own simulate_ssp, given the SSP's system parameter set, with the first exchange after
    # initialisation (wcr.stack_defects): the same algorithm as the master's Jacobi, so the
    # same path up to rounding (fmpy sums its communication times); 2 cm was the bound.
    result = fmpy_mission
    assert len(result) == 9000 and result["time"][0] == 0.01 and result["time"][-1] == pytest.approx(90.0, abs=1e-9)
    reference, _ = runs(0.01, "jacobi")
    # fmpy exchanges once after initialisation (in the order of the elements); the master repeats
    # SSP's initial exchange to a fixed point, so the adhesion controller starts from the friction
    # use it is fed then (its thrust reserve) and the paths differ by that start alone: measured
    # 1.7e-6 m at 0.5 s; the same first exchange gives 1e-16 m (the Boolean test below)
    assert _example().fmpy_distance(result, reference) < 1e-5
    assert mission.check(mission.measure(result)) == []


def test_the_documented_fmpy_numbers_are_those_the_example_measures(fmpy_mission, runs):
    example = _example()
    row = example.fmpy_row("closed_loop", 0.01, fmpy_mission, runs(0.01, "jacobi")[0], runs(0.01, "gauss-seidel")[0])
    text = example.DOC.read_text()
    assert row in text[text.index(example.FMPY_BEGIN):text.index(example.FMPY_END)].splitlines()


def test_fmpy_simulate_ssp_applies_the_system_parameter_set_the_sweeps_waypoints(sweep):
    # The sweep's waypoints (a String parameter: not the guide's default) reach the guide only
    # through the parameter set; the robot then ends at the sweep's last waypoint (1.0, -0.6).
    from wcr.cosim import fmpy_ssp
    ssp, reference = sweep
    result = fmpy_ssp.simulate(ssp, mission.SWEEP_STOP_TIME, 0.01, record=list(mission.RECORD))
    assert _example().fmpy_distance(result, reference) < 1e-5          # measured 1.8e-6 m over 150 s
    n = mission.measure(result, mission.SWEEP_WAYPOINTS)
    assert mission.check(n, mission.SWEEP_WAYPOINTS) == []
    assert math.hypot(n["end_position"][0] - 1.0, n["end_position"][1] + 0.6) <= 0.005


FMPY_SSP_WITH_PARAMETERS = """
import sys
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import read_ssv
try:
    simulate_ssp(sys.argv[1], stop_time=0.02, step_size=0.01,
                 parameter_set=read_ssv(sys.argv[1], resource="resources/closed_loop.ssv"))
except Exception as exc:
    print("failed:", exc)
"""


def test_plain_fmpy_cannot_apply_the_parameter_sets_string_value(ssp):
    # fmpy's own parameter_set argument takes the SSP's .ssv, but its set_value knows no String
    # (the guide's waypoints): the defect wcr.stack_defects.fmpy_ssp_parameter_text works around.
    import subprocess
    import sys
    done = subprocess.run([sys.executable, "-c", FMPY_SSP_WITH_PARAMETERS, str(ssp)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert "failed: Unsupported type: String" in done.stdout, done.stdout + done.stderr[-2000:]


def test_fmpy_simulate_ssp_applies_a_boolean_false_of_the_parameter_set_as_false(tmp_path):
    # fmpy's set_value would set the text "false" as true (value != 0.0): the robot would run
    # with the paper's printed signs. With the workaround fmpy's run is the master's (measured:
    # 2.4e-14 m apart over 2 s; 2.7e-6 m with fmpy's own Boolean handling).
    import zipfile

    from wcr.cosim import fmpy_ssp
    from wcr.cosim.ssp import write_ssp
    components = mission.components()
    components[-1].parameters["paper_signs"] = False
    ssp = write_ssp(tmp_path / "closed_loop.ssp", "closed_loop", components, mission.CONNECTIONS, 2.0)
    assert b'<ssv:Boolean value="false"/>' in zipfile.ZipFile(ssp).read("resources/closed_loop.ssv")
    import reference_master
    result = fmpy_ssp.simulate(ssp, 2.0, 0.01, record=["robot.X", "robot.Y"])
    # the master's loop with fmpy's one exchange after initialisation (not SSP's fixed point)
    reference = reference_master.simulate(ssp, 2.0, 0.01, "jacobi", ["robot.X", "robot.Y"], initial_exchange=False)
    assert _example().fmpy_distance(result, reference) < 1e-9


def test_the_ssd_names_its_fixed_step_master_for_omsimulator_and_stays_valid_ssp_1_0(ssp):
    # OMSimulator cannot load an SSD whose system says nothing of its master ("[NewSystem]
    # internal error", issue 14); the annotation it writes itself is an SSP 1.0 Annotation, which
    # the schema (checked by fmpy's read_ssd) and the other masters (tests above) accept.
    import zipfile
    from xml.etree import ElementTree as ET
    from fmpy.ssp.ssd import read_ssd
    from wcr.cosim.ssp import NS
    read_ssd(str(ssp), validate=True)
    root = ET.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))
    system = root.find("ssd:System", NS)
    assert list(system)[-1].tag == f"{{{NS['ssd']}}}Annotations"        # the last element of the system
    master_ = system.find("ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
                          "oms:SimulationInformation/oms:FixedStepMaster", NS)
    assert master_ is not None and float(master_.get("stepSize")) == mission.STEP == 0.01
