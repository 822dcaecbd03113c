"""Attacks on the FMUs (issue 13), each run in a child process so that a crash of the host shows as
an exit code: python tests/hardening_scenarios.py NAME prints one JSON line with what was observed."""
import json
import math
import os
import pickle
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy.fmi1 import FMICallException  # noqa: E402

from fmu_helpers import OpenSlave, guarded, robot_fmu, slave_object  # noqa: E402

#: The FMU's binary is the FMI 2.0 guard: refusals are returned at the call (fmi2Error) and not
#: kept for the next doStep; without it (pythonfmu's binary alone) the call returns OK and the
#: next doStep Discard.
GUARDED = guarded(robot_fmu())

CLIMB = {"u_r1": 0.5, "u_r2": 0.5, "u_r3": 0.5, "u_r4": 0.5}
OUTPUTS = ("X", "Y", "psi", "v_x", "omega", "F_N1", "F_N3", "omega_r1")


def status(call):
    """0 if ``call`` returned OK, else the FMI status it raised."""
    try:
        call()
    except FMICallException as exc:
        return int(exc.status)
    return 0


def fmu_path(model):
    other = os.environ.get("WCR_TEST_ROBOT_FMU")     # another build: its folder's FMUs
    if other and (Path(other).parent / f"{model}.fmu").is_file():
        return Path(other).parent / f"{model}.fmu"
    from wcr.fmi.build import BUILD_DIR, FMUS, build, is_current
    spec = next(s for s in FMUS if s.model_name == model)
    path = BUILD_DIR / f"{model}.fmu"
    if not is_current(path):
        build(spec, BUILD_DIR)
    return path


def continuation(s, steps=5, h=0.1):
    """The outputs after ``steps`` more steps of ``h`` from the slave's time."""
    for _ in range(steps):
        s.fmu.doStep(s.time, h)
        s.time += h
    return list(s.get(*OUTPUTS))


def reference_after(seconds, h=0.1, then=5):
    r = OpenSlave(start_values=CLIMB, instance_name="reference")
    for _ in range(round(seconds / h)):
        r.step(h)
    out = continuation(r, then, h)
    r.close()
    return out


# --- A1: state bytes are data, checked before anything is applied ---------------------------

class _Plant:
    def __reduce__(self):
        return (os.system, (f"touch {MARKER}",))


MARKER = Path(os.environ.get("WCR_TEST_MARKER", "/tmp/wcr-hardening-marker"))


def state_bytes_refused():
    """Hostile, truncated, random, foreign and out-of-range state bytes: each refused, the instance
    unchanged (its continuation equals an untouched instance's)."""
    from wcr.fmi import state_format
    MARKER.unlink(missing_ok=True)
    s = OpenSlave(start_values=CLIMB, record=True)
    for _ in range(10):
        s.step(0.1)
    good = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    fields = state_format.decode(good)

    def crafted(**changes):
        f = dict(fields)
        f.update(changes)
        return state_format.encode(f)

    piv = fields["core.integrator.solver.piv"].copy()
    piv[0, 0] = 50_000_000
    guide = OpenSlave(fmu_path("WaypointGuide"), instance_name="guide")
    guide.step(0.1)
    foreign = guide.fmu.serializeFMUstate(guide.fmu.getFMUstate())
    cases = {
        "pickle": pickle.dumps(_Plant()),
        "empty": b"",
        "header only": good[:16],
        "half": good[:len(good) // 2],
        "one byte short": good[:-1],
        "one byte more": good + b"\0",
        "random": bytes(random.Random(1).randrange(256) for _ in range(len(good))),
        "random after header": good[:20] + bytes(random.Random(2).randrange(256) for _ in range(400)),
        "foreign": foreign,
        "pivots out of range": crafted(**{"core.integrator.solver.piv": piv}),
        "time nan": crafted(**{"fmu.time": math.nan, "core.integrator.t": math.nan}),
        "time a string": crafted(**{"fmu.time": "0"}),
        "state not finite": crafted(**{"core.integrator.x": fields["core.integrator.x"] * math.inf}),
        "other constants": crafted(**{"var.k_s": 91.0}),
        "unknown field": crafted(**{"fmu.extra": 1}),
    }
    out = {"cases": {}}
    for name, data in cases.items():
        del s.logged[:]
        try:                    # the guard refuses bytes at fmi2DeSerializeFMUstate already
            restored, st = s.fmu.deSerializeFMUstate(data), 0
        except FMICallException as exc:
            restored, st = None, int(exc.status)
        if restored is not None:
            st = status(lambda: s.fmu.setFMUstate(restored))
        message = s.logged[-1][1] if GUARDED and s.logged else s.message()
        step = status(lambda: s.fmu.doStep(s.time, 0.0))    # without the guard: the pending refusal
        out["cases"][name] = {"status": st, "message": message, "step": step}
    out["marker"] = MARKER.exists()
    # in-memory: another FMU's state object
    other = guide.fmu.getFMUstate()
    out["foreign_in_memory"] = status(lambda: s.fmu.setFMUstate(other))
    out["foreign_in_memory_message"] = s.message()
    out["foreign_step"] = status(lambda: s.fmu.doStep(s.time, 0.0))
    out["time"] = s.time
    out["continuation"] = continuation(s)
    out["reference"] = reference_after(1.0)
    out["good_roundtrip"] = status(lambda: s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(good)))
    s.time = 1.0
    out["after_roundtrip"] = continuation(s)
    guide.close()
    s.close()
    return out


