"""The controller FMUs at the edges of their ranges (issue 13, D18 for the controllers), each run
in a child process so that a crash of the host shows as an exit code:
python tests/controller_scenarios.py NAME prints one JSON line with what was observed."""
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hardening_scenarios import fmu_path, status  # noqa: E402

from fmu_helpers import OpenSlave  # noqa: E402

MODELS = ("MotionController", "WaypointGuide", "AdhesionController")


def _initialised(model, values=None, waypoints=None):
    """An instance of ``model`` with parameter ``values`` (name -> float) set in initialisation
    mode; returns it, the message after exitInitializationMode and the status of a first doStep."""
    s = OpenSlave(fmu_path(model), instance_name=model.lower(), initialize=False)
    for name, value in (values or {}).items():
        s.set(name, value)
    if waypoints is not None:
        s.fmu.setString([s.vr["waypoints"]], [waypoints])
    status(s.fmu.exitInitializationMode)        # fmi2Error at a refusal through the FMU's guard
    message = s.message()
    st = status(lambda: s.fmu.doStep(0.0, 0.1))
    return s, message, st, s.message()


PARAMETER_CASES = {
    "MotionController": {"defaults": {}, "k_v negative": {"k_v": -1.0}, "T_psi zero": {"T_psi": 0.0},
                         "u_max above the robot's torque range": {"u_max": 60.0}, "mass nan": {"mass": math.nan},
                         "k_i huge": {"k_i": 1e9}, "turn_max not below u_max": {"turn_max": 2.0},
                         "too little torque to hold on": {"u_max": 0.3, "turn_max": 0.2}},
    "WaypointGuide": {"defaults": {}, "v_max inf": {"v_max": math.inf}, "tolerance zero": {"tolerance": 0.0},
                      "heading_tolerance above pi": {"heading_tolerance": 4.0},
                      "v_station above v_max": {"v_station": 0.2}},
    "AdhesionController": {"defaults": {}, "S_ref 1": {"S_ref": 1.0}, "F_a_max above the robot's range": {"F_a_max": 6000.0},
                           "rate zero": {"rate": 0.0}, "F_a_min not below F_a_max": {"F_a_min": 120.0, "F_a_max": 120.0},
                           "F_a_start outside the limits": {"F_a_start": 20.0},
                           "margin above F_a_max / 4": {"margin": 31.0, "F_a_max": 120.0}},
}


def parameter_refusals():
    """Each case: the message of exitInitializationMode and the status of the next doStep."""
    out = {}
    for model, cases in PARAMETER_CASES.items():
        for label, values in cases.items():
            s, message, st, _ = _initialised(model, values)
            out[f"{model}: {label}"] = {"message": message, "status": st}
            s.close()
    return out


INPUT_CASES = {
    "MotionController": ("v_x", [1e9, -101.0, math.nan, math.inf], {"v_cmd": 0.1, "v_x": 0.05, "psi": 0.1}),
    "WaypointGuide": ("X", [2e6, -math.inf, math.nan], {"X": 0.1, "Y": 0.0}),
    "AdhesionController": ("S_f1", [1.5, -0.1, math.nan], {"S_f1": 0.3, "F_N1": 12.0}),
}


def _outputs(s, model):
    names = {"MotionController": ("u_r1", "u_r2"), "WaypointGuide": ("v_cmd", "psi_cmd", "manoeuvre"),
             "AdhesionController": ("F_a",)}[model]
    return list(s.get(*names)) if len(names) > 1 else [s.get(*names)]


def input_refusals():
    """An input out of range is refused (through the guard at the setter, the value ignored;
    without it at the next doStep) and changes nothing: the corrected step then gives the
    outputs of an instance that never saw the bad value."""
    out = {}
    for model, (name, bad_values, good) in INPUT_CASES.items():
        s, message, st, _ = _initialised(model)
        s.time = 0.1
        reference, _, _, _ = _initialised(model)
        reference.time = 0.1
        for r in (s, reference):
            for n, v in good.items():
                r.set(n, v)
        cases = []
        for bad in bad_values:
            set_status = status(lambda: s.set(name, bad))
            set_message = s.message()
            case = {"value": repr(bad), "set_status": set_status, "set_message": set_message}
            if set_status == 0:        # accepted by the setter (no guard): the next doStep judges it
                case.update(status=status(lambda: s.fmu.doStep(s.time, 0.1)), message=s.message())
            cases.append(case)
        s.set(name, good.get(name, 0.0))
        after = [status(lambda: s.fmu.doStep(s.time, 0.1)), _outputs(s, model)]
        expected = [status(lambda: reference.fmu.doStep(reference.time, 0.1)), _outputs(reference, model)]
        out[model] = {"cases": cases, "after": after, "expected": expected}
        s.close()
        reference.close()
    return out


def astronomical_step():
    """A step so long that the speed integral overflows: refused, nothing applied."""
    values = {"k_v": 0.0, "k_i": 1000.0}
    s, _, _, _ = _initialised("MotionController", values)
    reference, _, _, _ = _initialised("MotionController", values)
    for r in (s, reference):
        r.set("v_cmd", 0.1)             # unsaturated: the integral takes the whole error
        r.set("v_x", -100.0)
        r.time = 0.1
    st = status(lambda: s.fmu.doStep(0.1, 1e304))
    message = s.message()
    after = [status(lambda: s.fmu.doStep(0.1, 0.1)), list(s.get("u_r1", "u_r2"))]
    expected = [status(lambda: reference.fmu.doStep(0.1, 0.1)), list(reference.get("u_r1", "u_r2"))]
    s.close()
    reference.close()
    return {"status": st, "message": message, "after": after, "expected": expected}


