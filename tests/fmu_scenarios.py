"""Error scenarios run in a child process each, so that a crash of the host would show as an exit
code (python tests/fmu_scenarios.py NAME prints one JSON line with what was observed)."""
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fmpy.fmi1 import FMICallException  # noqa: E402

from fmu_helpers import OpenSlave, guarded, robot_fmu  # noqa: E402

#: The FMU's binary is the FMI 2.0 guard: a refusal outside doStep is returned at that call
#: (fmi2Error) and nothing is kept for the next doStep (docs/reliability.md).
GUARDED = guarded(robot_fmu())

CLIMB = {"u_r1": 0.5, "u_r2": 0.5, "u_r3": 0.5, "u_r4": 0.5}


def refused(call):
    try:
        call()
    except FMICallException as exc:
        return {"refused": True, "status": int(exc.status)}
    return {"refused": False}


def invalid_parameter():
    s = OpenSlave(start_values={"m": -1.0}, initialize=False)
    out = {"exit_init": refused(s.fmu.exitInitializationMode), "message_at_init": s.message()}
    out["step"] = refused(lambda: s.fmu.doStep(0.0, 0.1))
    out["message"] = s.message()
    s.close()
    return out


def _stepping_then(bad):
    s = OpenSlave(start_values=CLIMB)
    for _ in range(10):
        s.step(0.1)
    before = s.get("X", "F_N1", "v_x")
    t_before = s.time
    at_set = refused(lambda: bad(s))          # through the guard: refused here, the value ignored
    at_set["message"] = s.message()
    out = refused(lambda: s.fmu.doStep(s.time, 0.1))
    out["at_set"] = at_set
    out["message"] = s.message()
    out["outputs_kept"] = s.get("X", "F_N1", "v_x") == before
    out["t_before"] = t_before
    return s, out


def nan_adhesion():
    s, out = _stepping_then(lambda s: s.set("F_a", math.nan))
    # The master fixes the input and goes on from the same time: the FMU continues.
    s.set("F_a", 51.5)
    s.fmu.doStep(s.time + (0.1 if not out["refused"] else 0.0), 0.1)
    out["continues"] = s.get("X") > 0
    return out


def negative_adhesion():
    return _stepping_then(lambda s: s.set("F_a", -3.0))[1]


def infinite_torque():
    return _stepping_then(lambda s: s.set("u_r2", math.inf))[1]


def lift_off():
    s = OpenSlave(start_values={"H": 0.5, "u_r1": 2.0, "u_r2": 2.0, "u_r3": 2.0, "u_r4": 2.0})
    out = refused(lambda: s.fmu.doStep(0.0, 0.01))
    out["message"] = s.message()
    out["X"] = s.get("X")
    return out


def paper_divergence():
    s = OpenSlave(start_values={"paper_signs": True, "u_r1": 2.0, "u_r2": 0.5, "u_r3": 2.0, "u_r4": 0.5})
    out = {"refused": False}
    while s.time < 20 and not out["refused"]:
        out = refused(lambda: s.fmu.doStep(s.time, 0.01))
        if not out["refused"]:
            s.time += 0.01
    out["message"] = s.message()
    out["finite"] = all(math.isfinite(v) for v in s.get("X", "Y", "v_y", "F_N1"))
    out["t"] = s.time
    return out


def bad_step_sizes():
    s = OpenSlave(start_values=CLIMB)
    s.step(0.1)
    out = {"negative": refused(lambda: s.fmu.doStep(s.time, -0.1)), "negative_message": s.message()}
    out["nan"] = refused(lambda: s.fmu.doStep(s.time, math.nan))
    out["out_of_order"] = refused(lambda: s.fmu.doStep(5.0, 0.1))
    out["out_of_order_message"] = s.message()
    return out


