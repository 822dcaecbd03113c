"""Issue 22 items 4-6: FMU states that are not the FMU's own (edited fields, a moved integrator
state, flipped bits), each run in a child process: python tests/restore_scenarios.py NAME prints
one JSON line. ``WCR_TEST_ROBOT_FMU`` runs them on another build (main's before the fix: its
format version 1 has no checksum; the edits are re-encoded in the format the bytes came in)."""
import json
import random
import struct
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy.fmi1 import FMICallException  # noqa: E402

from fmu_helpers import OpenSlave  # noqa: E402
from hardening_scenarios import CLIMB, fmu_path, status  # noqa: E402

ADHESION_INPUTS = {"F_N1": 12.0, "F_N2": 12.0, "F_N3": 13.0, "F_N4": 13.0, "S_f1": 0.3, "S_f2": 0.3,
                   "S_f3": 0.3, "S_f4": 0.3}


def codec(data: bytes):
    """(fields, encode) of state bytes: this tree's format, or version 1 (no checksum) for a
    build from before it, re-encoded the same way."""
    from wcr.fmi import state_format as fmt
    (version,) = struct.unpack_from("<H", data, len(fmt.MAGIC))
    if version == fmt.VERSION:
        return fmt.decode(data), fmt.encode
    v1_head = len(fmt.MAGIC) + 2
    head = fmt._HEADER.pack(fmt.MAGIC, fmt.VERSION) + fmt._ALGORITHM
    as_v2 = head + fmt._checksum(head, data[v1_head:]) + data[v1_head:]

    def encode_v1(fields):
        new = fmt.encode(fields)
        return data[:v1_head] + new[fmt._DIGEST_AT + fmt.DIGEST_SIZE:]
    return fmt.decode(as_v2), encode_v1


def _attempt(s, data, names):
    """Deserialize and set ``data`` on ``s``: the two statuses, and ``names`` read before and
    after (equal where the state was refused)."""
    def read():
        return [s.fmu.getReal([s.vr[n]])[0] for n in names]
    before = read()
    try:
        restored, deserialized = s.fmu.deSerializeFMUstate(data), 0
    except FMICallException as exc:
        return {"deserialize": int(exc.status), "set": None, "before": before, "after": before}
    st = status(lambda: s.fmu.setFMUstate(restored))
    s.fmu.freeFMUstate(restored)
    return {"deserialize": deserialized, "set": st, "before": before, "after": read()}


def _edits(s, edits, names):
    """Each edit of ``edits`` (label -> (field, function of the fields giving the new value))
    applied to a fresh serialization of ``s`` and restored."""
    out = {}
    for label, (field, value) in edits.items():
        fields, encode = codec(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
        fields[field] = value(fields)
        out[label] = _attempt(s, encode(fields), names)
    return out


def edited_states():
    """Item 4: a serialized state with an output, a parameter or a controller's internals edited
    (the checksum made anew), restored into the instance it came from."""
    out = {}
    r = OpenSlave(start_values=CLIMB, record=True)
    for _ in range(5):
        r.step(0.1)
    out["robot"] = _edits(r, {
        "X = 1e6 m": ("var.X", lambda f: 1e6),
        "F_N1 = -5 N": ("var.F_N1", lambda f: -5.0),
        "S_f1 = 7": ("var.S_f1", lambda f: 7.0),
        "rtol = 0.5": ("var.rtol", lambda f: 0.5),
    }, ("X", "F_N1", "S_f1", "rtol"))
    r.close()
    a = OpenSlave(fmu_path("AdhesionController"), instance_name="adhesion", record=True)
    for name, value in ADHESION_INPUTS.items():
        a.set(name, value)
    a.step(0.1)
    out["adhesion"] = _edits(a, {"F_a = -500 N": ("var.F_a", lambda f: -500.0),
                                 "thrust 500 N": ("core.F_a", lambda f: 500.0)}, ("F_a",))
    a.close()
    m = OpenSlave(fmu_path("MotionController"), instance_name="motion", record=True)
    m.set("v_cmd", 0.05)
    for _ in range(3):
        m.step(0.1)
    out["motion"] = _edits(m, {"u_r1 = 1e6 N.m": ("var.u_r1", lambda f: 1e6),
                               "integral 1e300": ("core.integral", lambda f: 1e300)},
                           ("u_r1", "u_r2"))
    m.close()
    return out


def moved_integrator_state():
    """Item 5: the integrator's x with X moved by 10 m (the compiled solver's own state kept):
    restored, then an input change (which restarts the solver from x) and a step."""
    r = OpenSlave(start_values=CLIMB, record=True)
    for _ in range(5):
        r.step(0.1)
    fields, encode = codec(r.fmu.serializeFMUstate(r.fmu.getFMUstate()))
    x = fields["core.integrator.x"].copy()
    x[0] += 10.0
    fields["core.integrator.x"] = x
    out = _attempt(r, encode(fields), ("X",))
    r.set("u_r1", 0.6)                   # an input change: the solver restarts from x
    out["step"] = r.step(0.1)
    out["X after the input change"] = r.get("X")
    ref = OpenSlave(start_values=CLIMB, instance_name="reference")
    for _ in range(5):
        ref.step(0.1)
    ref.set("u_r1", 0.6)
    ref.step(0.1)
    out["reference X"] = ref.get("X")
    ref.close()
    r.close()
    return out


def bit_flips(count="300"):
    """Item 6: ``count`` single-bit flips (seeded) of a valid serialized robot state: how many
    were accepted (deserialized and set with status OK)."""
    r = OpenSlave(start_values=CLIMB, record=True, logging_on=False)
    for _ in range(5):
        r.step(0.1)
    good = r.fmu.serializeFMUstate(r.fmu.getFMUstate())
    rng = random.Random(22)
    accepted, first = 0, None
    for _ in range(int(count)):
        bit = rng.randrange(8 * len(good))
        data = bytearray(good)
        data[bit // 8] ^= 1 << (bit % 8)
        got = _attempt(r, bytes(data), ())
        if got["deserialize"] == 0 and got["set"] == 0:
            accepted += 1
            first = first if first is not None else bit
            r.fmu.setFMUstate(r.fmu.deSerializeFMUstate(good))   # back to the good state
    last = r.logged[-1][1] if r.logged else ""
    good_back = _attempt(r, good, ("X",))
    r.close()
    return {"flips": int(count), "accepted": accepted, "first accepted bit": first, "bytes": len(good),
            "last message": last, "good state": [good_back["deserialize"], good_back["set"]]}


def terminated_from_error():
    """An FMU whose initialisation was refused (m = 0 kg: the error state), then terminated: its
    own state, got, serialized and deserialized, set again (the reason it keeps and the refused
    mass included); and a state of an initialised FMU in which only fmu.error was written."""
    s = OpenSlave(start_values={"m": 0.0})
    out = {"init": s.init_status, "terminate": status(s.fmu.terminate), "message": s.message()}
    data = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    out["own"] = _attempt(s, data, ["m"])
    out["message after"] = s.message()
    s.close()
    s = OpenSlave(start_values=CLIMB)
    fields, encode = codec(s.fmu.serializeFMUstate(s.fmu.getFMUstate()))
    fields["fmu.error"] = "planted"
    out["stepping with a reason"] = _attempt(s, encode(fields), ["X"])
    s.close()
    return out


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]](*sys.argv[2:])))