# --- B: the FMI state machine and silent wrong results ---------------------------------------

def zero_length_step_applies_new_inputs():
    """0.5 s idle, torques 1 N m, doStep(t, 0), 4 x 0.5 s: the same as without the empty step."""
    out = {}
    for label, empty in (("with", True), ("without", False)):
        s = OpenSlave(instance_name=label)
        s.step(0.5)
        for i in range(1, 5):
            s.set(f"u_r{i}", 1.0)
        if empty:
            s.fmu.doStep(s.time, 0.0)
        for _ in range(4):
            s.step(0.5)
        out[label] = s.get("X")
        s.close()
    return out


def call_order():
    """Calls out of FMI 2.0's order are refused, named, and change nothing."""
    out = {}
    s = OpenSlave(start_values=CLIMB)
    for _ in range(10):
        s.step(0.1)
    out["second_exit_status"] = status(s.fmu.exitInitializationMode)
    out["second_exit"] = s.message()
    out["second_exit_step"] = status(lambda: s.fmu.doStep(s.time, 0.0))
    out["setup_after_init_status"] = status(lambda: s.fmu.setupExperiment(startTime=100.0))
    out["setup_after_init"] = s.message()
    status(lambda: s.fmu.doStep(s.time, 0.0))
    out["enter_after_init_status"] = status(s.fmu.enterInitializationMode)
    out["enter_after_init"] = s.message()
    status(lambda: s.fmu.doStep(s.time, 0.0))
    out["continuation"] = continuation(s)
    out["reference"] = reference_after(1.0)
    # outputs are the FMU's: setReal on X and setString on message are refused
    x = s.get("X")
    out["set_output_status"] = status(lambda: s.fmu.setReal([s.vr["X"]], [-7.0]))
    out["set_output"] = s.message()
    out["X_alone"], out["X_in_all"] = s.get("X"), s.get(*OUTPUTS)[0]
    out["X_before"] = x
    out["set_message_status"] = status(lambda: s.fmu.setString([s.vr["message"]], ["all is well"]))
    out["set_message"] = s.message()
    status(lambda: s.fmu.doStep(s.time, 0.0))
    s.fmu.terminate()
    out["step_after_terminate"] = status(lambda: s.fmu.doStep(s.time, 0.1))
    out["step_after_terminate_message"] = s.message()
    out["X_after_terminate"] = s.get("X")
    s.fmu.freeInstance()
    # doStep before initialisation, and setupExperiment with a bad start time
    u = OpenSlave(initialize=False, instance_name="early")
    out["step_in_init_mode"] = status(lambda: u.fmu.doStep(0.0, 0.1))
    out["step_in_init_mode_message"] = u.message()
    u.close()
    for label, start in (("nan", math.nan), ("inf", math.inf)):
        v = OpenSlave(initialize=False, instance_name=label)
        v.fmu.reset()
        out[f"start_{label}_status"] = status(lambda: v.fmu.setupExperiment(startTime=start))
        out[f"start_{label}"] = v.message()
        v.fmu.enterInitializationMode()
        v.fmu.exitInitializationMode()
        out[f"start_{label}_step"] = status(lambda: v.fmu.doStep(0.0, 0.1))
        t = 0.1 if out[f"start_{label}_step"] == 0 else 0.0
        out[f"start_{label}_then"] = status(lambda: v.fmu.doStep(t, 0.1))
        v.close()
    return out