WAYPOINT_CASES = {
    "empty": "",
    "blank": "  ;  ",
    "two values": "1.0,0.0,0; 1.0,-1.0",
    "four values": "1.0,0.0,0,7",
    "not a number": "1.0,0.0,0; 1.0,abc,5",
    "underscore": "1_0,0,0",
    "nan": "1.0,nan,0",
    "inf": "inf,0,0",
    "overflow": "1e999,0,0",
    "negative hold": "1.0,0.0,0; 1.0,-1.0,-5",
    "far away": "1.0,2e6,0",
    "empty in the middle": "1,0,0;;1,-1,0",
    "percent": "%s%s%s%n%d",
    "non-ASCII": "1,0,0; 1\u30fb0,-1,5",
    "fullwidth digit": "1,0,0; \uff11,-1,5",
    "too many": ";".join(["1,0,0"] * 1001),
    "longest text": ";".join(["1,0,0"] * 1000) + " " * (65536 - 5999),
}


def waypoint_refusals():
    """Each malformed waypoints string: the message of exitInitializationMode, the status of
    the next doStep and the time the whole took."""
    out = {}
    for label, text in WAYPOINT_CASES.items():
        t0 = time.perf_counter()
        s, message, st, _ = _initialised("WaypointGuide", waypoints=text)
        out[label] = {"message": message, "status": st, "seconds": time.perf_counter() - t0}
        s.close()
    return out


def inputs_at_the_edges_of_their_ranges(steps=2000, h=0.01):
    """Each controller with its gains at the top of their ranges and its inputs jumping between
    the ends of their ranges at every step (the guide with 1,000 waypoints a million metres
    apart): the statuses, the outputs' extremes and the wall time per step."""
    edges = {"MotionController": ({"k_v": 1000.0, "k_i": 1000.0, "k_r": 1000.0, "k_ri": 1000.0, "T_psi": 1e-3,
                                   "rate_max": 100.0, "u_max": 50.0, "turn_max": 49.0},
                                  {"v_cmd": 10.0, "psi_cmd": 1e6, "v_x": -100.0, "psi": -1e6, "omega": 1000.0},
                                  ("u_r1", "u_r2", "u_r3", "u_r4")),
             "WaypointGuide": ({"v_max": 10.0, "accel": 100.0, "turn_rate": 100.0, "k_station": 1000.0,
                                "v_station": 10.0, "k_cross": 1000.0, "w_cross": 1e6},
                               {"X": 1e6, "Y": -1e6, "psi": 1e6, "v_x": 100.0, "v_y": -100.0},
                               ("v_cmd", "psi_cmd", "manoeuvre")),
             "AdhesionController": ({"tau": 1e-3, "tau_down": 1e-3, "rate": 1e6, "F_a_min": 0.01, "F_a_max": 5000.0,
                                     "margin": 1000.0},
                                    {"F_N1": 1e4, "F_N2": -1e4, "F_N3": 1e4, "F_N4": -1e4, "S_f1": 1.0, "S_f2": 0.0,
                                     "S_f3": 1.0, "S_f4": 0.0, "manoeuvre": 1.0},
                                    ("F_a",))}
    waypoints = "; ".join(f"{1e6 * (-1) ** k:g},{-1e6 * (-1) ** (k // 2):g},{k % 3}" for k in range(1000))
    out = {}
    for model, (parameters, inputs, outputs) in edges.items():
        s, message, _, _ = _initialised(model, parameters, waypoints if model == "WaypointGuide" else None)
        s.time = 0.1
        statuses, low, high = set(), {n: math.inf for n in outputs}, {n: -math.inf for n in outputs}
        t0 = time.perf_counter()
        for k in range(steps):
            sign = 1.0 if k % 2 else -1.0
            for name, value in inputs.items():
                s.set(name, value if name.startswith(("S_f", "manoeuvre")) and sign > 0 else
                      (1.0 - value if name.startswith(("S_f", "manoeuvre")) else sign * value))
            statuses.add(status(lambda: s.fmu.doStep(s.time, h)))
            s.time += h
            values = s.get(*outputs)
            for name, v in zip(outputs, values if len(outputs) > 1 else [values]):
                low[name], high[name] = min(low[name], v), max(high[name], v)
        out[model] = {"message": message, "statuses": sorted(statuses), "low": low, "high": high,
                      "seconds_per_step": (time.perf_counter() - t0) / steps}
        s.close()
    return out


def ranges_in_the_model_description():
    """The min/max of every Real variable of the four FMUs' modelDescription (None if absent)."""
    from fmpy import read_model_description
    out = {}
    for model in MODELS + ("WallClimbingRobot",):
        md = read_model_description(str(fmu_path(model)))
        out[model] = {v.name: [None if v.min is None else float(v.min), None if v.max is None else float(v.max)]
                      for v in md.modelVariables if v.type == "Real"}
    return out


if __name__ == "__main__":
    result = globals()[sys.argv[1]](*sys.argv[2:])
    sys.stdout.flush()
    print(json.dumps(result))