def unknown_value_reference():
    s = OpenSlave()
    got = []
    out = {"get": refused(lambda: got.append(s.fmu.getReal([s.vr["X"], 9999])))}
    out.update({"values": [repr(v) for v in got[0]] if got else None, "message": s.message(),
                "step": refused(lambda: s.fmu.doStep(0.0, 0.1))})
    out["then"] = refused(lambda: s.fmu.doStep(0.1 if not out["step"]["refused"] else 0.0, 0.1))
    s.close()
    return out


def fixed_parameter_after_initialisation():
    s = OpenSlave()
    at_set = refused(lambda: s.set("m", 3.0))
    out = {"at_set": at_set, "message": s.message(), "m": s.get("m"),
           "step": refused(lambda: s.fmu.doStep(0.0, 0.1))}
    s.close()
    return out


def many_refusals_then_free():
    # every kind of refusal on many instances, each freed: the host must survive its clean-up
    # (12 instances, 4 of them with a refused mass; 30 took 20-30 s of the suite)
    for k in range(12):
        s = OpenSlave(start_values={"m": -1.0} if k % 3 == 0 else {"H": 0.5, "u_r1": 2.0, "u_r2": 2.0},
                      instance_name=f"robot{k}", initialize=False)
        refused(s.fmu.exitInitializationMode)
        refused(lambda: s.fmu.doStep(0.0, 0.1))
        refused(lambda: s.fmu.getReal([12345]))
        s.close()
    import gc
    gc.collect()
    return {"survived": True}


def restore_after_refusal():
    s = OpenSlave(start_values=CLIMB)
    for _ in range(10):
        s.step(0.1)
    state = s.fmu.getFMUstate()
    t_saved = s.time
    s.step(0.1)
    reference = s.get("X")
    refused(lambda: s.set("F_a", math.nan))
    refused(lambda: s.fmu.doStep(s.time, 0.1))
    s.fmu.setFMUstate(state)
    s.time = t_saved
    s.set("F_a", 51.5)
    s.step(0.1)
    out = {"same_after_restore": s.get("X") == reference}
    fresh = OpenSlave(start_values=CLIMB, instance_name="fresh")
    for _ in range(11):
        fresh.step(0.1)
    out["fresh_instance_agrees"] = fresh.get("X") == reference
    fresh.close()
    s.close()
    return out




def _rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2 ** 20


def long_run():
    """Simulated time (s) from argv[2]: 10 ms steps, torques from a controller-like periodic law."""
    duration = float(sys.argv[2])
    s = OpenSlave(start_values={"psi_start": 0.3})
    steps = int(round(duration / 0.01))
    rss = []
    finite = True
    for k in range(steps):
        t = k * 0.01
        # a slow sinusoidal speed demand with a heading correction, sampled every step
        u = 0.45 + 0.2 * math.sin(2 * math.pi * t / 20.0)
        d = 0.05 * math.sin(2 * math.pi * t / 60.0)
        for name, value in zip(("u_r1", "u_r2", "u_r3", "u_r4"), (u + d, u - d, u + d, u - d)):
            s.set(name, value)
        s.fmu.doStep(t, 0.01)
        s.time = t + 0.01
        if k % max(1, steps // 20) == 0:
            values = s.get("X", "Y", "psi", "v_x", "F_N1", "F_N2", "F_N3", "F_N4")
            finite = finite and all(math.isfinite(v) for v in values)
            rss.append(_rss_mb())
    values = s.get("X", "Y", "psi", "v_x")
    s.close()
    return {"finite": finite and all(math.isfinite(v) for v in values), "rss": rss,
            "t": s.time, "X": values[0]}


def cycles():
    n = int(sys.argv[2])
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmu_helpers import robot_fmu
    md = read_model_description(str(robot_fmu()))
    folder = extract(str(robot_fmu()))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    rss = []
    for k in range(n):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"robot{k}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 0.05)
        fmu.getReal([vr["X"], vr["F_N1"]])
        fmu.terminate()
        fmu.freeInstance()
        if k % max(1, n // 10) == 0:
            rss.append(_rss_mb())
    return {"rss": rss}


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]]()))