def times_at_large_t():
    """At t = 1e17 a step that cannot move time is refused; at t = 1e9 a point 0.9 s off is."""
    out = {}
    for label, t0 in (("1e17", 1e17), ("1e9", 1e9)):
        s = OpenSlave(initialize=False, instance_name=f"t{label}")
        s.fmu.reset()
        s.fmu.setupExperiment(startTime=t0)
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
        if label == "1e17":
            out["no_move"] = status(lambda: s.fmu.doStep(t0, 0.1))
            out["no_move_message"] = s.message()
        else:
            out["off"] = status(lambda: s.fmu.doStep(t0 + 0.9, 0.1))
            out["off_message"] = s.message()
            out["on"] = status(lambda: s.fmu.doStep(t0, 0.1))
            out["next"] = status(lambda: s.fmu.doStep(t0 + 0.1, 0.1))
        s.close()
    return out


def controllers_restore_outputs():
    """MotionController and WaypointGuide give back their outputs with setFMUstate."""
    out = {}
    m = OpenSlave(fmu_path("MotionController"), instance_name="motion")
    for v_cmd, psi_cmd, v_x, psi in ((0.1, 0.0, 0.0, 0.0), (0.1, 0.5, 0.02, 0.1), (0.05, 0.5, 0.04, 0.2)):
        for name, value in (("v_cmd", v_cmd), ("psi_cmd", psi_cmd), ("v_x", v_x), ("psi", psi)):
            m.set(name, value)
        m.step(0.1)
    saved, before = m.fmu.getFMUstate(), m.get("u_r1", "u_r2")
    m.set("v_cmd", 0.0)
    m.set("psi_cmd", 1.0)
    for _ in range(5):
        m.step(0.1)
    m.fmu.setFMUstate(saved)
    out["motion"] = [before, m.get("u_r1", "u_r2")]
    m.close()
    g = OpenSlave(fmu_path("WaypointGuide"), instance_name="guide")
    vr = g.vr
    states = []
    for X, Y in ((1.0, 0.0), (1.0, 0.0)):       # at the first waypoint (hold 0 s): the next one
        g.set("X", X)
        g.set("Y", Y)
        g.step(0.1)
    saved = g.fmu.getFMUstate()
    before = (g.fmu.getInteger([vr["waypoint"]])[0], g.get("v_cmd", "psi_cmd"))
    g.set("X", 0.0)
    g.set("Y", -1.0)
    g.step(0.1)
    states.append(g.fmu.getInteger([vr["waypoint"]])[0])
    g.fmu.setFMUstate(saved)
    out["guide"] = [before, (g.fmu.getInteger([vr["waypoint"]])[0], g.get("v_cmd", "psi_cmd"))]
    g.close()
    return out


def outputs_in_initialisation_mode():
    """Outputs read in initialisation mode are those of the start values."""
    s = OpenSlave(start_values={"psi_start": math.pi / 2, "F_a": 40.0}, initialize=False)
    out = {"psi": s.get("psi"), "F_N": list(s.get("F_N1", "F_N2", "F_N3", "F_N4"))}
    s.fmu.exitInitializationMode()
    out["after_init"] = list(s.get("psi", "F_N1", "F_N2", "F_N3", "F_N4"))
    s.close()
    return out


def wheels_off_the_wall_at_the_start():
    s = OpenSlave(start_values={"H": 0.5, **{f"omega_r{i}_start": 60.0 for i in range(1, 5)}},
                  initialize=False)
    out = {"F_N": list(s.get("F_N1", "F_N2", "F_N3", "F_N4"))}
    out["init"] = status(s.fmu.exitInitializationMode)
    out["message"] = s.message()
    out["step"] = status(lambda: s.fmu.doStep(0.0, 0.1))
    s.close()
    return out


