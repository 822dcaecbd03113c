"""What the FMI 2.0 guard (fmu_src/fmi2_guard.c) fixes of pythonfmu 0.7.0, each attack run in a
child process so that a crash shows as an exit status: python tests/guard_scenarios.py NAME
prints one JSON line. ``WCR_TEST_ROBOT_FMU`` runs them on another build (main's, or one without
the guard) to see them fail there."""
import ctypes
import json
import sys
from ctypes import byref, c_char_p, c_double, c_int, c_uint, c_void_p
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmu_helpers import OpenSlave, recording_callbacks, robot_fmu, slave_object  # noqa: E402

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
CLIMB = {"u_r1": 0.5, "u_r2": 0.5, "u_r3": 0.5, "u_r4": 0.5}
OUTPUTS = ("X", "Y", "psi", "v_x", "omega", "F_N1", "F_N3", "omega_r1")


def raw(s, name, *argtypes):
    """The FMI function ``name`` of an OpenSlave's binary, called without fmpy's status check."""
    f = getattr(s.fmu.dll, name)
    f.argtypes, f.restype = list(argtypes), c_int
    return f


def h2_latin1_set_string():
    """Latin-1 bytes and NULL in fmi2SetString of the guide's String parameter `waypoints`."""
    from hardening_scenarios import fmu_path
    g = OpenSlave(fmu_path("WaypointGuide"), instance_name="guide", initialize=False, record=True,
                  logging_on=False)
    vr = g.vr["waypoints"]
    before = g.fmu.getString([vr])[0]
    set_string = raw(g, "fmi2SetString", c_void_p, ctypes.POINTER(c_uint), ctypes.c_size_t,
                     ctypes.POINTER(c_char_p))
    out = {"latin1": set_string(g.fmu.component, (c_uint * 1)(vr), 1, (c_char_p * 1)(b"caf\xe9"))}
    out["after_latin1"] = g.fmu.getString([vr])[0].decode()
    # two values, the second bad: nothing of the call applied
    vr_all = (c_uint * 2)(vr, vr)
    out["second_bad"] = set_string(g.fmu.component, vr_all, 2, (c_char_p * 2)(b"0,0;1,1", b"\xff"))
    out["after_second_bad"] = g.fmu.getString([vr])[0].decode()
    out["null"] = set_string(g.fmu.component, (c_uint * 1)(vr), 1, (c_char_p * 1)(None))
    out["before"] = before.decode()
    out["logged"] = [t for st, t in g.logged if st >= ERROR]
    out["valid"] = set_string(g.fmu.component, (c_uint * 1)(vr), 1, (c_char_p * 1)("0,0;1,1".encode()))
    out["after_valid"] = g.fmu.getString([vr])[0].decode()
    g.fmu.freeInstance()
    return out


def terminated(s):
    from fmpy.fmi2 import fmi2Terminated
    flag = c_int(-1)
    st = raw(s, "fmi2GetBooleanStatus", c_void_p, c_int, ctypes.POINTER(c_int))(
        s.fmu.component, fmi2Terminated, byref(flag))
    return flag.value if st == OK else f"status {st}"


def h3_terminated_flag():
    """fmi2Terminated after a refused step, a corrected one, a failed initialisation, terminate
    and reset."""
    s = OpenSlave(start_values=CLIMB, record=True)
    do_step = raw(s, "fmi2DoStep", c_void_p, c_double, c_double, c_int)
    for _ in range(5):
        s.step(0.1)
    out = {"fresh": terminated(s)}
    out["refused"] = do_step(s.fmu.component, s.time, -1.0, 1)
    out["after_refused"] = terminated(s)
    out["corrected"] = do_step(s.fmu.component, s.time, 0.1, 1)
    s.time += 0.1
    out["after_corrected"] = terminated(s)
    s.fmu.terminate()
    out["after_terminate"] = terminated(s)
    s.fmu.reset()
    out["after_reset"] = terminated(s)
    s.fmu.freeInstance()
    f = OpenSlave(start_values={"m": -1.0}, initialize=False, record=True, instance_name="failing")
    out["failed_init"] = raw(f, "fmi2ExitInitializationMode", c_void_p)(f.fmu.component)
    out["after_failed_init"] = terminated(f)
    f.fmu.freeInstance()
    return out


def _raw_instantiation(s):
    """fmpy's own fmi2Instantiate and fmi2FreeInstance of ``s``'s binary, called directly (any
    bytes, NULL) with ctypes."""
    instantiate = s.fmu.dll.fmi2Instantiate
    instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]
    instantiate.restype = c_void_p
    free = s.fmu.dll.fmi2FreeInstance
    free.argtypes, free.restype = [c_void_p], None
    return instantiate, free


def h4_non_utf8_instance_name():
    """fmi2Instantiate with a Latin-1 instance name, then an ordinary instance of the same binary."""
    from fmpy.fmi2 import fmi2CoSimulation
    s = OpenSlave(start_values=CLIMB, record=True)
    lines = []
    callbacks = recording_callbacks(lines)
    instantiate, _ = _raw_instantiation(s)
    resources = Path(s.unzipdir, "resources").as_uri().encode()
    c = instantiate(b"rob\xe9t", fmi2CoSimulation, s.md.guid.encode(), resources,
                    ctypes.addressof(callbacks), 0, 0)
    out = {"component": c, "logged": [t for st, t in lines if st >= ERROR]}
    for _ in range(3):
        s.step(0.1)
    out["X"] = s.get("X")
    s.close()
    return out


def guid_mismatch():
    """fmi2Instantiate with another FMU's GUID, an empty one and NULL, then with the right one."""
    from fmpy.fmi2 import fmi2CoSimulation
    s = OpenSlave(start_values=CLIMB, record=True)
    lines = []
    callbacks = recording_callbacks(lines)
    instantiate, free = _raw_instantiation(s)
    resources = Path(s.unzipdir, "resources").as_uri().encode()
    out = {}
    for label, guid in (("other", b"{8c4e810f-3df3-4a00-8276-176fa3c9f000}"), ("empty", b""), ("NULL", None),
                        ("right", s.md.guid.encode())):
        c = instantiate(label.encode(), fmi2CoSimulation, guid, resources, ctypes.addressof(callbacks), 0, 0)
        out[label] = bool(c)
        if c:
            free(c)
    out["guid"] = s.md.guid
    out["logged"] = [t for st, t in lines if st >= ERROR]
    for _ in range(3):
        s.step(0.1)
    out["X"] = s.get("X")
    s.close()
    return out


