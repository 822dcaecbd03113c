"""The FMU driven by fmpy reproduces the core, independently of the communication step."""
import numpy as np
import pytest

from wcr.physics.cases import CASES
from wcr.fmi import runner as fmu_simulation
from wcr.solver import simulation

from fmu_helpers import OpenSlave


@pytest.mark.parametrize("number", [1, 2, 3])
def test_paper_cases_through_the_fmu_equal_the_core_within_1e9(number):
    case = CASES[number]
    fmu = fmu_simulation.simulate_fmu_case(case, 0.01)
    core = simulation.simulate_case(case, 0.01)
    assert len(fmu) == len(core) == 2001
    for name in ("X", "Y", "psi", "v_x", "omega", "omega_r3", "s_x1", "s_y4", "F_N2", "F_x3", "F_y1", "a_x", "a_y"):
        assert np.abs(fmu[name] - simulation.column(core, name)).max() <= 1e-9, name


def test_results_do_not_depend_on_the_communication_step():
    fine = fmu_simulation.simulate_fmu_case(CASES[3], 0.001)
    coarse = fmu_simulation.simulate_fmu_case(CASES[3], 0.1)
    for name in ("X", "Y", "psi"):
        assert abs(fine[name][-1] - coarse[name][-1]) < 1e-5, name
        np.testing.assert_allclose(fine[name][::100], coarse[name], rtol=0, atol=1e-5)


def test_variable_step_sizes_are_accepted_and_agree():
    s = OpenSlave(start_values={"u_r1": 2.0, "u_r2": 0.5, "u_r3": 2.0, "u_r4": 0.5})
    try:
        for h in (0.001, 0.25, 0.013, 1.0, 0.736):
            s.step(h)
        x, y = s.get("X", "Y")
    finally:
        s.close()
    core = simulation.simulate(CASES[3].inputs_at, CASES[3].initial_state(), [0.0, 2.0])
    assert x == pytest.approx(simulation.column(core, "X")[-1], abs=1e-12)
    assert y == pytest.approx(simulation.column(core, "Y")[-1], abs=1e-12)


def test_tolerance_from_setup_experiment_replaces_the_default_but_not_an_explicit_rtol():
    a = OpenSlave(tolerance=1e-9)
    b = OpenSlave(tolerance=1e-9, start_values={"rtol": 1e-5})
    c = OpenSlave()
    try:
        assert a.get("rtol") == 1e-9
        assert b.get("rtol") == 1e-5
        assert c.get("rtol") == 1e-6
    finally:
        for s in (a, b, c):
            s.close()


def test_two_instances_with_different_parameters_stay_independent():
    light = OpenSlave(instance_name="light", start_values={"u_r1": 0.5, "u_r2": 0.5, "u_r3": 0.5, "u_r4": 0.5})
    heavy = OpenSlave(instance_name="heavy", start_values={"u_r1": 0.5, "u_r2": 0.5, "u_r3": 0.5, "u_r4": 0.5,
                                                           "m": 2.5})
    try:
        for _ in range(100):                  # interleaved steps
            light.step(0.02)
            heavy.step(0.02)
        x_light, x_heavy = light.get("X"), heavy.get("X")
    finally:
        light.close()
        heavy.close()
    alone = simulation.simulate(CASES[1].inputs_at, CASES[1].initial_state(), [0.0, 2.0])
    assert x_light == pytest.approx(simulation.column(alone, "X")[-1], abs=1e-12)
    assert x_heavy < x_light - 0.05            # the heavier robot climbs more slowly


def test_a_restored_fmu_state_reproduces_the_continuation_exactly():
    s = OpenSlave(start_values={"u_r1": 2.0, "u_r2": 0.5, "u_r3": 2.0, "u_r4": 0.5})

    def continuation(t_saved):
        s.time = t_saved
        out = []
        for _ in range(30):
            s.step(0.05)
            out.append(s.get("X", "Y", "psi", "F_N1"))
        return out

    try:
        for _ in range(50):
            s.step(0.02)
        state = s.fmu.getFMUstate()
        serialized = s.fmu.serializeFMUstate(state)
        t_saved = s.time
        first = continuation(t_saved)
        s.fmu.setFMUstate(state)
        assert continuation(t_saved) == first
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(serialized))
        assert continuation(t_saved) == first
        s.fmu.freeFMUstate(state)
    finally:
        s.close()


_AHEAD_RUN = r'''
import json, sys
import numpy as np, fmpy
from wcr.fmi.runner import case_input, ensure_robot_fmu
from wcr.physics.cases import CASES
path = str(ensure_robot_fmu())
fmpy.simulate_fmu(path, stop_time=0.1, output_interval=0.1)          # loads the FMU's copy of wcr
def private(suffix):
    return next(m for n, m in sys.modules.items() if n.endswith(suffix) and "wallclimbingrobot" in n)
slaves, solvers = private("fmi.robot_slave"), private("solver.solvers")
entries = [0]
do_step = slaves.RobotSlave.do_step
def counted(self, *args):
    entries[0] += 1
    return do_step(self, *args)
slaves.RobotSlave.do_step = counted
def saved_and_restored():
    """A C master's loop at 10 ms, inputs held, reading X and psi at each step: its FMU state
    saved at 1.5 s (inside the steps taken ahead), stepped on to 3 s, restored and stepped to 4 s."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="saved")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr[n] for n in ("u_r1", "u_r2", "u_r3", "u_r4", "F_a")], list(CASES[3].inputs_at(0.0)[:5]))
    rows, state = [], None
    for k in list(range(400)) + list(range(150, 400)):
        if k == 150 and state is not None and len(rows) > 300:
            fmu.setFMUstate(state)
        fmu.doStep(k * 0.01, (k + 1) * 0.01 - k * 0.01)      # fmpy's arithmetic: counted steps
        rows += fmu.getReal([vr["X"], vr["psi"]])
        if k == 149 and state is None:
            state = fmu.getFMUstate()
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()
    return np.array(rows).view(np.uint64).tolist()


out = {}
for ahead in (solvers.AHEAD_STEPS, 0):
    solvers.AHEAD_STEPS = ahead
    entries[0] = 0
    runs = []
    for number, h in ((3, 0.01), (1, 0.1), (2, 0.001)):
        case = CASES[number]
        r = fmpy.simulate_fmu(path, stop_time=case.stop_time, output_interval=h, input=case_input(case),
                              start_values={"psi_start": case.psi0})
        runs.append(np.concatenate([r[k].view(np.uint64) for k in r.dtype.names]).tolist())
    out[str(ahead)] = {"entries": entries[0], "bits": runs + [saved_and_restored()]}
print(json.dumps(out))
'''


def test_the_steps_the_robot_fmu_takes_ahead_change_no_bit_of_an_fmpy_run():
    # The robot FMU takes the solver's next steps ahead while its inputs stay held, so that its C
    # guard answers more of the master's steps and reads (robot_slave.do_step, look_ahead). fmpy
    # runs of the paper's cases at 10, 100 and 1 ms, and a master that saves the FMU's state inside
    # the steps taken ahead and restores it later, in a child process: every value is the run's
    # without it (AHEAD_STEPS = 0 in the FMU's copy of wcr) to the bit, with far fewer steps
    # reaching the slave's Python.
    import json
    import subprocess
    import sys
    done = subprocess.run([sys.executable, "-c", _AHEAD_RUN], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    without = out.pop("0")
    ahead = next(iter(out.values()))
    assert ahead["bits"] == without["bits"] and len(ahead["bits"]) == 4
    assert ahead["entries"] < 0.6 * without["entries"], (ahead["entries"], without["entries"])