def recovery_after_a_refused_step():
    """A refused step leaves the FMU at its last valid point; a corrected step goes on from there
    as if nothing happened (fmi2Terminated, pythonfmu's flag, stays true: see docs)."""
    from ctypes import byref, c_int
    from fmpy.fmi2 import fmi2Terminated
    s = OpenSlave(start_values=CLIMB)
    for _ in range(10):
        s.step(0.1)
    out = {"set": status(lambda: s.set("F_a", math.nan))}     # refused here through the guard
    # a refused step: at the set's refusal without the guard, an invalid step size with it
    out["refused"] = status(lambda: s.fmu.doStep(s.time, 0.1 if out["set"] == 0 else -0.1))
    s.set("F_a", 51.5)
    out["continuation"] = continuation(s)
    out["reference"] = reference_after(1.0)
    flag = c_int(-1)
    s.fmu.fmi2GetBooleanStatus(s.fmu.component, fmi2Terminated, byref(flag))
    out["terminated_flag"] = flag.value
    s.close()
    return out


# --- A3, C12, C13, D, E -----------------------------------------------------------------------

def percent_in_the_instance_name():
    """fmpy's logger formats the message: it must arrive verbatim, and the host must survive."""
    name = "robot%s%s%s%s%s%s%s%s"
    s = OpenSlave(start_values={"F_a": -3.0}, instance_name=name)
    st = status(lambda: s.fmu.doStep(0.0, 0.1))
    s.close()
    g = OpenSlave(fmu_path("WaypointGuide"), instance_name="guide%d%n", initialize=False)
    g.fmu.setString([g.vr["waypoints"]], ["%s%s%s%n%d"])
    status(g.fmu.exitInitializationMode)
    message = g.message()
    g.close()
    sys.stdout.flush()
    return {"status": st, "guide_message": message}


def interrupted_step():
    """A KeyboardInterrupt or SystemExit raised by a SIGALRM handler while the FMU's own code runs
    inside doStep: a refused step (Discard), not fmi2Fatal; the FMU then goes on from its last
    valid point. The handler re-arms the timer until the signal arrives inside the FMU's code."""
    import signal
    out = {}
    for label, exc in (("keyboard_interrupt", KeyboardInterrupt), ("system_exit", SystemExit)):
        def handler(signum, frame, exc=exc):
            f = frame
            while f is not None:                  # inside the FMU's do_step?
                if f.f_code.co_name == "do_step" and "/fmi/" in f.f_code.co_filename:
                    raise exc
                f = f.f_back
            signal.setitimer(signal.ITIMER_REAL, 0.0002)

        s = OpenSlave(start_values={"u_r1": 1.0, "u_r2": 0.2, "u_r3": 1.0, "u_r4": 0.2}, instance_name=label)
        signal.signal(signal.SIGALRM, handler)
        signal.setitimer(signal.ITIMER_REAL, 0.0002)
        result, before = 0, None
        for _ in range(50_000):
            before = list(s.get(*OUTPUTS))
            result = status(lambda: s.fmu.doStep(s.time, 0.01))
            if result:
                break
            s.time += 0.01
        signal.setitimer(signal.ITIMER_REAL, 0)
        out[label] = {"status": result, "message": s.message(), "kept": list(s.get(*OUTPUTS)) == before,
                      "then": status(lambda: s.fmu.doStep(s.time, 0.01))}
        s.close()
    return out