def uri_forms():
    """The resource location as file:///p, file:/p and file://localhost/p, under a folder whose
    path a URI percent-encodes; and one containing a literal %20 (refused)."""
    from fmpy.fmi2 import fmi2CoSimulation
    s = OpenSlave(start_values=CLIMB, record=True)
    instantiate, free = _raw_instantiation(s)
    lines = []
    callbacks = recording_callbacks(lines)
    path = str(Path(s.unzipdir, "resources"))
    out = {}
    for label, uri in (("file:///", Path(path).as_uri()), ("file:/", "file:" + path),
                       ("localhost", "file://localhost" + path), ("plain", path),
                       ("literal %20", "file://" + path.replace("resources", "re%2520sources"))):
        c = instantiate(label.encode(), fmi2CoSimulation, s.md.guid.encode(), uri.encode(),
                        ctypes.addressof(callbacks), 0, 0)
        out[label] = bool(c)
        if c:
            free(c)
    out["logged"] = [t for st, t in lines if st >= ERROR]
    s.close()
    return out


def simulate_under_an_odd_folder():
    """fmpy.simulate_fmu itself (it unpacks into the temporary folder, set by TMPDIR to a folder
    named like `Düsseldorf #1 %x =a,b@c`)."""
    import tempfile

    import fmpy
    result = fmpy.simulate_fmu(str(robot_fmu()), stop_time=1.0, output_interval=0.1,
                               start_values=CLIMB)
    return {"tmp": tempfile.gettempdir(), "time": list(result["time"]), "X": list(result["X"])}


def immediate_statuses():
    """Refusals returned at the call (logging off): setReal of an output and of a bad input,
    setupExperiment after initialisation, a state of another instance; the next valid doStep."""
    s = OpenSlave(start_values=CLIMB, record=True, logging_on=False)
    set_real = raw(s, "fmi2SetReal", c_void_p, ctypes.POINTER(c_uint), ctypes.c_size_t,
                   ctypes.POINTER(c_double))
    do_step = raw(s, "fmi2DoStep", c_void_p, c_double, c_double, c_int)
    for _ in range(10):
        s.step(0.1)
    out = {}

    def one(vr, value):
        return set_real(s.fmu.component, (c_uint * 1)(vr), 1, (c_double * 1)(value))

    out["F_a"] = one(s.vr["F_a"], -3.0)
    out["F_a_logged"] = [t for st, t in s.logged if st >= ERROR]
    out["output"] = one(s.vr["X"], -7.0)
    out["setup"] = raw(s, "fmi2SetupExperiment", c_void_p, c_int, c_double, c_double, c_int, c_double)(
        s.fmu.component, 0, 0.0, 100.0, 0, 0.0)
    out["exit_again"] = raw(s, "fmi2ExitInitializationMode", c_void_p)(s.fmu.component)
    out["logged"] = [t for st, t in s.logged if st >= ERROR]
    out["next_step"] = do_step(s.fmu.component, s.time, 0.1, 1)
    s.time += 0.1
    out["after"] = [s.get(n) for n in OUTPUTS]
    fresh = OpenSlave(start_values=CLIMB, instance_name="fresh")
    for _ in range(11):
        fresh.step(0.1)
    out["fresh"] = [fresh.get(n) for n in OUTPUTS]
    fresh.close()
    s.close()
    return out


def state_pointer_checks():
    """Garbage, another instance's and freed FMU-state pointers; NULL and unknown components."""
    from fmpy.fmi2 import fmi2FMUstate
    s = OpenSlave(start_values=CLIMB, record=True)
    t = OpenSlave(start_values=CLIMB, instance_name="other")
    set_state = raw(s, "fmi2SetFMUstate", c_void_p, c_void_p)
    free_state = raw(s, "fmi2FreeFMUstate", c_void_p, ctypes.POINTER(c_void_p))
    size = raw(s, "fmi2SerializedFMUstateSize", c_void_p, c_void_p, ctypes.POINTER(ctypes.c_size_t))
    get_state = raw(s, "fmi2GetFMUstate", c_void_p, ctypes.POINTER(c_void_p))
    do_step = raw(s, "fmi2DoStep", c_void_p, c_double, c_double, c_int)
    junk = ctypes.create_string_buffer(b"\x07" * 256)
    out = {}
    for label, pointer in (("small integer", 0x1234), ("a buffer of junk", ctypes.addressof(junk))):
        p = c_void_p(pointer)
        n = ctypes.c_size_t(0)
        out[label] = [set_state(s.fmu.component, p), size(s.fmu.component, p, byref(n)),
                      free_state(s.fmu.component, byref(p)), get_state(s.fmu.component, byref(p))]
    theirs = t.fmu.getFMUstate()
    out["another instance's"] = [set_state(s.fmu.component, theirs),
                                 free_state(s.fmu.component, byref(c_void_p(theirs.value)))]
    mine = fmi2FMUstate()
    s.fmu.fmi2GetFMUstate(s.fmu.component, byref(mine))
    stale = c_void_p(mine.value)
    s.fmu.fmi2FreeFMUstate(s.fmu.component, byref(mine))
    out["freed"] = [set_state(s.fmu.component, stale), free_state(s.fmu.component, byref(stale))]
    out["null component"] = do_step(None, 0.0, 0.1, 1)
    out["unknown component"] = do_step(c_void_p(ctypes.addressof(junk)), 0.0, 0.1, 1)
    s.step(0.1)
    out["still works"] = s.get("X")
    t.fmu.freeFMUstate(theirs)
    t.close()
    s.close()
    return out


def refusals_in_threads():
    """8 instances in 8 threads, each alternating a refused setReal (an output) and a valid step:
    the guard's current call is per thread, so each refusal comes back at its own call."""
    from concurrent.futures import ThreadPoolExecutor
    slaves = [OpenSlave(start_values=CLIMB, instance_name=f"thread{k}") for k in range(8)]

    def job(s):
        set_real = raw(s, "fmi2SetReal", c_void_p, ctypes.POINTER(c_uint), ctypes.c_size_t,
                       ctypes.POINTER(c_double))
        do_step = raw(s, "fmi2DoStep", c_void_p, c_double, c_double, c_int)
        statuses = []
        for k in range(20):
            statuses.append(set_real(s.fmu.component, (c_uint * 1)(s.vr["X"]), 1, (c_double * 1)(1.0)))
            statuses.append(do_step(s.fmu.component, k * 0.05, 0.05, 1))
        return statuses, s.get("X")

    with ThreadPoolExecutor(8) as pool:
        results = list(pool.map(job, slaves))
    for s in slaves:
        s.close()
    return {"statuses": [r[0] for r in results], "X": [r[1] for r in results]}


