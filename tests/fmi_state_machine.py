"""A stateful property test of the robot FMU (hypothesis rule-based state machine), run in a child
process by test_fmu_hardening.py so that a crash of the host shows as its exit status.

Random FMI call sequences: calls out of order, reset, terminate, values of every type (NaN, inf,
huge, odd and '%' strings) set on inputs, parameters, outputs and unknown value references,
wrong-type reads, random step sizes and communication points, FMU states got, set, serialized,
deserialized, truncated, bit-flipped, replaced by random bytes and edited (an output, a normal
force, the integrator's state against its running solver's; re-encoded with a valid checksum),
and stale handles (a freed FMU state, a freed instance's handle). Properties: the host never dies, no call
returns fmi2Fatal (through the FMI 2.0 guard a refused call returns fmi2Error, doStep fmi2Discard,
and no call that logs a refusal returns OK; with pythonfmu's binary alone a refusal outside doStep
returns OK and comes back with the next doStep), ``message`` stays short, and every OK result
(every OK doStep's outputs) equals, bit for bit, that of a fresh instance that replays only the
calls the FMU accepted (a refused call changes nothing); an edited state and every call through
a stale handle are refused (issue 22).

    python tests/fmi_state_machine.py [EXAMPLES]    # default WCR_FMI_MACHINE_EXAMPLES or 200
"""
import ctypes
import json
import math
import os
import random
import sys
from ctypes import byref
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE,  # noqa: E402
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
from fmpy.logging import addLoggerProxy  # noqa: E402
from hypothesis import HealthCheck, settings, strategies as st  # noqa: E402
from hypothesis.stateful import (RuleBasedStateMachine, initialize, invariant, rule,  # noqa: E402
                                 run_state_machine_as_test)

from fmu_helpers import guarded, robot_fmu  # noqa: E402

FMU = str(robot_fmu())
GUARDED = guarded(FMU)
MD = read_model_description(FMU)
VR = {v.name: v.valueReference for v in MD.modelVariables}
UNZIPPED = extract(FMU)
PUBLISHED = [v.valueReference for v in MD.modelVariables if v.causality == "output" and v.type == "Real"]
REALS = [v.name for v in MD.modelVariables if v.type == "Real"]

ERRORS = []                                    # log messages with status Error or worse


def _log(env, name, status, category, message):
    if status >= 3:
        ERRORS.append(message.decode("utf-8", "replace"))


CALLBACKS = fmi2CallbackFunctions()            # made once, kept for the life of the process
CALLBACKS.logger = fmi2CallbackLoggerTYPE(_log)
CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(CALLBACKS))


def edited(blob: bytes, what: str) -> bytes:
    """``blob`` with an output, a normal force or the running integrator's X changed and the
    checksum made anew: bytes only an attacker or a broken tool writes; and whether the FMU
    must refuse them (always once initialised; before, with a parameter no model accepts, the
    outputs shown are the last valid ones, which nothing in the state determines)."""
    from wcr.fmi import state_format
    fields = state_format.decode(blob)
    must_refuse = fields["fmu.phase"] == "stepping"
    if what == "x" and fields.get("core.integrator.solver"):
        x = fields["core.integrator.x"].copy()
        x[0] += 1.0
        fields["core.integrator.x"] = x
    elif what == "F_N1":
        fields["var.F_N1"] = -5.0
    else:
        fields["var.X"] = fields["var.X"] + 1.0
    return state_format.encode(fields), must_refuse


