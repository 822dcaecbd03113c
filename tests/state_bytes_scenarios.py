"""Serialized FMU states a user brings, and state handles a C master mixes up, each scenario run
in a child process by tests/test_state_bytes_generated.py (a crash shows as its exit status):
``python tests/state_bytes_scenarios.py NAME [ARGS]`` prints one JSON line.

Unlike tests/restore_scenarios.py (hand-picked edits of a few outputs, read back) these compare
the FMU's whole state: after a state is refused, the FMU's own serialization is the one it had
before, byte for byte but for the String output ``message`` (which then holds the reason); after one is accepted, it is the bytes restored, byte for byte (what the
FMU says OK to is what it holds)."""
import ctypes
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import fmi2FMUstate  # noqa: E402

from fmu_helpers import OpenSlave  # noqa: E402
from hardening_scenarios import CLIMB, fmu_path  # noqa: E402

ADHESION_INPUTS = {"F_N1": 12.0, "F_N2": 12.0, "F_N3": 13.0, "F_N4": 13.0, "S_f1": 0.3, "S_f2": 0.3,
                   "S_f3": 0.3, "S_f4": 0.3}
MODELS = ("WallClimbingRobot", "AdhesionController", "MotionController", "WaypointGuide")
OK, ERROR, FATAL = 0, 3, 4


def stepping(model: str, steps: int = 3) -> OpenSlave:
    """An instance of ``model`` after ``steps`` steps of 0.1 s (the robot climbing)."""
    if model == "WallClimbingRobot":
        s = OpenSlave(start_values=CLIMB, record=True, logging_on=False)
    else:
        s = OpenSlave(fmu_path(model), instance_name=model, record=True, logging_on=False)
        for name, value in (ADHESION_INPUTS if model == "AdhesionController" else {}).items():
            s.set(name, value)
        if model == "MotionController":
            s.set("v_cmd", 0.05)
    for _ in range(steps):
        s.step(0.1)
    return s


def own_bytes(s) -> bytes:
    state = s.fmu.getFMUstate()
    try:
        return bytes(s.fmu.serializeFMUstate(state))
    finally:
        s.fmu.freeFMUstate(state)


def attempt(s, blob: bytes) -> dict:
    """deSerializeFMUstate and setFMUstate of ``blob``: their statuses, the FMU's own bytes before
    and after, and the last message logged."""
    before = own_bytes(s)
    n = len(s.logged)
    out = {"deserialize": OK, "set": None}
    try:
        restored = s.fmu.deSerializeFMUstate(blob)
    except FMICallException as exc:
        out["deserialize"] = int(exc.status)
    else:
        try:
            s.fmu.setFMUstate(restored)
            out["set"] = OK
        except FMICallException as exc:
            out["set"] = int(exc.status)
        s.fmu.freeFMUstate(restored)
    out["accepted"] = out["deserialize"] == OK and out["set"] == OK
    after = own_bytes(s)
    # a refusal's reason is the String output `message` (by design): all else stays as it was
    out["unchanged"] = _but_message(after) == _but_message(before)
    out["held exactly"] = after == blob
    out["message"] = s.logged[-1][1] if len(s.logged) > n else ""
    return out


def _but_message(data: bytes) -> bytes:
    from wcr.fmi import state_format as fmt
    fields = fmt.decode(data)
    fields["var.message"] = ""
    return fmt.encode(fields)


# --- generated edits of every field ---------------------------------------------------------