def null_arrays_and_small_buffers():
    """NULL arrays with n > 0, and a buffer smaller than the serialized state."""
    from fmpy.fmi2 import fmi2FMUstate
    s = OpenSlave(start_values=CLIMB, record=True, logging_on=False)
    get_real = raw(s, "fmi2GetReal", c_void_p, c_void_p, ctypes.c_size_t, c_void_p)
    set_real = raw(s, "fmi2SetReal", c_void_p, c_void_p, ctypes.c_size_t, c_void_p)
    values = (c_double * 1)()
    out = {"get_null_vr": get_real(s.fmu.component, None, 1, values),
           "get_null_values": get_real(s.fmu.component, (c_uint * 1)(s.vr["X"]), 1, None),
           "set_null_values": set_real(s.fmu.component, (c_uint * 1)(s.vr["u_r1"]), 1, None)}
    state = fmi2FMUstate()
    s.fmu.fmi2GetFMUstate(s.fmu.component, byref(state))
    n = ctypes.c_size_t(0)
    s.fmu.fmi2SerializedFMUstateSize(s.fmu.component, state, byref(n))
    serialize = raw(s, "fmi2SerializeFMUstate", c_void_p, c_void_p, c_void_p, ctypes.c_size_t)
    small = ctypes.create_string_buffer(16)
    out["size"] = n.value
    out["small_buffer"] = serialize(s.fmu.component, state, small, 16)
    out["logged"] = [t for st, t in s.logged if st >= ERROR]
    s.fmu.fmi2FreeFMUstate(s.fmu.component, byref(state))
    s.step(0.1)
    out["still works"] = s.get("X")
    s.close()
    return out


def raw_logging_callbacks(lines: list):
    """fmi2CallbackFunctions whose logger appends each message as the bytes it got (kept for the
    life of the process)."""
    from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
    from fmu_helpers import _kept_callbacks
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message:
                                              lines.append(bytes(message)))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    _kept_callbacks.append(callbacks)
    return callbacks


def _instantiate_with_locations(locations):
    """fmi2Instantiate with each resource location of ``locations`` (label: bytes): what it
    returned and the texts logged, each decoded strictly as UTF-8; and X after a step of the
    instance the attacks ran beside."""
    from fmpy.fmi2 import fmi2CoSimulation
    s = OpenSlave(start_values=CLIMB, record=True)
    instantiate, _ = _raw_instantiation(s)
    lines = []
    callbacks = raw_logging_callbacks(lines)
    out, texts = {}, {}
    for label, uri in locations.items():
        before = len(lines)
        out[label] = instantiate(label.encode(), fmi2CoSimulation, s.md.guid.encode(), uri,
                                 ctypes.addressof(callbacks), 0, 0)
        texts[label] = [t.decode("utf-8") for t in lines[before:]]    # strict: must be UTF-8
    out["logged"] = texts
    s.step(0.1)
    out["still works"] = s.get("X")
    s.close()
    return out


def hostile_resource_locations():
    """Resource locations that are no FMU's resources folder (pythonfmu 0.7.0 segfaulted on
    each)."""
    import tempfile
    folder = Path(tempfile.mkdtemp(), "resources")        # a slavemodule.txt naming a module not there
    folder.mkdir()
    (folder / "slavemodule.txt").write_text("wcr_no_such_slave_module\n")
    return _instantiate_with_locations({"relative": b"resources", "empty": b"", "no FMU there": b"file:///tmp",
                                        "plain folder": b"/tmp", "no module": str(folder).encode()})


def odd_text_in_resource_locations():
    """A resource location with a Latin-1 byte, and one longer than the guard's message buffer."""
    return _instantiate_with_locations({"latin1": b"file:///tmp/caf\xe9",
                                        "long": "file://otherhost/x".encode() + "é".encode() * 3000})


def empty_calls():
    """Every getter and setter with nvr = 0 and NULL arrays (FMI 2.0 allows it)."""
    s = OpenSlave(start_values=CLIMB, record=True)
    out = {}
    for kind in ("Real", "Integer", "Boolean", "String"):
        for op in ("Get", "Set"):
            out[f"{op}{kind}"] = raw(s, f"fmi2{op}{kind}", c_void_p, c_void_p, ctypes.c_size_t,
                                     c_void_p)(s.fmu.component, None, 0, None)
    out["logged"] = [t for st, t in s.logged if st >= WARNING]
    s.step(0.1)
    out["still works"] = s.get("X")
    s.close()
    return out


def _raw_calls(s):
    """The FMI functions the stale-handle and thread scenarios call, without fmpy's checks."""
    real = (c_void_p, ctypes.POINTER(c_uint), ctypes.c_size_t, ctypes.POINTER(c_double))
    return {"get_real": raw(s, "fmi2GetReal", *real), "set_real": raw(s, "fmi2SetReal", *real),
            "setup": raw(s, "fmi2SetupExperiment", c_void_p, c_int, c_double, c_double, c_int, c_double),
            "enter": raw(s, "fmi2EnterInitializationMode", c_void_p),
            "exit": raw(s, "fmi2ExitInitializationMode", c_void_p),
            "do_step": raw(s, "fmi2DoStep", c_void_p, c_double, c_double, c_int),
            "get_state": raw(s, "fmi2GetFMUstate", c_void_p, ctypes.POINTER(c_void_p)),
            "set_state": raw(s, "fmi2SetFMUstate", c_void_p, c_void_p),
            "free_state": raw(s, "fmi2FreeFMUstate", c_void_p, ctypes.POINTER(c_void_p))}


def _raw_instance(s, name, callbacks, f, initialise=True):
    """A new instance of ``s``'s binary made and initialised through raw calls ``f``."""
    from fmpy.fmi2 import fmi2CoSimulation
    instantiate, _ = _raw_instantiation(s)
    c = instantiate(name, fmi2CoSimulation, s.md.guid.encode(),
                    Path(s.unzipdir, "resources").as_uri().encode(), ctypes.addressof(callbacks), 0, 0)
    if initialise:
        assert f["setup"](c, 0, 0.0, 0.0, 0, 0.0) == OK and f["enter"](c) == OK
        for name_, value in CLIMB.items():
            f["set_real"](c, (c_uint * 1)(s.vr[name_]), 1, (c_double * 1)(value))
        assert f["exit"](c) == OK
    return c