def interrupted_as_do_step_begins():
    """The interrupt of interrupted_step raised at the first instruction of the FMU's do_step,
    before its ``try`` (the handler raises only there: where the interpreter runs a signal that
    arrived while pythonfmu's C code prepared the call; the flaky case of interrupted_step)."""
    import signal
    hits = []

    def handler(signum, frame):
        if frame.f_code.co_name == "do_step" and "/fmi/" in frame.f_code.co_filename and frame.f_lasti == 0:
            hits.append(frame.f_lasti)
            raise KeyboardInterrupt
        signal.setitimer(signal.ITIMER_REAL, 0.00002)

    s = OpenSlave(start_values={"u_r1": 1.0, "u_r2": 0.2, "u_r3": 1.0, "u_r4": 0.2}, instance_name="entry")
    signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, 0.00002)
    result, before, steps = 0, None, 0
    for steps in range(200_000):
        before = list(s.get(*OUTPUTS))
        result = status(lambda: s.fmu.doStep(s.time, 0.001))
        if result or hits:
            break
        s.time += 0.001
    signal.setitimer(signal.ITIMER_REAL, 0)
    out = {"hits": len(hits), "steps": steps, "status": result, "message": s.message(),
           "kept": list(s.get(*OUTPUTS)) == before, "then": status(lambda: s.fmu.doStep(s.time, 0.001))}
    s.close()
    return out


def _references(slave):
    """The reference counts of the objects pythonfmu's binary holds: the slave's class, the slave,
    its log queue (each fmi2Fatal of pythonfmu's released them once too often: C14)."""
    import sys
    return [sys.getrefcount(type(slave)), sys.getrefcount(slave), sys.getrefcount(slave.log_queue)]


def _interrupted_run(name, interrupt, set_u_r1=None):
    """A master that reads the pose after every 1 ms step (800 steps, setting u_r1 to
    ``set_u_r1(k)`` before step k where given), trying a refused step again; a KeyboardInterrupt
    raised at the first instruction of each do_step call for which ``interrupt(t, h, slave,
    interrupts so far)`` is true. The steps refused, the outputs and u_r1 at the end, the
    interrupts raised and the references pythonfmu holds before and after (_references)."""
    s = OpenSlave(start_values={"u_r1": 1.0, "u_r2": 0.2, "u_r3": 1.0, "u_r4": 0.2}, instance_name=name)
    slave = slave_object(name)
    do_step, seen = slave.do_step, []

    def entry(t, h):
        if interrupt(t, h, slave, len(seen)):
            seen.append(t)
            raise KeyboardInterrupt            # before any of the slave's code, as a signal would
        return do_step(t, h)
    slave.do_step = entry
    out = {"refused": [], "references": [_references(slave)]}
    k = 0
    while k < 800:
        if set_u_r1 is not None:
            s.set("u_r1", set_u_r1(k))
        before = list(s.get(*OUTPUTS))
        result = status(lambda: s.fmu.doStep(s.time, 0.001))
        if result:
            out["refused"].append([k, result, s.message(), list(s.get(*OUTPUTS)) == before])
            if len(out["refused"]) > 3:
                break
            continue                           # the master tries the same step again
        s.time += 0.001
        k += 1
    out["outputs"] = list(s.get(*OUTPUTS))
    out["u_r1"] = s.get("u_r1")
    out["seen"] = len(seen)
    out["references"].append(_references(slave))
    s.close()
    return out


def _against_clean(name, interrupt, set_u_r1=None):
    """_interrupted_run with ``interrupt`` and without any, compared."""
    hit = _interrupted_run(f"{name}-interrupted", interrupt, set_u_r1)
    clean = _interrupted_run(f"{name}-clean", lambda *args: False, set_u_r1)
    return {"seen": hit["seen"], "refused": hit["refused"], "clean refused": clean["refused"],
            "same": hit["outputs"] == clean["outputs"], "u_r1": [hit["u_r1"], clean["u_r1"]],
            "references": hit["references"]}


def interrupted_catch_up():
    """The interrupt of interrupted_as_do_step_begins, made to arrive deterministically at the
    first instruction of the doStep by which the guard tells the slave the time of the steps it
    made itself (the master's own doStep, the time handed over in window[0], or a catching-up
    doStep before another forwarded call: pythonfmu makes it fmi2Fatal), in a master that reads
    the pose after every 1 ms step: that master's doStep is refused as interrupted, nothing of
    it applied, and the run then goes on, to the outputs of a run never interrupted, to the bit."""
    import math

    def interrupt(t, h, slave, seen):                  # time handed over
        return not seen and t > 0.05 and (math.isnan(h) or slave._window[0] > slave.time)
    return _against_clean("catch-up", interrupt)


