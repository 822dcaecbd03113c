"""FMU states of the robot on a chosen solver, in a child process (a crash shows as an exit code):
python tests/solver_state_scenarios.py NAME SOLVER prints one JSON line with what was observed."""
import json
import math
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy.fmi1 import FMICallException  # noqa: E402
from hardening_scenarios import status  # noqa: E402

from fmu_helpers import OpenSlave  # noqa: E402

OUTPUTS = ("X", "Y", "psi", "v_x", "omega", "F_N1", "F_N3", "omega_r1", "S_f2")


def _drive(s, t0, steps, h, statuses):
    """``steps`` steps of ``h`` from t0 with the torques changing at every step (each change a
    solver restart) and held over two of them; the outputs after each."""
    s.time = t0
    out = []
    for k in range(steps):
        u = 0.4 + 0.3 * math.sin(0.7 * (t0 + k * h)) if k not in (6, 7) else 0.5
        for i, name in enumerate(("u_r1", "u_r2", "u_r3", "u_r4")):
            s.set(name, u * (1.0 if i % 2 == 0 else 0.8))
        statuses.append(status(lambda: s.fmu.doStep(s.time, h)))
        s.time += h
        out.append(list(s.get(*OUTPUTS)))
    return out


def round_trip(solver):
    """Save an FMU state after 0.4 s, run 0.75 s on, restore it (from memory, from bytes, into a
    second instance) and run the same 0.75 s again; then a state with bad pivots."""
    from wcr.fmi import state_format
    statuses = []
    s = OpenSlave()
    _drive(s, 0.0, 20, 0.02, statuses)
    t_saved = s.time
    state = s.fmu.getFMUstate()
    try:
        data, out = bytes(s.fmu.serializeFMUstate(state)), {"serialize_status": 0}
    except FMICallException as exc:         # refused at the call through the FMU's guard
        data, out = b"", {"serialize_status": int(exc.status)}
    out.update({"size": len(data), "serialize_message": s.message() if not data else ""})
    fields = state_format.decode(data) if data else None
    out["solver"] = fields["core.integrator.solver_name"] if fields else (
        "lsoda" if "solver 'lsoda'" in out["serialize_message"] else None)
    if not data:                    # without the guard the refusal is reported by the next doStep
        out["step_after_serialize"] = status(lambda: s.fmu.doStep(t_saved, 0.05))
        if out["step_after_serialize"] == 0:        # nothing was kept: the step went on; back
            s.fmu.setFMUstate(state)
    out["first"] = _drive(s, t_saved, 15, 0.05, statuses)
    s.fmu.setFMUstate(state)
    out["in_memory"] = _drive(s, t_saved, 15, 0.05, statuses)
    if data:
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(data))
        out["from_bytes"] = _drive(s, t_saved, 15, 0.05, statuses)
        other = OpenSlave(instance_name="other")
        other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(data))
        out["other_instance"] = _drive(other, t_saved, 15, 0.05, statuses)
        other.close()
        # pivots that would index out of LAPACK's arrays: refused, nothing applied
        s.fmu.setFMUstate(state)
        bad = dict(fields)
        n = len(bad["core.integrator.x"])
        import numpy as np
        bad["core.integrator.solver.LU_real.lu"] = np.eye(n)
        bad["core.integrator.solver.LU_real.piv"] = np.full(n, 50_000_000, dtype=np.int64)
        out["bad_pivots_set"] = status(lambda: s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(state_format.encode(bad))))
        out["bad_pivots_message"] = s.message()
        out["bad_pivots_step"] = status(lambda: s.fmu.doStep(t_saved, 0.05))   # without the guard: the refusal
        if out["bad_pivots_step"] == 0:
            s.fmu.setFMUstate(state)
        out["after_bad_pivots"] = _drive(s, t_saved, 15, 0.05, statuses)
    out["statuses"] = statuses
    s.close()
    return out


if __name__ == "__main__":
    os.environ["WCR_SOLVER"] = sys.argv[2]          # read by the FMU's integrator when it starts
    result = globals()[sys.argv[1]](*sys.argv[2:])
    sys.stdout.flush()
    print(json.dumps(result))