def _values(draw, st, value):
    """A generated replacement for a field's ``value``: of its own kind (near it, or anything of
    that kind, NaN and infinities included), or of another kind."""
    floats = st.floats(allow_nan=True, allow_infinity=True)
    if isinstance(value, np.ndarray):
        new = value.copy()
        how = draw(st.sampled_from(["element", "element", "shape", "dtype"]))
        if how == "shape":
            return new[:-1].copy() if new.size > 1 else np.zeros(2, dtype=new.dtype)
        if how == "dtype":
            return new.astype(np.float64 if new.dtype != np.float64 else np.int64)
        i = draw(st.integers(0, new.size - 1))
        if new.dtype.kind == "i":
            new.flat[i] = draw(st.integers(-2 ** 63, 2 ** 63 - 1))
        elif new.dtype.kind == "c":
            new.flat[i] = complex(draw(floats), draw(floats))
        else:
            old = float(new.flat[i])
            new.flat[i] = draw(st.one_of(floats, st.just(float(np.nextafter(old, math.inf))), st.just(-old)))
        return new
    other = st.one_of(st.none(), st.booleans(), st.integers(-2 ** 63, 2 ** 63 - 1), floats, st.text(max_size=8))
    if isinstance(value, bool):
        return draw(st.one_of(st.just(not value), other))
    if isinstance(value, int):
        return draw(st.one_of(st.integers(-2 ** 63, 2 ** 63 - 1), st.just(value + 1), other))
    if isinstance(value, float):
        near = [float(np.nextafter(value, math.inf)), -value, value * 2 if value else 1.0]
        return draw(st.one_of(floats, st.sampled_from(near), other))
    if isinstance(value, str):
        phases = ["instantiated", "initialisation mode", "stepping", "terminated", "error"]
        return draw(st.one_of(st.sampled_from(phases + ["", value + "x"]), st.text(max_size=12), other))
    return draw(other)


def generated_edits(examples="150"):
    """``examples`` generated edits (one field each, re-encoded with a valid checksum) of a
    stepping state of each of the four FMUs, restored into the instance it came from."""
    from hypothesis import HealthCheck, given, settings, strategies as st

    from wcr.fmi import state_format as fmt
    slaves = {m: stepping(m) for m in MODELS}
    good = {m: own_bytes(s) for m, s in slaves.items()}
    fields = {m: fmt.decode(b) for m, b in good.items()}
    counts = {"examples": 0, "accepted": 0, "refused": 0}
    violations = []

    @settings(max_examples=int(examples), deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck), print_blob=False)
    @given(data=st.data())
    def check(data):
        model = data.draw(st.sampled_from(MODELS))
        s, original = slaves[model], fields[model]
        name = data.draw(st.sampled_from(sorted(original)))
        edited = dict(original)
        edited[name] = _values(data.draw, st, original[name])
        try:
            blob = fmt.encode(edited)
        except (Exception,):          # a value the format cannot hold (an int beyond 64 bits)
            return
        got = attempt(s, blob)
        counts["examples"] += 1
        counts["accepted" if got["accepted"] else "refused"] += 1
        wrong = None
        if FATAL in (got["deserialize"], got["set"]):
            wrong = "fmi2Fatal"
        elif got["accepted"] and not got["held exactly"]:
            wrong = "accepted, but the FMU holds another state than the bytes restored"
        elif not got["accepted"] and not got["unchanged"]:
            wrong = "refused, but the FMU's state changed"
        elif not got["accepted"] and not got["message"]:
            wrong = "refused without a reason logged"
        if wrong and len(violations) < 5:
            violations.append({"model": model, "field": name, "value": repr(edited[name])[:80], "what": wrong,
                               "message": got["message"][:200]})
        restored = s.fmu.deSerializeFMUstate(good[model])      # back to the state it was in
        s.fmu.setFMUstate(restored)
        s.fmu.freeFMUstate(restored)

    check()
    for s in slaves.values():
        s.close()
    return {**counts, "violations": violations}


# --- a stepping state relabelled with another phase ------------------------------------------

RELABELLED = {"instantiated": None, "initialisation mode": None, "error": "planted", "terminated after an error": "planted"}


def relabelled_phases():
    """Each FMU's stepping state with fmu.phase (and fmu.error) of a phase in which no instance
    has a running controller or integrator: no live instance is in such a state."""
    from wcr.fmi import state_format as fmt
    out = {}
    for model in MODELS:
        s = stepping(model)
        fields = fmt.decode(own_bytes(s))
        out[model] = {}
        for label, error in RELABELLED.items():
            edited = dict(fields)
            edited["fmu.phase"] = label.split(" after")[0]
            edited["fmu.error"] = error
            got = attempt(s, fmt.encode(edited))
            out[model][label] = {k: got[k] for k in ("accepted", "unchanged", "message")}
        s.close()
    return out


