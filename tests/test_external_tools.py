"""Our FMUs and SSPs in FMI tools nobody here wrote, built from source outside the repository
(docs/interop.md): the FMU Compliance Checker 2.0.4 (FMI Library 2.0.3), the Reference-FMUs'
fmusim and OMSimulator. Each runs in a child process with a clean environment (PATH only) and
its exit status is checked; each test skips, saying why, where its tool is not installed
(tests/tools.py finds them). Results are compared with fmpy's (the FMUs) or the project's master
(the SSPs)."""

import numpy as np
import pytest

from wcr.physics.cases import CASES

import host_runs
import tools
from fmu_helpers import robot_fmu


def needs(name):
    return pytest.mark.skipif(tools.find_tool(name) is None, reason=tools.why_missing(name))


@pytest.fixture(scope="module")
def case1_by_fmpy():
    """fmpy's Case 1 at 10 ms (X, Y, psi, F_N1 after every step), the reference of both tools."""
    return host_runs.fmpy_reference(robot_fmu(), 1, 0.01, 20.0)


def _controller_fmus():
    from wcr.fmi.build import ensure_all
    fmu = robot_fmu()
    ensure_all(fmu.parent)
    return {n: fmu.parent / f"{n}.fmu" for n in ("MotionController", "WaypointGuide", "AdhesionController")}


# --- FMU Compliance Checker ------------------------------------------------------------------------

@needs("fmuCheck")
def test_the_compliance_checker_finds_no_error_in_the_robot_and_simulates_case1_as_fmpy(tmp_path, case1_by_fmpy):
    # Its checks of the model description and of every call, then its co-simulation of Case 1 at
    # 10 ms. It interpolates the input table at its own times, which it accumulates (t_750 =
    # 7.4999999999998845, not 7.5): the table switches between t - h/2 and t - h/4 so that it
    # applies fmpy's inputs at every step (tools.write_input_csv). Measured: 3.9e-14.
    inputs = tools.write_input_csv(CASES[1], tmp_path / "case1_input.csv", step=0.01)
    run = tools.run_fmucheck(robot_fmu(), tmp_path, stop=20.0, step=0.01, input_csv=inputs)
    assert run.clean(), run.log[-3000:]
    assert "Simulation finished successfully at time 20" in run.log
    reference = case1_by_fmpy
    assert len(run.result["time"]) == 2001
    assert run.result["time"][-1] == pytest.approx(20.0, abs=1e-12)
    result = np.column_stack([run.result[n][1:] for n in host_runs.OUTPUTS])
    assert np.max(np.abs(result - reference)) < 1e-9
    assert result[-1, 0] == pytest.approx(-1.443111914, abs=1e-9)          # X(20 s), Case 1


@needs("fmuCheck")
@pytest.mark.parametrize("name", ["MotionController", "WaypointGuide", "AdhesionController"])
def test_the_compliance_checker_finds_no_error_in_a_controller_fmu(tmp_path, name):
    # The default experiment's first second with the default parameters (the guide's waypoints a
    # String parameter), every output at every step.
    run = tools.run_fmucheck(_controller_fmus()[name], tmp_path, stop=1.0, step=0.01)
    assert run.clean(), run.log[-3000:]
    assert "Simulation finished successfully at time 1" in run.log
    assert len(run.result["time"]) == 101 and all(np.all(np.isfinite(v)) for v in run.result.values())


# --- Reference-FMUs' fmusim ----------------------------------------------------------------------

@needs("fmusim")
def test_fmusim_runs_the_robot_through_case1s_input_file_as_fmpy(tmp_path, case1_by_fmpy):
    # FMI 2.0 co-simulation with the input file users get (examples/case1_input.csv: two rows at
    # each switch, of which fmusim applies the later from the switch on, as fmpy does); its grid is
    # t_k = k h exactly. Measured: 5.3e-15.
    from wcr.fmi.build import PROJECT_DIR
    table = PROJECT_DIR / "examples" / "case1_input.csv"
    if not table.exists():
        table = tools.write_input_csv(CASES[1], tmp_path / "case1_input.csv")
    done, result = tools.run_fmusim(robot_fmu(), tmp_path, 20.0, 0.01, input_csv=table)
    assert done.returncode == 0 and result is not None, (done.stdout + done.stderr)[-3000:]
    assert done.stderr.strip() == ""                  # nothing logged at warning or error level
    assert len(result["time"]) == 2001 and result["time"][-1] == 20.0
    reference = case1_by_fmpy
    got = np.column_stack([result[n][1:] for n in host_runs.OUTPUTS])
    assert np.max(np.abs(got - reference)) < 1e-9
    assert got[-1, 0] == pytest.approx(-1.443111914, abs=1e-9)             # X(20 s), Case 1