def instance(name="fuzzed"):
    fmu = FMU2Slave(guid=MD.guid, unzipDirectory=UNZIPPED, modelIdentifier=MD.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate(callbacks=CALLBACKS, loggingOn=True)
    return fmu


def accepted(call) -> bool:
    """Run ``call``; True if the FMU accepted it (OK and nothing logged as an error)."""
    before = len(ERRORS)
    try:
        call()
    except FMICallException as exc:
        # Discard (doStep) or, through the guard, Error; never Fatal
        assert exc.status in ((2, 3) if GUARDED else (2,)), f"status {exc.status} from {call}"
        return False
    if GUARDED:                 # a refusal is never OK: it is returned at the call
        assert len(ERRORS) == before, f"OK with a refusal logged: {ERRORS[before:]}"
    return len(ERRORS) == before


def quietly(call):
    """``call``, whatever status it returns (the end of a sequence)."""
    try:
        call()
    except FMICallException:
        pass


def replay(calls):
    """A fresh instance after the accepted ``calls``; its published outputs."""
    fresh = instance("replay")
    try:
        for name, args in calls:
            getattr(fresh, name)(*args)
        return fresh.getReal(PUBLISHED)
    finally:
        quietly(fresh.terminate)
        fresh.freeInstance()


floats = st.sampled_from([0.0, 1.0, -1.0, 0.5, 2.0, 51.5, 1e-300, 1e300, -1e300, 5e-324, math.nan,
                          math.inf, -math.inf, 1e9, 90.0, 0.03338, 1.5707963])
texts = st.sampled_from(["", "%s%s%s%n%d", "1.0,0.0,0", "ü—✓", "x" * 300, "%%", "\n"])
steps = st.sampled_from([0.0, 1e-6, 1e-3, 0.01, 0.1, 1.0, -0.1, math.nan, math.inf, 1e-320])
offsets = st.sampled_from([0.0, 0.0, 0.0, 0.5, -1e-3, 1e-18])


class RobotCalls(RuleBasedStateMachine):
    def __init__(self):
        super().__init__()
        self.fmu = instance()
        self.calls = []                        # the accepted calls, to replay
        self.time = 0.0
        self.saved = []                        # serialized states, with the FMU time they hold
        self.ok_steps = 0
        self.refusals = 0

    def teardown(self):
        quietly(self.fmu.terminate)
        self.fmu.freeInstance()

    def _do(self, name, *args):
        ok = accepted(lambda: getattr(self.fmu, name)(*args))
        if ok:
            self.calls.append((name, args))
        else:
            self.refusals += 1
        return ok

    @rule(start=st.sampled_from([0.0, 1.0, math.nan, math.inf]), tolerance=st.sampled_from([None, 1e-6, 1e-8]))
    def setup_experiment(self, start, tolerance):
        if self._do("setupExperiment", tolerance, start):
            self.time = start

    @initialize(ready=st.sampled_from([True, True, True, False]))
    def begin(self, ready):
        """Most sequences start initialised, so that they get far into stepping."""
        if ready:
            self.initialize_in_order(0.0)

    @rule(start=st.sampled_from([0.0, 0.0, 2.5]))
    def initialize_in_order(self, start):
        """setupExperiment, enterInitializationMode, exitInitializationMode (so that most sequences
        get to stepping)."""
        if self._do("setupExperiment", None, start):
            self.time = start
        self._do("enterInitializationMode")
        self._do("exitInitializationMode")

    @rule(really=st.integers(0, 3))
    def enter_initialization_mode(self, really):
        if really == 0:
            self._do("enterInitializationMode")

    @rule(really=st.integers(0, 3))
    def exit_initialization_mode(self, really):
        if really == 0:
            self._do("exitInitializationMode")

    # The calls that end or restart a run are drawn rarely (one time in four), so that sequences
    # get far into stepping.
    @rule(really=st.integers(0, 3))
    def terminate(self, really):
        if really == 0:
            self._do("terminate")

    @rule(really=st.integers(0, 3))
    def reset(self, really):
        if really == 0 and accepted(self.fmu.reset):
            self.calls, self.time = [], 0.0

    @rule(name=st.sampled_from(REALS + ["paper_signs", "message"]), value=floats)
    def set_real(self, name, value):
        self._do("setReal", [VR[name]], [value])

    @rule(vr=st.sampled_from([VR["paper_signs"], VR["X"], 99999]), value=st.booleans())
    def set_boolean(self, vr, value):
        self._do("setBoolean", [vr], [value])

    @rule(vr=st.sampled_from([VR["message"], VR["F_a"], 0xFFFFFFFF]), value=texts)
    def set_string(self, vr, value):
        self._do("setString", [vr], [value])

    @rule(vr=st.sampled_from([VR["F_a"], VR["message"], 4242]), value=st.sampled_from([0, -1, 2 ** 31 - 1]))
    def set_integer(self, vr, value):
        self._do("setInteger", [vr], [value])

    @rule(which=st.integers(0, 4))
    def read_with_the_wrong_type(self, which):
        f = self.fmu
        call = [lambda: f.getInteger([VR["message"]]), lambda: f.getReal([VR["message"], 99999]),
                lambda: f.getString([VR["X"]]), lambda: f.getBoolean([VR["F_a"]]),
                lambda: f.getInteger([VR["F_a"]])][which]
        accepted(call)          # Error through the guard; else OK, the refusal with the next doStep

    @rule(h=steps, offset=offsets)
    def do_step(self, h, offset):
        t = self.time + offset
        if self._do("doStep", t, h):
            self.time = t + h
            self.ok_steps += 1
            got = self.fmu.getReal(PUBLISHED)
            expected = replay(self.calls)
            for a, b in zip(got, expected):
                assert a == b or (a != a and b != b), (got, expected, self.calls)     # bit for bit

    @rule(h=st.sampled_from([1e-3, 0.01, 0.1, 0.5]), u=st.sampled_from([0.0, 0.5, 1.0, -0.5]))
    def drive_and_step(self, h, u):
        """A valid input and step (the common case, so that sequences get far)."""
        self._do("setReal", [VR[f"u_r{i}"] for i in range(1, 5)], [u] * 4)
        self.do_step(h, 0.0)
        self.do_step(h, 0.0)       # the first may return a refusal made outside doStep

    @rule()
    def save_state(self):
        try:
            state = self.fmu.getFMUstate()
            data = self.fmu.serializeFMUstate(state)
            self.fmu.freeFMUstate(state)
        except FMICallException as exc:
            raise AssertionError(f"getFMUstate/serialize returned status {exc.status}")
        if data:
            self.saved.append((bytes(data), self.time, list(self.calls)))

    @rule(data=st.data())
    def restore_state(self, data):
        if not self.saved:
            return
        blob, t, calls = data.draw(st.sampled_from(self.saved))
        kind = data.draw(st.sampled_from(["whole", "whole", "truncated", "random", "flipped", "edited"]))
        rng = random.Random(len(blob) + len(self.calls))
        if kind == "truncated":
            blob = blob[:rng.randrange(len(blob))]
        elif kind == "random":
            blob = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 600)))
        elif kind == "flipped":
            i = rng.randrange(len(blob))
            blob = blob[:i] + bytes([blob[i] ^ (1 << rng.randrange(8))]) + blob[i + 1:]
        elif kind == "edited":
            blob, must_refuse = edited(blob, data.draw(st.sampled_from(["X", "F_N1", "x"])))
        states = []
        ok = accepted(lambda: states.append(self.fmu.deSerializeFMUstate(blob)))   # the guard refuses here
        if ok:
            ok = accepted(lambda: self.fmu.setFMUstate(states[0]))
        for state in states:
            self.fmu.freeFMUstate(state)
        if ok:
            # the FMU is now what it was when the state was saved: replay the calls made up to then
            self.calls, self.time = list(calls), t
        elif kind == "whole":
            raise AssertionError(f"an intact state was refused: {ERRORS[-1:]}")
        if kind == "flipped" or kind == "edited" and must_refuse:
            assert not ok, f"a {kind} state was accepted"

    @rule(which=st.sampled_from(["set", "free", "serialize"]))
    def stale_state(self, which):
        """A freed FMU state's handle: refused (through the guard), the instance unchanged."""
        if not GUARDED:
            return
        state = self.fmu.getFMUstate()
        stale = ctypes.c_void_p(state.value)         # freeFMUstate sets the master's copy to NULL
        self.fmu.freeFMUstate(state)
        call = {"set": lambda: self.fmu.setFMUstate(stale),
                "free": lambda: self.fmu.fmi2FreeFMUstate(self.fmu.component, byref(stale)),
                "serialize": lambda: self.fmu.serializeFMUstate(stale)}[which]
        assert not accepted(call), f"{which} of a freed state accepted"

    @rule(which=st.sampled_from(["doStep", "setReal", "free"]))
    def stale_instance(self, which):
        """Calls through the handle of an instance freed while this one lives (its memory is
        re-used by the next instance): refused, nothing reaches this instance."""
        if not GUARDED:
            return
        other = instance("stale")
        stale = other.component
        other.fmi2FreeInstance(stale)
        f = self.fmu
        if which == "free":
            f.fmi2FreeInstance(stale)                       # returns nothing: must touch nothing
            return
        call = {"doStep": lambda: f.fmi2DoStep(stale, self.time, 0.1, 1),
                "setReal": lambda: f.fmi2SetReal(stale, (ctypes.c_uint * 1)(VR["u_r1"]), 1,
                                                 (ctypes.c_double * 1)(0.25))}[which]
        assert not accepted(call), f"{which} through a freed instance's handle accepted"

    @rule()
    def in_memory_round_trip(self):
        state = self.fmu.getFMUstate()
        ok = accepted(lambda: self.fmu.setFMUstate(state))
        self.fmu.freeFMUstate(state)
        assert ok, ERRORS[-1:]

    @invariant()
    def message_stays_short(self):
        if hasattr(self, "fmu"):
            message = self.fmu.getString([VR["message"]])[0]
            assert len(message) < 2000, len(message)


def main():
    examples = int(sys.argv[1]) if len(sys.argv) > 1 else int(os.environ.get("WCR_FMI_MACHINE_EXAMPLES", 200))
    totals = {"ok_steps": 0, "refusals": 0, "sequences": 0}

    class Counted(RobotCalls):
        def teardown(self):
            totals["ok_steps"] += self.ok_steps
            totals["refusals"] += self.refusals
            totals["sequences"] += 1
            super().teardown()

    run_state_machine_as_test(Counted, settings=settings(
        max_examples=examples, stateful_step_count=60, deadline=None, derandomize=True,
        suppress_health_check=list(HealthCheck), print_blob=False, database=None))
    import collections
    import re
    kinds = collections.Counter(re.sub(r"[0-9][-+0-9.e]*|'.*'", "#", m.split(": ", 1)[-1])[:80] for m in ERRORS)
    totals["refusal_kinds"] = dict(kinds.most_common(12))
    print(json.dumps(totals))


if __name__ == "__main__":
    main()