def stale_handles():
    """Issue 22 item 7: calls through the handle of a freed instance once a new instance was made
    (the guard re-used the freed one's memory, last freed first), and through a freed FMU state
    once a new one was got (malloc re-uses its address)."""
    s = OpenSlave(start_values=CLIMB, record=True)        # keeps the binary loaded
    f = _raw_calls(s)
    _, free = _raw_instantiation(s)
    lines = []
    callbacks = raw_logging_callbacks(lines)
    a = _raw_instance(s, b"a", callbacks, f)
    free(c_void_p(a))
    b = _raw_instance(s, b"b", callbacks, f)
    vr, value = (c_uint * 1)(s.vr["u_r1"]), (c_double * 1)()
    out = {"through a: setReal": f["set_real"](a, vr, 1, (c_double * 1)(0.25)),
           "through a: doStep": f["do_step"](a, 0.0, 0.1, 1)}
    f["get_real"](b, vr, 1, value)
    out["b's u_r1"] = value[0]
    free(c_void_p(a))                                     # a second fmi2FreeInstance of a
    out["b after a's second free: doStep"] = f["do_step"](b, 0.0, 0.1, 1)
    out["logged"] = [t.decode() for t in lines]
    free(c_void_p(b))
    s.close()
    return out


def stale_states():
    """Issue 22 item 7: fmi2SetFMUstate and fmi2FreeFMUstate of a freed FMU state once a new one
    was got (malloc re-uses the freed one's address)."""
    s = OpenSlave(start_values=CLIMB, record=True)
    f = _raw_calls(s)
    c = s.fmu.component
    first = c_void_p()
    f["get_state"](c, byref(first))
    stale = c_void_p(first.value)
    f["free_state"](c, byref(first))
    out = {"steps": [f["do_step"](c, 0.0, 0.1, 1)]}
    kept = []
    for _ in range(50):                     # new states until one has the freed one's address
        second = c_void_p()
        f["get_state"](c, byref(second))
        if second.value == stale.value:
            break
        kept.append(second)
    out["same address"] = second.value == stale.value
    out["steps"].append(f["do_step"](c, 0.1, 0.1, 1))
    out["stale: setFMUstate"] = f["set_state"](c, stale)
    out["doStep from 0.2 (the stale call changed nothing)"] = f["do_step"](c, 0.2, 0.1, 1)
    out["stale: freeFMUstate"] = f["free_state"](c, byref(c_void_p(stale.value)))
    out["second: setFMUstate"] = f["set_state"](c, second)
    out["doStep from 0.1 (the second state's time)"] = f["do_step"](c, 0.1, 0.1, 1)
    for state in [second, *kept]:
        f["free_state"](c, byref(state))
    s.close()
    return out


def refusal_while_another_thread_calls():
    """Issue 22 item 8: a refused fmi2SetReal (F_a = -3 N) on one thread while another thread's
    fmi2GetReal on the same instance runs in between (made deterministic: the master's logger,
    called with the refusal's message, lets the other call run and waits for it)."""
    import threading
    from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
    from fmu_helpers import _kept_callbacks
    s = OpenSlave(start_values=CLIMB, record=True)
    f = _raw_calls(s)
    go, done, lines = threading.Event(), threading.Event(), []

    def logger(env, name, status, category, message):
        lines.append(bytes(message).decode())
        if status == ERROR and not go.is_set():
            go.set()
            done.wait(20)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    _kept_callbacks.append(callbacks)
    c = _raw_instance(s, b"shared", callbacks, f)
    assert f["do_step"](c, 0.0, 0.1, 1) == OK
    out = {}

    def other():
        go.wait(20)
        value = (c_double * 1)()
        out["other thread: getReal"] = f["get_real"](c, (c_uint * 1)(s.vr["X"]), 1, value)
        done.set()

    thread = threading.Thread(target=other)
    thread.start()
    out["refused setReal"] = f["set_real"](c, (c_uint * 1)(s.vr["F_a"]), 1, (c_double * 1)(-3.0))
    thread.join(30)
    out["interleaved"] = go.is_set() and done.is_set()
    value = (c_double * 1)()
    f["get_real"](c, (c_uint * 1)(s.vr["F_a"]), 1, value)
    out["F_a after"] = value[0]
    out["logged"] = lines
    _, free_instance = _raw_instantiation(s)
    free_instance(c_void_p(c))
    s.close()
    return out



def time_only_steps():
    """The same 1 ms steps (a change of input half-way, a saved state) by a master that reads the
    pose after every step and by one that only steps: the guard makes most of the latter's steps
    itself (fmi2DoStep's window); both must end with the same outputs, FMU state and
    fmi2LastSuccessfulTime, to the bit. Counts the steps that reached the slave's Python."""
    from fmpy.fmi2 import fmi2LastSuccessfulTime

    def run(read_each):
        calls = [0]

        def profile(frame, event, arg):
            if event == "call" and frame.f_code.co_name == "do_step" and "/fmi/" in frame.f_code.co_filename:
                calls[0] += 1
        s = OpenSlave(start_values=CLIMB, instance_name="steps")
        out = {}
        sys.setprofile(profile)
        for k in range(1500):
            s.step(0.001)
            if read_each:
                s.get("X")
            if k == 700:
                out["middle"] = list(s.get(*OUTPUTS))     # reads after steps made by the guard
                state = s.fmu.getFMUstate()
                out["state"] = list(s.fmu.serializeFMUstate(state))
                s.fmu.freeFMUstate(state)
            if k == 900:
                s.set("u_r1", 0.8)                        # an input set after such steps
        sys.setprofile(None)
        last = c_double(-1.0)
        out["last_status"] = raw(s, "fmi2GetRealStatus", c_void_p, c_int, ctypes.POINTER(c_double))(
            s.fmu.component, fmi2LastSuccessfulTime, byref(last))
        out["last_successful"] = last.value
        out["end"] = list(s.get(*OUTPUTS))
        out["time"] = s.time
        out["python_steps"] = calls[0]
        s.close()
        return out
    reading, stepping = run(True), run(False)
    return {"same": {k: reading[k] == stepping[k] for k in ("middle", "state", "end", "last_successful")},
            "python_steps": [reading["python_steps"], stepping["python_steps"]],
            "last_status": [reading["last_status"], stepping["last_status"]],
            "last_successful": stepping["last_successful"], "time": stepping["time"]}