def interrupted_twice_with_kept_inputs():
    """interrupted_catch_up with a master that also sets u_r1 to 1.0 or to the next double at
    every step (noise only: the guard keeps those sets and hands them, with the time, to the next
    forwarded doStep) and an interrupt that arrives at the first instruction of that doStep and
    again at the guard's second forwarding of it: the doStep is refused as interrupted, the time
    and the kept input stay with the guard, handed over at the master's retry; the run ends
    where a run never interrupted ends, to the bit, with u_r1 read back as last set."""
    import math
    up = math.nextafter(1.0, 2.0)

    def interrupt(t, h, slave, seen):                  # kept inputs handed over
        return seen < 2 and t > 0.05 and slave._noise[0] < 0
    return _against_clean("kept", interrupt, lambda k: up if k % 2 else 1.0)


def slaves_freed_after_fatal():
    """Three instances, one never interrupted, one interrupted once and one twice at do_step's
    first instruction (fmi2Fatal from pythonfmu), each freed afterwards: is each slave object
    gone (the guard's references to it given back, none lost: C14), and how many steps each made."""
    import gc
    import math
    import weakref
    out = {}
    for fatals in (0, 1, 2):
        name = f"freed-{fatals}"
        s = OpenSlave(start_values={"u_r1": 1.0}, instance_name=name)
        slave = slave_object(name)
        do_step, seen = slave.do_step, []

        def entry(t, h, seen=seen, do_step=do_step, fatals=fatals):
            if len(seen) < fatals and t > 0.02 and not math.isnan(h):
                seen.append(t)
                raise KeyboardInterrupt
            return do_step(t, h)
        slave.do_step = entry
        steps = 0
        for k in range(200):
            if status(lambda: s.fmu.doStep(s.time, 0.001)) == 0:
                s.time += 0.001
                steps += 1
        gone = weakref.ref(slave)
        slave.do_step = do_step
        del slave, entry, do_step
        s.close()
        gc.collect()
        out[str(fatals)] = {"gone": gone() is None, "steps": steps, "seen": len(seen)}
    return out


def wrong_type_access():
    s = OpenSlave()
    vr = s.vr
    out = {}
    f = s.fmu
    out["int_of_message"] = [status(lambda: out.setdefault("v1", f.getInteger([vr["message"]])))]
    out["message1"] = s.message()
    out["real_of_message_and_unknown"] = [status(lambda: out.setdefault("v2", f.getReal([vr["message"], 99999])))]
    out["real_of_message"] = [status(lambda: out.setdefault("v3", f.getReal([vr["message"]])))]
    out["set_huge"] = status(lambda: s.set("F_a", 1e300))     # out of range: refused through the guard
    out["int_of_huge_real"] = [status(lambda: out.setdefault("v4", f.getInteger([vr["F_a"]])))]
    out["message4"] = s.message()
    out["bool_of_real"] = [status(lambda: out.setdefault("v5", f.getBoolean([vr["X"]])))]
    out["string_of_real"] = [status(lambda: out.setdefault("v6", [x.decode() for x in f.getString([vr["X"]])]))]
    out["unknown_vr"] = [status(lambda: f.getReal([0xFFFFFFFF]))]
    out["message7"] = s.message()
    out["set_int_on_real"] = [status(lambda: f.setInteger([vr["F_a"]], [3]))]
    out["message8"] = s.message()
    out["set_string_on_real"] = [status(lambda: f.setString([vr["F_a"]], ["x"]))]
    out["F_a"] = s.get("F_a")
    # the values a refused getter returned (fmpy raises before returning them at fmi2Error)
    out["v1"], out["v2"], out["v3"], out["v4"], out["v5"] = (list(out[k]) if k in out else None
                                                              for k in ("v1", "v2", "v3", "v4", "v5"))
    out["v2"] = out["v2"] and [repr(x) for x in out["v2"]]
    out["v3"] = out["v3"] and [repr(x) for x in out["v3"]]
    out["vr_message"] = vr["message"]
    s.set("F_a", 51.5)
    out["pending_step"] = status(lambda: f.doStep(0.0, 0.1))       # without the guard: the pending refusal
    out["then"] = status(lambda: f.doStep(s.time + (0.1 if out["pending_step"] == 0 else 0.0), 0.1))
    s.close()
    return out