def controllers_own_terminated_states():
    """Each controller's own state, got after fmi2Terminate, set again: terminated from stepping
    (a controller), and terminated from the error state (a refused initialisation: none)."""
    out = {}
    for model in CONTROLLERS:
        s = stepping(model, 1)
        terminate = _status(s.fmu.terminate)
        out[f"{model} after stepping"] = {"terminate": terminate, **attempt(s, own_bytes(s))}
        s.close()
        s = OpenSlave(fmu_path(model), instance_name=model, record=True, logging_on=False,
                      start_values={REFUSED[model][0]: REFUSED[model][1]})
        got = {"init": s.init_status, "terminate": _status(s.fmu.terminate)}
        out[f"{model} after an error"] = {**got, **attempt(s, own_bytes(s))}
        s.close()
    return {k: {n: v[n] for n in ("init", "terminate", "accepted", "held exactly") if n in v} for k, v in out.items()}


def own_states_before_initialisation():
    """Each FMU's own state in initialisation mode (a parameter set), set again."""
    out = {}
    for model in MODELS:
        s = OpenSlave(fmu_path(model) if model != "WallClimbingRobot" else None, instance_name=model,
                      record=True, logging_on=False, initialize=False)
        got = attempt(s, own_bytes(s))
        out[model] = {"accepted": got["accepted"], "held exactly": got["held exactly"], "message": got["message"]}
        s.close()
    return out


CONTROLLERS = MODELS[1:]
#: a parameter value each controller's initialisation refuses
REFUSED = {"AdhesionController": ("F_a_start", 1e6), "MotionController": ("u_max", 0.0),
           "WaypointGuide": ("v_max", -1.0)}


def _status(call):
    try:
        call()
        return OK
    except FMICallException as exc:
        return int(exc.status)


# --- what a C master passes ---------------------------------------------------------------------

def declared_size(size):
    """fmi2DeSerializeFMUstate of a valid state's bytes with ``size`` declared (the array holds
    the state's own length): the status, the message, and whether the instance still steps."""
    s = stepping("WallClimbingRobot", 1)
    good = own_bytes(s)
    f = s.fmu.dll.fmi2DeSerializeFMUstate
    f.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t, ctypes.POINTER(fmi2FMUstate)]
    f.restype = ctypes.c_int
    buffer = ctypes.create_string_buffer(good, len(good))
    state = fmi2FMUstate()
    n = len(s.logged)
    status = f(s.fmu.component, buffer, int(size), ctypes.byref(state))
    out = {"status": status, "state": bool(state.value), "messages": [text for _, text in s.logged[n:]]}
    s.close()
    return out


def state_of_another_copy():
    """Two instances, each of its own unpacked copy of the robot FMU (as fmpy unpacks one per
    run); setFMUstate of B with a state handle got from A (the FMI state of another instance)."""
    a = stepping("WallClimbingRobot", 3)
    b = stepping("WallClimbingRobot", 1)
    mine = b.fmu.getFMUstate()               # B's own state, at t = 0.1 s
    b.step(0.1)                              # B now at t = 0.2 s
    theirs = a.fmu.getFMUstate()             # A's, at t = 0.3 s
    before = b.get("X")
    n = len(b.logged)
    f = b.fmu.dll.fmi2SetFMUstate
    f.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    status = f(b.fmu.component, theirs)
    out = {"handles equal": mine.value == theirs.value, "status": status, "X before": before,
           "X after": b.get("X"), "A's X": a.get("X"), "messages": [t for _, t in b.logged[n:]]}
    b.fmu.freeFMUstate(mine)
    a.fmu.freeFMUstate(theirs)
    a.close()
    b.close()
    return out


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]](*sys.argv[2:])))