def unchanged_sets():
    """fmi2SetReal of values the slave holds already: a master setting the same inputs before
    every step (fmpy from its input table) against one that sets them once; then the calls after
    which a repeated value must reach the slave again. Counts the sets that reached Python."""
    inputs = ["u_r1", "u_r2", "u_r3", "u_r4", "F_a"]

    def run(every_step):
        calls = [0]

        def profile(frame, event, arg):
            if event == "call" and frame.f_code.co_name == "_set" and "/fmi/" in frame.f_code.co_filename:
                calls[0] += 1
        s = OpenSlave(start_values=CLIMB, instance_name="sets")
        values = [CLIMB[n] for n in inputs[:4]] + [51.5]
        sys.setprofile(profile)
        for k in range(300):
            if every_step or k == 0:
                s.fmu.setReal([s.vr[n] for n in inputs], values)
            s.step(0.001)
            s.get("X")
        sys.setprofile(None)
        out = {"end": list(s.get(*OUTPUTS)), "python_sets": calls[0]}
        state = s.fmu.getFMUstate()
        out["state"] = list(s.fmu.serializeFMUstate(state))
        s.fmu.freeFMUstate(state)
        s.close()
        return out
    every, once = run(True), run(False)
    out = {"same": every["end"] == once["end"] and every["state"] == once["state"],
           "python_sets": [every["python_sets"], once["python_sets"]]}
    s = OpenSlave(start_values=CLIMB, instance_name="after", record=True, logging_on=False)
    u = s.vr["u_r1"]
    set_real = raw(s, "fmi2SetReal", c_void_p, ctypes.POINTER(c_uint), ctypes.c_size_t, ctypes.POINTER(c_double))

    def put(*pairs):
        return set_real(s.fmu.component, (c_uint * len(pairs))(*(s.vr[n] for n, _ in pairs)), len(pairs),
                        (c_double * len(pairs))(*(v for _, v in pairs)))
    put(("u_r1", 0.3))
    state = s.fmu.getFMUstate()                        # u_r1 = 0.3
    put(("u_r1", 0.4))
    s.fmu.setFMUstate(state)                           # u_r1 = 0.3 again
    out["after setFMUstate"] = [put(("u_r1", 0.4)), s.get("u_r1")]
    s.fmu.freeFMUstate(state)
    out["refused"] = put(("u_r1", 0.6), ("F_a", -3.0))  # nothing applied: u_r1 stays 0.4
    out["after refused"] = [put(("u_r1", 0.4)), s.get("u_r1"), put(("u_r1", 0.6)), s.get("u_r1")]
    put(("u_r1", 0.0))
    out["negative zero"] = [put(("u_r1", -0.0)), str(s.get("u_r1"))]
    s.step(0.001)
    s.fmu.reset()                                      # back to the start values (u_r1 = 0)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    out["after reset"] = [put(("u_r1", -0.0)), str(s.get("u_r1"))]
    s.fmu.exitInitializationMode()
    put(("u_r1", 0.5))
    s.fmu.terminate()
    out["after terminate"] = put(("u_r1", 0.5))       # refused, not answered from what was set
    out["logged"] = [t for st, t in s.logged if st >= ERROR]
    s.fmu.freeInstance()
    return out


def read_that_cannot_move():
    """After steps the guard made, a getReal whose move to their time fails (the slave's
    _catch_up made to raise once) is refused, and the time is told later (the next call's
    catching-up doStep): the outputs then equal those of a master that read after every step."""

    def run(fail):
        # each run's instance by its own name: the first run's freed slave object may still be
        # alive (found by gc), and its window never moves again
        name = "move-failing" if fail else "move-clean"
        s = OpenSlave(start_values=CLIMB, instance_name=name, record=True, logging_on=False)
        slave = slave_object(name)
        k = 0
        while not (slave._window[1] >= slave.time + 0.0025 and k >= 100):
            if k > 5000:                               # 5 s simulated: the window never opened
                raise RuntimeError(f"the guard's window did not open: {list(slave._window)}")
            s.step(0.001)
            s.get("X")                                 # until the window is open for 2 steps
            k += 1
        out = {"python time": slave.time}
        for _ in range(2):
            s.step(0.001)                              # made by the guard
        out["steps by the guard"] = s.time - slave.time > 0.0015
        if fail:
            catch_up = slave._catch_up

            def broken(end):
                slave._catch_up = catch_up
                raise RuntimeError("made to fail")
            slave._catch_up = broken
            get_real = raw(s, "fmi2GetReal", c_void_p, ctypes.POINTER(c_uint), ctypes.c_size_t,
                           ctypes.POINTER(c_double))
            values = (c_double * 1)()
            # an input: the guard answers reads of published outputs at its steps' times from
            # the values the slave computed ahead (reads_ahead), this one only the slave can
            out["refused read"] = get_real(s.fmu.component, (c_uint * 1)(s.vr["F_a"]), 1, values)
            out["message"] = s.message()               # a getString: the guard tells the time first
        out["outputs"] = list(s.get(*OUTPUTS))
        out["logged"] = [t for st, t in s.logged if st >= ERROR]
        s.close()
        return out
    failed, clean = run(True), run(False)
    return {"steps by the guard": [failed["steps by the guard"], clean["steps by the guard"]],
            "refused read": failed["refused read"], "message": failed["message"],
            "same": failed["outputs"] == clean["outputs"], "logged": failed["logged"],
            "clean logged": clean["logged"]}

PUBLISHED = ("X", "Y", "psi", "v_x", "v_y", "omega", "omega_r1", "omega_r2", "omega_r3", "omega_r4",
             "F_N1", "F_N2", "F_N3", "F_N4", "s_x1", "s_y3", "a_x", "S_f2")
INPUTS = ("u_r1", "u_r2", "u_r3", "u_r4", "F_a")


def _bits(values):
    import struct
    return [struct.pack("<d", v).hex() for v in values]