# --- OMSimulator ---------------------------------------------------------------------------------

def _master(ssp, stop: float, record):
    from wcr.cosim import master
    reference = master.simulate(ssp, stop, 0.01, "jacobi", record=list(record))
    return np.column_stack([reference[s][1:] for s in record])


@needs("OMSimulator")
def test_omsimulator_runs_the_robot_alone_as_fmpy(tmp_path):
    # 5 s at 10 ms with the default inputs (no torque: the robot slides down), co-simulation.
    # OMSimulator hands its --tolerance (default 1e-4) to fmi2SetupExperiment, which the robot
    # takes for its solver's rtol unless rtol is set (then 1.7e-5 m from fmpy, which gives none):
    # 1e-6 is the robot's default. OMSimulator writes 12 significant digits.
    done, result = tools.run_omsimulator(robot_fmu(), tmp_path, 5.0, 0.01, extra=["--intervals=500", "--tolerance=1e-6"])
    assert done.returncode == 0 and result is not None, (done.stdout + done.stderr)[-3000:]
    got = tools.at_steps(result, [tools.column(result, "WallClimbingRobot", n) for n in host_runs.OUTPUTS], 0.01, 500)
    reference = host_runs.fmpy_reference(robot_fmu(), 1, 0.01, 5.0, with_inputs=False)
    assert not np.any(np.isnan(got))
    assert np.max(np.abs(got - reference)) < 1e-9
    assert got[-1, 0] < -0.01                          # it slid down


@needs("OMSimulator")
def test_omsimulator_runs_the_closed_loop_ssp_as_the_projects_jacobi_master(tmp_path):
    from wcr.cosim import mission
    ssp = mission.write(tmp_path / mission.SSP_NAME, build_dir=robot_fmu().parent)
    done, result = tools.run_omsimulator(ssp, tmp_path / "oms", 10.0, 0.01, extra=["--intervals=1000"])
    assert done.returncode == 0 and result is not None, (done.stdout + done.stderr)[-3000:]
    got = tools.at_steps(result, [tools.column(result, "robot", n) for n in ("X", "Y")], 0.01, 1000)
    reference = _master(ssp, 10.0, ["robot.X", "robot.Y"])
    assert not np.any(np.isnan(got))
    assert np.max(np.abs(got - reference)) < 1e-9
    assert got[-1, 0] > 0.9                            # it climbed towards the first waypoint


@needs("OMSimulator")
def test_omsimulator_runs_the_inspection_sweep_ssp_as_the_projects_jacobi_master(tmp_path):
    # The sweep's second waypoint (1.0, -0.3) is not the default path's (1.0, -1.0): by 30 s the
    # two paths are 4.6 mm apart (the project's master), and they part for good after.
    # OMSimulator does not apply ssv:String parameters (it logs 'Unknown ParameterBinding-type' and
    # runs on, exit 0); the SSP gives the waypoints also as Real arrays wp_X[k] (wp_count >= 1
    # selects them), which it applies.
    from wcr.cosim import mission
    ssp = mission.write(tmp_path / mission.SWEEP_NAME, build_dir=robot_fmu().parent, sweep=True)
    done, result = tools.run_omsimulator(ssp, tmp_path / "oms", 30.0, 0.01, extra=["--intervals=3000"])
    assert done.returncode == 0 and result is not None, (done.stdout + done.stderr)[-3000:]
    got = tools.at_steps(result, [tools.column(result, "robot", n) for n in ("X", "Y")], 0.01, 3000)
    reference = _master(ssp, 30.0, ["robot.X", "robot.Y"])
    assert not np.any(np.isnan(got))
    assert np.max(np.abs(got - reference)) < 1e-9