def out_of_range_values_are_refused_quickly():
    import time
    out = {}
    for label, values in (("k_s", {"k_s": 1e9}), ("omega_r1_start", {"omega_r1_start": 1e6}),
                          ("torque", {"u_r1": 1e9}), ("b", {"b": 5e-324}), ("r", {"r": 1e308})):
        t0 = time.perf_counter()
        s = OpenSlave(start_values=values, instance_name=label)
        st = status(lambda: s.fmu.doStep(0.0, 0.001))
        out[label] = {"status": st, "message": s.message(), "seconds": time.perf_counter() - t0}
        s.close()
    return out


def messages_do_not_grow():
    import time
    s = OpenSlave(start_values={"m": -1.0}, initialize=False)
    status(s.fmu.exitInitializationMode)
    sizes, t0 = set(), time.perf_counter()
    for _ in range(20_000):
        try:
            s.fmu.doStep(0.0, 0.1)
        except FMICallException:
            pass
    seconds = time.perf_counter() - t0
    for _ in range(3):
        status(lambda: s.fmu.doStep(0.0, 0.1))
        sizes.add(len(s.message()))
    out = {"seconds": seconds, "sizes": sorted(sizes), "message": s.message()}
    s.close()
    return out


def state_reuse_memory():
    """getFMUstate into an existing state, 20,000 times (a rollback master's pattern)."""
    from ctypes import byref
    from fmpy.fmi2 import fmi2FMUstate

    def rss():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2 ** 20

    s = OpenSlave(start_values=CLIMB)
    state = fmi2FMUstate()
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 20_000
    samples = []
    for k in range(n):
        s.fmu.fmi2GetFMUstate(s.fmu.component, byref(state))
        if k % 1000 == 0:
            s.step(0.001)
        if k in (n // 10, n - 1):
            samples.append(rss())
    s.fmu.fmi2FreeFMUstate(s.fmu.component, byref(state))
    s.close()
    return {"growth_mb": samples[1] - samples[0], "calls": n - 1 - n // 10}


# --- what held before the hardening and must still hold -----------------------------------------

def kept_behaviour():
    """fmi2Reset gives a fresh instance; 200 instances in 8 threads give the sequential results
    bit for bit; a 1e5 s step."""
    from concurrent.futures import ThreadPoolExecutor

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmu_helpers import robot_fmu
    md = read_model_description(str(robot_fmu()))
    folder = extract(str(robot_fmu()))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [vr[n] for n in OUTPUTS]

    def start(fmu, k):
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr["psi_start"]], [0.01 * k])
        fmu.exitInitializationMode()

    def drive(fmu, k):
        for n in range(10):
            u = 0.3 + 0.01 * (k % 7) + 0.1 * math.sin(n)
            fmu.setReal([vr["u_r1"], vr["u_r2"], vr["u_r3"], vr["u_r4"]], [u, 0.9 * u, u, 0.9 * u])
            fmu.doStep(n * 0.05, 0.05)
        return fmu.getReal(outputs)

    def job(k):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"robot{k}")
        fmu.instantiate()
        start(fmu, k)
        result = drive(fmu, k)
        fmu.terminate()
        fmu.freeInstance()
        return result

    out = {}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="reset")
    fmu.instantiate()
    start(fmu, 3)
    first = drive(fmu, 3)
    fmu.reset()
    start(fmu, 3)
    out["reset_equals_fresh"] = drive(fmu, 3) == first == job(3)
    fmu.terminate()
    fmu.freeInstance()
    sequential = [job(k) for k in range(200)]
    with ThreadPoolExecutor(8) as pool:
        threaded = list(pool.map(job, range(200)))
    out["threads_equal_sequential"] = threaded == sequential
    out["distinct"] = len({tuple(r) for r in sequential})
    s = OpenSlave(start_values=CLIMB, instance_name="long")
    out["long_step"] = status(lambda: s.fmu.doStep(0.0, 1e5))
    out["long_X"] = s.get("X")
    s.close()
    return out


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]]()))