class _TimedMaster:
    """Steps an OpenSlave as a master of ``style`` computes its times: "grid" counts steps from
    the start (t_n = n * h, the step t_{n+1} - t_n: fmpy's loop), "add" adds its step size up."""

    def __init__(self, s):
        self.s, self.t, self.n, self.h = s, 0.0, 0, None

    def step(self, h, style):
        if style == "grid":
            if h != self.h:                     # a new grid from here
                self.origin, self.n, self.h = self.t, 0, h
            nxt = self.origin + (self.n + 1) * h
            size = nxt - self.t
        else:
            self.h = None
            nxt, size = self.t + h, h
        status = raw(self.s, "fmi2DoStep", c_void_p, c_double, c_double, c_int)(self.s.fmu.component,
                                                                              self.t, size, 1)
        if status == OK:
            self.t, self.n = nxt, self.n + 1
        return status


def _python_reads(name):
    """A counter of the reads of the instance ``name`` that reach the slave's Python (get_real)."""
    slave = slave_object(name)
    count = [0]
    get_real = slave.get_real

    def counting(vrs):
        count[0] += 1
        return get_real(vrs)
    slave.get_real = counting
    return count


def reads_ahead():
    """fmi2GetReal answered by the guard from the values the slave computed ahead, against the
    same calls whose every read also asks an input (F_a, which the guard never answers: each of
    them reaches the slave's Python): generated call sequences (hypothesis) of steps of several
    sizes by masters that count or add their steps, reads of any published outputs, inputs set
    to the same, new or last-bit-different values (which read back as set), FMU states got and
    set, getString. Every status and every value read must be the same, bit for bit. Then the reads that reach Python
    for fmpy's loop (2000 steps of 10 ms, all outputs read after each) and for one that adds
    its steps up (1 ms)."""
    import os
    from hypothesis import HealthCheck, given, settings, strategies as st
    examples = int(os.environ.get("WCR_READS_AHEAD_EXAMPLES", "60"))
    op = st.one_of(
        st.tuples(st.just("step"), st.integers(1, 40), st.sampled_from([0.001, 0.01, 0.0037, 0.05]),
                  st.sampled_from(["grid", "add"])),
        st.tuples(st.just("read"), st.lists(st.sampled_from(PUBLISHED), min_size=1, max_size=6)),
        st.tuples(st.just("read all")),
        st.tuples(st.just("set"), st.sampled_from(INPUTS), st.sampled_from(["same", "new", "last bit"])),
        st.tuples(st.just("get state")), st.tuples(st.just("set state")), st.tuples(st.just("message")))
    differences, counted = [], {"examples": 0}

    @settings(max_examples=examples, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(st.lists(op, min_size=1, max_size=30))
    def check(ops):
        import math
        counted["examples"] += 1
        a = OpenSlave(start_values=CLIMB, instance_name="ahead")
        b = OpenSlave(start_values=CLIMB, instance_name="through-python")
        ma, mb = _TimedMaster(a), _TimedMaster(b)
        states, saved_time = [None, None], 0.0
        try:
            for o in ops:
                if o[0] == "step":
                    for _ in range(o[1]):
                        ra, rb = ma.step(o[2], o[3]), mb.step(o[2], o[3])
                        if ra != rb:
                            raise AssertionError(f"doStep statuses {ra} and {rb}")
                        if o[3] == "grid" or o[1] % 3:  # read after most steps, as masters do
                            names = PUBLISHED[:3]
                            got_a = a.fmu.getReal([a.vr[n] for n in names])
                            got_b = b.fmu.getReal([b.vr[n] for n in names + ("F_a",)])[:3]
                            if _bits(got_a) != _bits(got_b):
                                raise AssertionError(f"read at t = {ma.t!r}: {got_a} against {got_b}")
                elif o[0] in ("read", "read all"):
                    names = tuple(o[1]) if o[0] == "read" else PUBLISHED
                    got_a = a.fmu.getReal([a.vr[n] for n in names])
                    got_b = b.fmu.getReal([b.vr[n] for n in names + ("F_a",)])[:len(names)]
                    if _bits(got_a) != _bits(got_b):
                        raise AssertionError(f"read {names} at t = {ma.t!r}: {got_a} against {got_b}")
                elif o[0] == "set":
                    now = a.get(o[1])
                    value = {"same": now, "new": 0.3 if now != 0.3 else 0.4,
                             "last bit": math.nextafter(now, math.inf)}[o[2]]
                    for s in (a, b):
                        s.set(o[1], value)
                    # a set the guard keeps (within the integrator's rounding noise) reads back
                    if o[2] == "last bit" and _bits([a.get(o[1])]) != _bits([value]):
                        raise AssertionError(f"{o[1]} set to {value!r} reads back {a.get(o[1])!r}")
                elif o[0] == "get state":
                    for i, s in enumerate((a, b)):
                        if states[i] is not None:
                            s.fmu.freeFMUstate(states[i])
                        states[i] = s.fmu.getFMUstate()
                    saved_time = ma.t
                elif o[0] == "set state" and states[0] is not None:
                    for i, (s, m) in enumerate(((a, ma), (b, mb))):
                        s.fmu.setFMUstate(states[i])
                        m.t, m.h = saved_time, None        # the master goes on from the state's time
                elif o[0] == "message":
                    if a.message() != b.message():
                        raise AssertionError(f"messages {a.message()!r} and {b.message()!r}")
        except AssertionError as exc:
            differences.append(f"{ops}: {exc}")
            raise
        finally:
            for i, s in enumerate((a, b)):
                if states[i] is not None:
                    s.fmu.freeFMUstate(states[i])
                s.close()

    try:
        check()
    except AssertionError:
        pass
    out = {"examples": counted["examples"], "differences": differences[-1:]}
    for style, h, steps in (("grid", 0.01, 2000), ("add", 0.001, 2000)):
        s = OpenSlave(start_values=CLIMB, instance_name=f"count-{style}")
        reads = _python_reads(f"count-{style}")
        master = _TimedMaster(s)
        outputs = [v.valueReference for v in s.md.modelVariables if v.causality == "output" and v.type == "Real"]
        for _ in range(steps):
            master.step(h, style)
            s.fmu.getReal(outputs)
        out[f"python reads, {style} {h} s"] = [reads[0], steps]
        s.close()
    return out


def shortcuts_against_pythonfmu_alone():
    """fmpy.simulate_fmu of the paper's three cases (their input tables: fmpy's interpolation
    between two equal values flips a last bit now and then) at 1, 10 and 100 ms, all outputs
    recorded, through the guard (steps, unchanged sets and reads answered in C, the window
    opened again after a set that changes nothing for the model) and through pythonfmu's binary
    alone (every call in Python): every value the same to the bit. Counts the calls that
    reached the slave's Python through the guard at 10 ms."""
    import struct
    import sys as _sys
    import tempfile
    import fmpy
    from fmu_helpers import unguarded_copy
    from wcr.fmi.runner import case_input
    from wcr.physics.cases import CASES
    guarded = str(robot_fmu())
    alone = str(unguarded_copy(guarded, Path(tempfile.mkdtemp()) / "WallClimbingRobot.fmu"))
    out = {"differences": [], "python calls at 10 ms": {}}
    for n, case in CASES.items():
        for h in (0.001, 0.01, 0.1):
            calls = {}

            def profile(frame, event, arg):
                name = frame.f_code.co_name
                if event == "call" and name in ("do_step", "get_real", "set_real") and "/fmi/" in frame.f_code.co_filename:
                    calls[name] = calls.get(name, 0) + 1
            runs = []
            for path, counted in ((guarded, h == 0.01), (alone, False)):
                if counted:
                    _sys.setprofile(profile)
                runs.append(fmpy.simulate_fmu(path, stop_time=20, output_interval=h, input=case_input(case),
                                              start_values={"psi_start": case.psi0}))
                _sys.setprofile(None)
            a, b = runs
            for name in a.dtype.names:
                if any(struct.pack("<d", x) != struct.pack("<d", y) for x, y in zip(a[name], b[name])) \
                        or len(a) != len(b):
                    out["differences"].append(f"case {n} at {h} s: {name}")
            if h == 0.01:
                out["python calls at 10 ms"][str(n)] = calls
    return out


def _fmus_own(suffix):
    """The FMU's private copy of the wcr module whose name ends in ``suffix`` (pythonfmu loads the
    FMU's sources under a package name of their own)."""
    return next(m for n, m in sys.modules.items() if n.endswith(suffix) and "wallclimbingrobot" in n)


LIFTING = {"H": 0.37, "F_a": 30.0, **CLIMB}          # a wheel leaves the wall at t = 23.6 ms
PAPER_SIGNS = {"paper_signs": True, "u_r1": 2.0, "u_r2": 0.5, "u_r3": 2.0, "u_r4": 0.5}   # diverges at 78 ms


class _Recorded:
    """An OpenSlave driven by raw FMI calls (statuses, not exceptions), each call's status and the
    bits of what it gave recorded in ``trace``; doSteps by a master that counts (``grid``) or
    adds (``add``) its steps (_TimedMaster), and the doSteps that reached the slave's Python."""

    def __init__(self, name, start):
        import math
        self.math = math
        self.s = s = OpenSlave(start_values=start, instance_name=name, record=True, logging_on=False)
        self.start, self.trace, self.state, self.blob = start, [], None, None
        self.master = _TimedMaster(s)
        self.c = s.fmu.component
        vrs = ctypes.POINTER(c_uint)
        self._get = raw(s, "fmi2GetReal", c_void_p, vrs, ctypes.c_size_t, ctypes.POINTER(c_double))
        self._set = raw(s, "fmi2SetReal", c_void_p, vrs, ctypes.c_size_t, ctypes.POINTER(c_double))
        self._real_status = raw(s, "fmi2GetRealStatus", c_void_p, c_int, ctypes.POINTER(c_double))
        self.python_steps = [0]
        slave = slave_object(name)
        do_step, count = slave.do_step, self.python_steps

        def counted(t, h):
            count[0] += 1
            return do_step(t, h)
        slave.do_step = counted

    def read(self, names):
        vr = (c_uint * len(names))(*(self.s.vr[n] for n in names))
        values = (c_double * len(names))()
        status = self._get(self.c, vr, len(names), values)
        self.trace.append(("read", names, status, _bits(values) if status == OK else None))
        return values

    def call(self, op):
        s, m, math = self.s, self.master, self.math
        kind = op[0]
        if kind == "steps":
            _, n, h, style, read_every = op
            for k in range(n):
                status = m.step(h, style)
                self.trace.append(("doStep", m.t, status))
                if read_every and k % read_every == 0:
                    self.read(PUBLISHED[:3])
                if status != OK:
                    m.h = None
                    break
        elif kind == "read":
            self.read(op[1])
        elif kind == "set":
            now = self.read([op[1]])[0]
            value = {"same": now, "last bit": math.nextafter(now, math.inf),
                     "new": (60.0 if now != 60.0 else 51.5) if op[1] == "F_a" else (0.3 if now != 0.3 else 0.4)}[op[2]]
            status = self._set(self.c, (c_uint * 1)(s.vr[op[1]]), 1, (c_double * 1)(value))
            self.trace.append(("setReal", op[1], status))
        elif kind == "last successful time":
            from fmpy.fmi2 import fmi2LastSuccessfulTime
            last = c_double(-1.0)
            status = self._real_status(self.c, fmi2LastSuccessfulTime, byref(last))
            self.trace.append(("lastSuccessfulTime", status, _bits([last.value])))
        elif kind == "message":
            self.trace.append(("message", s.message()))
        elif kind == "get state":
            if self.state is not None:
                s.fmu.freeFMUstate(self.state)
            self.state, self.state_time = s.fmu.getFMUstate(), m.t
        elif kind == "set state" and self.state is not None:
            s.fmu.setFMUstate(self.state)
            m.t, m.h = self.state_time, None
        elif kind == "serialize":
            state = s.fmu.getFMUstate()
            self.blob = (bytes(s.fmu.serializeFMUstate(state)), m.t)
            s.fmu.freeFMUstate(state)
            self.trace.append(("serialized", self.blob[0].hex()))
        elif kind == "deserialize" and self.blob is not None:
            state = s.fmu.deSerializeFMUstate(self.blob[0])
            s.fmu.setFMUstate(state)
            s.fmu.freeFMUstate(state)
            m.t, m.h = self.blob[1], None
        elif kind == "odd step":                   # not from the FMU's time, or of no valid size
            status = raw(s, "fmi2DoStep", c_void_p, c_double, c_double, c_int)(
                self.c, m.t + op[1] * math.ulp(m.t or 1.0), op[2], 1)
            self.trace.append(("odd doStep", op[1:], status))
            m.h = None
        elif kind == "reset":
            status = raw(s, "fmi2Reset", c_void_p)(self.c)
            s.fmu.setupExperiment(startTime=0.0)
            s.fmu.enterInitializationMode()
            for name, value in self.start.items():
                s.set(name, value)
            s.fmu.exitInitializationMode()
            m.t, m.h = 0.0, None
            self.trace.append(("reset", status))
        elif kind == "terminate":
            self.trace.append(("terminate", raw(s, "fmi2Terminate", c_void_p)(self.c)))

    def close(self):
        for op in (("last successful time",), ("read", PUBLISHED), ("serialize",)):
            self.call(op)
        if self.state is not None:
            self.s.fmu.freeFMUstate(self.state)
        self.s.close()


def steps_taken_ahead_against_none():
    """The robot FMU with its solver's steps taken ahead (CompiledRadauSolver.look_ahead: the
    guard's window reaches over them) against the same FMU with none (AHEAD_STEPS = 0 in its
    private copy of wcr.solver.solvers), through fmpy's FMU2Slave: generated call sequences
    (hypothesis) of doSteps of many sizes (0.1 ms to 0.2 s, hundreds in a row) by masters that
    count or add their steps, reading after each, some or none; reads of any outputs and inputs;
    inputs set to the same, new or last-bit-different values; FMU states got, set, serialized
    and deserialized; fmi2LastSuccessfulTime; getString; doSteps not from the FMU's time or of
    no valid size; reset and terminate; from start values that climb, that lift a wheel off the
    wall (t = 23.6 ms) and of the paper's signs (diverging at 78 ms). Every status, every value
    read and every serialized FMU state must be the same, bit for bit. Counts the doSteps that
    reached the slave's Python each way."""
    import math
    import os
    from hypothesis import HealthCheck, given, settings, strategies as st
    examples = int(os.environ.get("WCR_AHEAD_EXAMPLES", "60"))
    solvers = None
    names = list(PUBLISHED) + list(INPUTS)
    op = st.one_of(
        st.tuples(st.just("steps"), st.integers(1, 60), st.sampled_from([0.0005, 0.001, 0.0037, 0.01, 0.05, 0.2]),
                  st.sampled_from(["grid", "add"]), st.sampled_from([0, 1, 3])),
        st.tuples(st.just("steps"), st.integers(100, 400), st.sampled_from([0.0001, 0.0005, 0.001]),
                  st.sampled_from(["grid", "add"]), st.sampled_from([0, 7])),
        st.tuples(st.just("read"), st.lists(st.sampled_from(names), min_size=1, max_size=5)),
        st.tuples(st.just("set"), st.sampled_from(INPUTS), st.sampled_from(["same", "new", "last bit"])),
        st.tuples(st.sampled_from(["last successful time", "message", "get state", "set state", "serialize",
                                   "deserialize", "reset", "terminate"])),
        st.tuples(st.just("odd step"), st.sampled_from([-1, 0, 1]), st.sampled_from([0.0, 0.001, -0.001, math.inf])))
    counts = {"examples": 0, "python doSteps with": 0, "python doSteps without": 0}
    differences = []

    def play(ops, start, ahead):
        old = solvers.AHEAD_STEPS
        solvers.AHEAD_STEPS = old if ahead else 0
        counts["instances"] = counts.get("instances", 0) + 1
        r = _Recorded(f"ahead-{counts['instances']}", start)
        try:
            for o in ops:
                r.call(o)
            r.close()
        finally:
            solvers.AHEAD_STEPS = old
        counts["python doSteps with" if ahead else "python doSteps without"] += r.python_steps[0]
        return r.trace

    @settings(max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(st.lists(op, min_size=1, max_size=40), st.sampled_from(["climb", "lift-off", "paper signs"]))
    def check(ops, start):
        start = {"climb": CLIMB, "lift-off": LIFTING, "paper signs": PAPER_SIGNS}[start]
        counts["examples"] += 1
        with_, without = play(ops, start, True), play(ops, start, False)
        if with_ != without:
            i = next((i for i, (a, b) in enumerate(zip(with_, without)) if a != b), min(len(with_), len(without)))
            differences.append(f"{start} {ops}: call {i}: {with_[i:i + 1]} against {without[i:i + 1]}")
            raise AssertionError(differences[-1])

    OpenSlave(instance_name="loads-the-fmu").close()
    solvers = _fmus_own("solver.solvers")
    counts["AHEAD_STEPS"] = solvers.AHEAD_STEPS
    try:
        check()
    except AssertionError:
        pass
    return {**counts, "differences": differences[-1:]}


def read_interrupted_in_steps_taken_ahead():
    """A master that reads the pose and an input (only the slave's Python answers that) after
    every 1 ms step: after steps the guard made over the solver's steps taken ahead, the read
    moves the slave there (_catch_up), through those steps. An interrupt (KeyboardInterrupt)
    arriving just after the solver took them (CompiledRadauSolver._take_ahead made to raise
    once, as a signal delivered there would) refuses that read, and the time is told later:
    the run must then end where a run never interrupted ends, to the bit (outputs, serialized
    FMU state, fmi2LastSuccessfulTime), as it does without steps taken ahead, where that move
    only sets the time."""
    def run(name, interrupt):
        r = _Recorded(name, CLIMB)
        cls = _fmus_own("solver.solvers").CompiledRadauSolver
        take, fired = cls._take_ahead, []

        def interrupted(solver, *args):
            steps = take(solver, *args)
            frame = sys._getframe(1)
            while frame is not None and frame.f_code.co_name != "get_real":
                frame = frame.f_back
            if interrupt and frame is not None and not fired:
                fired.append(solver.t)
                raise KeyboardInterrupt
            return steps
        cls._take_ahead = interrupted
        try:
            for _ in range(600):
                r.call(("steps", 1, 0.001, "grid", 0))
                r.read(PUBLISHED[:3] + ("F_a",))
            refused = [t for t in r.trace if t[0] == "read" and t[2] != OK]
            r.close()
        finally:
            cls._take_ahead = take
        return {"interrupts": len(fired), "refused reads": len(refused), "end": r.trace[-3:]}
    hit, clean = run("interrupted-ahead", True), run("clean-ahead", False)
    return {"interrupts": hit["interrupts"], "refused reads": [hit["refused reads"], clean["refused reads"]],
            "same end": hit["end"] == clean["end"],
            "differing": [a[0] for a, b in zip(hit["end"], clean["end"]) if a != b]}


if __name__ == "__main__":
    print(json.dumps(globals()[sys.argv[1]]()))
