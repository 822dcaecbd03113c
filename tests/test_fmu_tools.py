"""The FMU in other tools as users run them: the fmpy command line and OSP libcosim."""
import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wcr.physics.cases import CASES
from wcr.fmi import runner as fmu_simulation
from wcr.solver import simulation

from fmu_helpers import robot_fmu

ROOT = Path(__file__).resolve().parent.parent
CASE1_CSV = ROOT / "examples" / "case1_input.csv"


def read(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_the_shipped_case1_input_csv_is_the_case_table(tmp_path):
    fmu_simulation.write_input_csv(CASES[1], tmp_path / "case1.csv")
    assert (tmp_path / "case1.csv").read_text() == CASE1_CSV.read_text()


@pytest.mark.parametrize("case,extra", [(1, []), (2, ["--start-values", "psi_start", "1.5707963"])])
def test_fmpy_command_line_runs_the_paper_case_from_the_shipped_input(tmp_path, case, extra):
    out = tmp_path / "result.csv"
    cmd = [sys.executable, "-m", "fmpy.cli", "simulate", str(robot_fmu()), "--input-file", str(CASE1_CSV),
           "--output-interval", "0.01", "--output-file", str(out), *extra]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    header, data = read(out)
    core = simulation.simulate_case(CASES[case], 0.01)
    assert data[-1, 0] == pytest.approx(20.0)
    # psi_start 1.5707963 is pi/2 to 8 digits, so Case 2 agrees to about that precision.
    tol = 1e-9 if case == 1 else 1e-6
    for name in ("X", "Y", "psi", "F_N1"):
        assert abs(data[-1, header.index(name)] - simulation.column(core, name)[-1]) < tol, name


def test_libcosim_runs_the_same_fmu_with_the_same_results_as_fmpy():
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    step = 0.01
    execution = CosimExecution.from_step_size(step_size=int(step * 1e9))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(robot_fmu()), instance_name="robot"))
    variables = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    for name, value in zip(("u_r1", "u_r2", "u_r3", "u_r4"), CASES[3].inputs_at(0.0)):
        assert execution.real_initial_value(index, variables[name], value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    assert execution.simulate_until(target_time=int(5.0 * 1e9))
    names = ["X", "Y", "psi", "F_N1", "s_x3"]
    cosim = observer.last_real_values(index, [variables[n] for n in names])
    case = CASES[3]
    fmpy_result = fmu_simulation.simulate_fmu(robot_fmu(), 5.0, step, input=fmu_simulation.case_input(case))
    for name, value in zip(names, cosim):
        assert value == pytest.approx(fmpy_result[name][-1], abs=1e-9), name
    assert math.hypot(cosim[0], cosim[1]) > 0.5         # it really moved


def test_two_project_fmus_run_one_after_the_other_in_one_process(tmp_path):
    # fmpy deletes each unpacked folder after a run; the second FMU must not find the first
    # one's (deleted) copy of wcr in sys.modules.
    from wcr.fmi.build import NULL_FMU, build
    null = build(NULL_FMU, tmp_path)
    a = fmu_simulation.simulate_fmu(null, 0.5, 0.1)
    b = fmu_simulation.simulate_fmu(robot_fmu(), 0.5, 0.1)
    assert a["X"][-1] == 0.0 and b["X"][-1] < 0
