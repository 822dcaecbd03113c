"""Every workaround of a defect of pythonfmu 0.7.0, fmpy or SciPy, in one place.

Each entry below is one function: its docstring gives the symptom, the cause, a minimal
reproduction and the upstream status; it is called from one place and can be deleted on its own
once upstream is fixed (delete the call with it). docs/reliability.md lists them for users.

This module imports nothing of wcr and only the standard library at import time (third-party
modules inside the functions), so every layer may use it, and the FMUs carry it.

Avoided rather than worked around (no code here): SciPy 1.17's C LSODA leaks about 2 KB at every
restart (2 MB per 1,000 input changes, measured), so LSODA is opt-in (``WCR_SOLVER=lsoda``) and the
default solver is the compiled Radau, whose warm restarts keep memory flat. Not reported upstream.
"""
from __future__ import annotations

import ctypes
import math
import os
import sys
from contextlib import contextmanager
from pathlib import Path

# --- pythonfmu 0.7.0 -----------------------------------------------------------------------


def balance_loader_namespace_reference(module_name: str) -> None:
    """Take the reference to a slave script's namespace that pythonfmu's loader releases.

    Symptom: the second instance of an FMU in one process fails ("module 'wcr_robot_slave' has no
    attribute 'WallClimbingRobot'"), later ones crash the host.
    Cause: pythonfmu 0.7.0's findClass runs the slave script's code again at every instantiation
    in the script module's namespace and then releases a reference to that namespace that it only
    borrowed; from the second instance on the namespace is freed under the module.
    Reproduction: ``fmpy.simulate_fmu`` twice on any pythonfmu 0.7.0 FMU in one process.
    Upstream: not reported yet. Called by ``TableSlave.__init_subclass__``: the class statement
    runs each time just before that release, so one reference taken there balances the count.
    """
    module = sys.modules.get(module_name)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(module.__dict__))


def _loaded_binary(resources, model_identifier: str, pythonfmus: bool = True, platform: str = "linux64"):
    """A ctypes handle of this FMU's binary as the host loaded it, or None (never loads it:
    RTLD_NOLOAD). The handle holds one more reference to the library, as dlopen does. With
    ``pythonfmus``, pythonfmu's (or pythonfmu3's) own binary: behind the guard (fmi2_guard,
    fmi3_guard below) it is ``<model>_pythonfmu.so``; without the guard it is the FMU's binary
    itself. ``platform``: the binaries' folder (FMI3_PLATFORM for an FMI 3.0 FMU)."""
    if not resources or not sys.platform.startswith("linux"):
        return None
    folder = Path(resources).parent / "binaries" / platform
    binary = folder / f"{model_identifier}.so"
    if pythonfmus and (folder / f"{model_identifier}{GUARDED_SUFFIX}").is_file():
        binary = folder / f"{model_identifier}{GUARDED_SUFFIX}"
    try:
        return ctypes.CDLL(str(binary), mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
    except OSError:
        return None


def _python_host() -> bool:
    """True if the process is a Python program (its interpreter was not started by an FMU):
    an interpreter started with Py_Initialize has no command line."""
    return bool(getattr(sys, "orig_argv", ()))


_OWNER = "_wcr_interpreter_owner"


def _interpreter_owner():
    """The one record per process (in sys.modules, so that every copy of this module in every
    wcr FMU shares it) of the pythonfmu binary that started the interpreter in a host that is
    not Python: ``library`` (a ctypes handle kept for the life of the process, or None yet) and
    ``registered`` (the size of sys.modules at the last exit-handler registration)."""
    import types
    owner = sys.modules.get(_OWNER)
    if owner is None:
        owner = types.ModuleType(_OWNER, "wcr FMUs: the pythonfmu binary that started the interpreter "
                                         "(wcr/stack_defects.py, end_interpreter_before_extensions)")
        owner.library, owner.registered = None, -1
        sys.modules[_OWNER] = owner
    return owner


def release_static_interpreter_reference(resources, model_identifier: str) -> bool:
    """In a Python host, drop the reference that pythonfmu's library keeps in a static variable.

    Symptom: after a master unloads the FMU (fmpy's freeLibrary at the end of simulate_fmu,
    libcosim) the host segfaults at some later point, typically at the next instances; at exit
    a Python host (the fmpy command line) aborts after all work is done ("corrupted
    double-linked list", exit status 134, in a few runs of ten).
    Cause: pythonfmu 0.7.0's library holds its interpreter guard (PyState) in a static
    ``std::shared_ptr``. Its unload hook (``__attribute__((destructor))``) assigns nullptr to that
    shared_ptr after the C++ runtime has already destroyed it (static destructors run first, at
    dlclose and at exit), so the control block is released twice.
    Reproduction: ``fmpy.simulate_fmu`` of any pythonfmu 0.7.0 FMU, then another instance of a
    pythonfmu FMU stepped for a while; or ``fmpy simulate`` repeated until the heap layout makes it
    abort.
    Upstream: not reported yet. The library exports ``finalizePythonInterpreter`` (the unload
    hook's body, ``pyState = nullptr``): called here, right after fmi2Instantiate made the guard,
    the static is empty, so both destructors later find nothing to release; the instance keeps the
    guard alive while it lives. In a Python host the guard owns nothing (the host's interpreter was
    running already; its worker thread has ended), so releasing it early changes nothing else. The
    binary can then be unloaded: repeated runs no longer keep one copy each mapped (issue 13,
    C15). Returns False outside a Python host, where the guard owns the interpreter (see
    end_interpreter_before_extensions). Called by ``TableSlave.__init__``.
    """
    if not _python_host():
        return False
    library = _loaded_binary(resources, model_identifier)
    if library is not None:
        try:
            library.finalizePythonInterpreter()
        finally:
            import _ctypes
            _ctypes.dlclose(library._handle)
    return True


def end_interpreter_before_extensions(resources, model_identifier: str) -> None:
    """In a host that is not Python, end the interpreter at exit before extension modules'
    C++ static destructors have run; keep the binary loaded for the life of the process.

    Symptom: a C host segfaults after all its work is done (exit status 139; 6 runs of 10 on
    the SciPy solver path, 3 of 3 in the FMU Compliance Checker), or, after it unloaded the FMU,
    at the next load. The earlier workaround (end the process with ``_exit`` from an
    ``on_exit`` handler) skipped every other exit handler and C++ static destructor of the host.
    Cause: pythonfmu 0.7.0 starts the interpreter in a worker thread and finalises it when its
    static guard is destroyed: at dlclose, or among the C++ static destructors at exit. Those run
    in the reverse order of their registration, so SciPy's ``_uarray`` (loaded later) has already
    destroyed its static objects when Py_Finalize tears its module down.
    Reproduction: a C host that runs the robot FMU with ``WCR_SOLVER=scipy-radau`` (or any FMU
    that imports scipy.integrate) and returns from main; about one run in two.
    Upstream: not reported yet. Here the library's own ``finalizePythonInterpreter`` is registered
    with ``__cxa_atexit`` after the extension modules were loaded (again whenever more modules
    were imported since), so at exit it runs before their destructors: if no instance is left,
    the guard is destroyed and Py_Finalize runs while every extension is intact; then the host's
    own handlers (registered earlier) and every static destructor run as usual. One more
    reference to the binary keeps a host's dlclose from finalising the interpreter mid-process
    (it cannot be started again). That is needed for the first pythonfmu binary only, whose guard
    started the interpreter: a later one (another unpacked copy, another FMU) found it running,
    so its guard owns nothing and is released as in a Python host
    (release_static_interpreter_reference), and the host can unload that copy (issue 13's C15
    in C hosts: a host that unpacks the FMU for every run kept every copy mapped, +0.4 MB and 9
    mappings per run). Called by the robot's slave script before it imports the model
    (so that an instantiation that fails, e.g. for a missing package, still ends cleanly: it
    aborted at exit with "free(): corrupted unsorted chunks"), and by ``TableSlave`` at
    instantiation and at the end of initialisation.
    """
    if not _python_host():
        _end_at_exit(_loaded_binary(resources, model_identifier))


def _end_at_exit(library) -> None:
    """The registration that end_interpreter_before_extensions and its FMI 3.0 twin share, for
    ``library`` (pythonfmu's or pythonfmu3's binary, from RTLD_NOLOAD; None: nothing): the first
    binary is kept loaded for the process, a later one released; its finalizePythonInterpreter
    registered at exit, again whenever more modules were imported since."""
    if library is None:
        return
    owner = _interpreter_owner()
    if owner.library is None:
        owner.library = library                   # kept: this binary started the interpreter
    else:
        import _ctypes
        try:
            if library._handle != owner.library._handle:
                library.finalizePythonInterpreter()   # its guard owns nothing: nothing pinned
        finally:
            _ctypes.dlclose(library._handle)      # the reference just taken
    if owner.registered != len(sys.modules):
        owner.registered = len(sys.modules)
        libc = ctypes.CDLL(None)
        libc.__cxa_atexit(ctypes.cast(owner.library.finalizePythonInterpreter, ctypes.c_void_p), None, None)


def build_in_child_process(script: Path, dest: Path, project_dir: Path | None, env: dict | None = None) -> None:
    """Run pythonfmu's builder in a child process (``project_dir``: the folder it copies into the
    FMU's resources, if any).

    Symptom: building an FMU in a process that has loaded one of them fails: "pythonfmu" is the
    FMU's embedded copy, which has no binaries to pack.
    Cause: a pythonfmu FMU carries pythonfmu's Python package in its resources and puts that folder
    first on sys.path, where it shadows the installed pythonfmu.
    Reproduction: ``fmpy.simulate_fmu`` of a pythonfmu FMU, then ``FmuBuilder.build_FMU`` in the
    same process.
    Upstream: not reported yet. Called by ``wcr.fmi.build``.
    """
    import subprocess
    code = ("import sys; from pythonfmu.builder import FmuBuilder; "
            "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], project_files=sys.argv[3:], "
            "canGetAndSetFMUstate=True, canSerializeFMUstate=True)")
    project = [str(project_dir)] if project_dir is not None else []
    done = subprocess.run([sys.executable, "-c", code, str(script), str(dest), *project],
                          capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"pythonfmu could not build {Path(dest).name}:\n{done.stderr[-3000:]}")


# Not a function: pythonfmu 0.7.0 re-runs a slave script at every instantiation with the __file__
# of the first import, whose folder the master may have deleted since (symptom: "module
# 'wcr_robot_slave' has no attribute ''" at a later instantiation). The workaround must run before
# the FMU's package can be imported, so it is the `if CORE in sys.modules` branch at the top of
# fmu_src/wcr_robot_slave.py, which touches its folder only on the first import. Reproduction:
# two fmpy.simulate_fmu runs of the robot FMU in one process. Upstream: not reported yet.
#
# Not a function either: pythonfmu 0.7.0's findClass reads the slave script and compiles all of it
# again (Py_CompileString, then runs it in the module's namespace) at every instantiation, to find
# the class. Symptom: the compile was 2.6 M of fmi2Instantiate's 5.1 M instructions for the robot
# (callgrind, 30 instantiations in one process), most of it the first-instantiation branch that a
# later instantiation never runs. Workaround: the script keeps only that branch's call
# (host_env.start_fmi2 does its work). Reproduction: fmi2Instantiate the robot FMU twice in one
# process under callgrind, toggled on fmi2Instantiate. Upstream: not reported yet (fix: take the
# class from the imported module).


# --- pythonfmu 0.7.0: what only C can fix -------------------------------------------------

#: The name the build gives pythonfmu's binary behind the guard: ``<modelIdentifier>_pythonfmu.so``.
GUARDED_SUFFIX = "_pythonfmu.so"
#: The C source of the guard (in the slave scripts' folder, fmu_src/).
GUARD_SOURCE = "fmi2_guard.c"
#: What both guards include (beside them in fmu_src/): their type-free helpers (handles, UTF-8).
GUARD_COMMON = "guard_common.h"

_guard_paths: dict = {}        # the guards that instances of this process were made through
#: The block of Guard.ahead: its header's doubles, as fmu_src/fmi2_guard.c's enum numbers them.
AHEAD_VALID, AHEAD_READS, AHEAD_REACH, AHEAD_LAST, AHEAD_FROM, AHEAD_STEP, AHEAD_HEADER = range(7)


def _doubles(pointer, count: int):
    """The ``count`` doubles the guard's ``pointer`` (a ctypes POINTER(c_double)) points at, as a
    writable memoryview of format 'd'; None for a NULL pointer."""
    if not pointer:
        return None
    block = (ctypes.c_double * count).from_address(ctypes.addressof(pointer.contents))
    return memoryview(block).cast("B").cast("d")


class Guard:
    """The FMU's own binary in front of pythonfmu's (fmu_src/fmi2_guard.c), as the slave sees it:
    ``refuse(status, text)`` makes the current FMI call return ``status`` and logs ``text``;
    ``phase(cannot_go_on)`` tells it whether the FMU can go on (for fmi2Terminated). Both return
    False if the call did not come through the guard (the slave then keeps its own way)."""

    def __init__(self, path: str, library):
        self.path = path
        self._refuse = library.wcr_guard_refuse
        self._refuse.argtypes, self._refuse.restype = (ctypes.c_int, ctypes.c_char_p), ctypes.c_int
        self._phase = library.wcr_guard_phase
        self._phase.argtypes, self._phase.restype = (ctypes.c_int,), ctypes.c_int
        # newer than the guard's first version: optional (a guard without them works as before)
        self._interrupted = getattr(library, "wcr_guard_interrupted", None)
        if self._interrupted is not None:
            self._interrupted.argtypes, self._interrupted.restype = (), ctypes.c_int
        self._window = getattr(library, "wcr_guard_window", None)
        if self._window is not None:
            self._window.argtypes, self._window.restype = (), ctypes.POINTER(ctypes.c_double)
        self._catch_up = getattr(library, "wcr_guard_catch_up", None)
        if self._catch_up is not None:
            self._catch_up.argtypes, self._catch_up.restype = (), ctypes.c_double
        self._noise = getattr(library, "wcr_guard_noise", None)
        if self._noise is not None:
            self._noise.argtypes = (ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_double),
                                    ctypes.POINTER(ctypes.c_double), ctypes.c_size_t, ctypes.c_double)
            self._noise.restype = ctypes.POINTER(ctypes.c_double)
        self._objects = getattr(library, "wcr_guard_python_objects", None)
        if self._objects is not None:
            self._objects.argtypes = (ctypes.py_object,) * 3
            self._objects.restype = ctypes.c_int
        self._ahead = getattr(library, "wcr_guard_ahead", None)
        if self._ahead is not None:
            self._ahead.argtypes = (ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t, ctypes.c_size_t)
            self._ahead.restype = ctypes.POINTER(ctypes.c_double)

    # Called only from inside an FMI call of this instance: the guard is loaded then.
    def refuse(self, status: int, text: str) -> bool:
        return bool(self._refuse(int(status), text.encode("utf-8", "replace")))

    def phase(self, cannot_go_on: bool) -> bool:
        return bool(self._phase(1 if cannot_go_on else 0))

    def window(self):
        """The two doubles of this instance in which the slave tells the guard, after a step
        that only moved time, its time and the latest time the next such steps may reach (the
        guard then makes them without Python: fmi2DoStep in fmu_src/fmi2_guard.c), as a
        memoryview of format 'd'; None outside a call through the guard. Asked at the slave's
        construction (inside fmi2Instantiate); the memory lives as long as the library."""
        pointer = self._window() if self._window is not None else None
        return _doubles(pointer, 2)

    def ahead(self, vrs, rows: int):
        """The block of doubles in which the slave leaves the published values of ``vrs`` (in
        that order) computed ahead, for up to ``rows`` times the guard's steps reach (fmi2GetReal
        in fmu_src/fmi2_guard.c answers those reads without Python): a memoryview of format 'd',
        AHEAD_HEADER doubles (the rows valid, which the guard sets 0 when the window closes; the
        reads since the slave last filled it; 1 + the last row read since, and its time; the
        start and size of the last step the guard made), then ``rows`` times, then ``rows`` rows of len(vrs)
        values. None outside a call through the guard or from a guard without it. Asked at the
        slave's construction; the memory lives until fmi2FreeInstance."""
        if self._ahead is None or not vrs:
            return None
        refs = (ctypes.c_uint * len(vrs))(*vrs)
        pointer = self._ahead(refs, len(vrs), int(rows))
        return _doubles(pointer, AHEAD_HEADER + rows + rows * len(vrs))

    def noise(self, vrs, lows, highs, level: float):
        """The block of doubles in which the slave leaves, whenever it opens the window, 1 and the
        values its integrator holds of the inputs ``vrs`` (in that order): while the window is
        open, the guard keeps an fmi2SetReal of those inputs with every value v within
        [lows[j], highs[j]] (what the slave's setter accepts while stepping) and within ``level``
        * max(1, |v|) of the value held (the integrator takes it as that one), and hands the values
        to the slave before any other call (fmi2SetReal in fmu_src/fmi2_guard.c): a memoryview of
        format 'd', [0] valid (the guard sets 0 when the window closes), then one value per input,
        then one per input that a forwarded doStep hands to the slave (NaN: none; [0] is -1 then,
        and the slave sets it 0 once it took them). None outside a call through the guard or
        from a guard without it."""
        if self._noise is None or not vrs:
            return None
        n = len(vrs)
        pointer = self._noise((ctypes.c_uint * n)(*vrs), (ctypes.c_double * n)(*lows),
                              (ctypes.c_double * n)(*highs), n, float(level))
        return _doubles(pointer, 1 + 2 * n)

    def python_objects(self, slave) -> bool:
        """Name to the guard the objects pythonfmu's binary holds a reference to: the slave's
        class, the slave and its log queue (what its ``_get_log_queue`` returns); the guard holds
        one of its own to each until the instance is freed and takes back what pythonfmu releases
        too often at each fmi2Fatal (C14 in :func:`fmi2_guard`). At the slave's construction
        (inside fmi2Instantiate or fmi2Reset)."""
        return self._objects is not None and bool(self._objects(type(slave), slave, slave._get_log_queue()))

    def catch_up(self) -> float:
        """In a doStep with a NaN step: the time to which the guard's own steps moved the FMU
        (the slave moves there), else NaN."""
        return self._catch_up() if self._catch_up is not None else math.nan

    def interrupted(self) -> bool:
        """True inside the guard's second forwarding of a doStep whose first one an exception
        left before the slave's code began (C12 in :func:`fmi2_guard`): the slave refuses it."""
        return self._interrupted is not None and bool(self._interrupted())


def fmi2_guard(resources, model_identifier: str):
    r"""The guard the FMU's binary is (a :class:`Guard`), or None if the binary is pythonfmu's own
    (a build without a C compiler): the FMI 2.0 layer that fixes what no Python code can reach.

    The build (``wcr.fmi.build.add_fmi2_guard``) compiles fmu_src/fmi2_guard.c into
    ``binaries/linux64/<modelIdentifier>.so`` and renames pythonfmu's binary to
    ``<modelIdentifier>_pythonfmu.so``, which the guard loads from its own folder and forwards
    every FMI 2.0 function to. Found with RTLD_NOLOAD at each instantiation (``TableSlave``),
    which runs inside the guard's fmi2Instantiate; the guard's ``wcr_guard_refuse`` acts on the
    call in progress on the calling thread (pythonfmu runs the slave's Python on the caller's
    thread, under PyGILState_Ensure). Deleting the guard (when pythonfmu is fixed) leaves a
    working FMU: the slave then keeps a refusal for the next doStep, as before.

    Each defect of pythonfmu 0.7.0 it works around (none reported upstream yet; the
    reproductions below are written to be filed as they are; docs/reliability.md):

    * H1. Symptom: ``fmi2GetFMUstate`` into an existing state leaks the old one (6.4 KB per
      call with the robot's serialized states: about 2.3 GB per simulated hour for a rollback
      master at 10 ms). Cause: ``PySlaveInstance::GetFMUstate`` assigns the new Python object
      to ``*state`` without releasing the one there (FMI 2.0 allows a master to pass it for
      re-use); the slave never sees that pointer. Reproduction: ``s = fmi2FMUstate(); for k in
      range(20000): fmu.fmi2GetFMUstate(fmu.component, byref(s))`` with fmpy, watching the
      resident memory. Fix upstream: release the old state before the assignment. Guard: it
      wraps every state and frees the inner one of a state passed in for re-use.
    * H2. Symptom: Latin-1 bytes in ``fmi2SetString`` return fmi2Fatal. Cause: ``SetString``
      builds the value list with ``Py_BuildValue("s", ...)`` unchecked; the pending error makes
      the lookup of ``set_string`` fail. Reproduction: ``fmu.fmi2SetString(fmu.component,
      (c_uint * 1)(vr), 1, (c_char_p * 1)(b"caf\xe9"))``. Fix upstream: check the result and
      return fmi2Error. Guard: NULL and non-UTF-8 values are refused with fmi2Error naming the
      value reference, all checked before anything is forwarded.
    * H3. Symptom: ``fmi2GetBooleanStatus(fmi2Terminated)`` is true for good after one
      fmi2Discard, also after the FMU recovered. Cause: its C layer sets the flag at the first
      Discard and never clears it. Reproduction: a refused doStep, an accepted one, then
      ``fmi2GetBooleanStatus(c, fmi2Terminated, byref(flag))``. Guard: answered from the FMU's
      state: true right after a refused doStep (the same step would be refused again: fmpy
      0.3.32 repeats a Discarded step for ever if the flag is false) and in the error state or
      after fmi2Terminate; false once the FMU went on (an accepted step, a restored state,
      fmi2Reset).
    * H3b. Symptom: ``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` answers fmi2OK with the start
      of the last doStep, also of a refused one: 7.5 s after a refused ``doStep(7.5, 0.01)`` of
      an FMU at 0.01 s, NaN after one from NaN; 0.02 s for an FMU restored to t = 0 or reset.
      Cause: its C layer stores ``currentCommunicationPoint`` at every doStep, whatever its
      outcome, and keeps it through fmi2Reset and fmi2SetFMUstate. Reproduction: a doStep that
      succeeds, one from another time (Discard), then ``fmi2GetRealStatus(c, 2, byref(t))``.
      Upstream: not reported yet. Guard: answered from its own record, the end of the last
      doStep it returned OK (``last_ok_end``); fmi2Discard with a warning before any step since
      the instance was made, reset or its state set.
    * H4. Symptom: a non-UTF-8 instance name segfaults ``fmi2Instantiate``. Cause:
      ``Py_BuildValue("{ss,...}")`` fails unchecked before the slave exists. Reproduction:
      ``fmu.fmi2Instantiate(b"rob\xe9t", fmi2CoSimulation, guid, resources, byref(callbacks),
      0, 1)``. Guard: refused (NULL), logged with the name's bad bytes as ``\xNN``.
    * GUID. Symptom: fmi2Instantiate accepts any ``fmuGUID``, so a master that read another
      FMU's modelDescription.xml drives this one with that one's value references, every call
      OK. Cause: pythonfmu ignores the argument. Reproduction: ``fmu.fmi2Instantiate(b"r",
      fmi2CoSimulation, b"not-the-guid", resources, byref(callbacks), 0, 1)`` returns an
      instance. Guard: compared with the guid of the FMU's modelDescription.xml (next to
      resources/); another one, an empty one or NULL is refused (NULL) naming both.
    * SIZE. Symptom: fmi2DeSerializeFMUstate with a size no state has (a master's mistake:
      2^40 bytes declared on a 6 KB array) returns fmi2Fatal, and 1e8 segfaults. Cause:
      ``PySlaveInstance::DeSerializeFMUstate`` copies ``size`` bytes into a Python bytes object
      before the slave sees any. Reproduction: ``tests/state_bytes_scenarios.py declared_size
      1099511627776``. Guard: a size above state_format.MAX_BYTES (compiled in:
      build.guard_defines) is refused with fmi2Error before a byte is read.
    * E (resource URI). Symptom: fmi2Instantiate segfaults when the FMU is unpacked under a path
      that a file URI percent-encodes (``ü # % = , @``). Cause: it undoes only ``%20`` and cuts
      ``file://``. Reproduction: ``TMPDIR=$(mktemp -d)/ü python -c "import fmpy;
      fmpy.simulate_fmu('X.fmu')"``. Guard: the URI (``file:///p``, ``file:/p``,
      ``file://localhost/p``) is decoded in full and handed over as ``file://`` + the path,
      which pythonfmu reads back; a path containing ``%20`` is refused with a message
      (``uri_safe_temporary_folder`` below keeps the project's runners safe either way). A
      location that is no FMU's resources folder (``""``, ``resources``, ``file:///tmp``: no
      ``slavemodule.txt`` in it, or not the module it names) segfaulted too: refused (NULL)
      naming what it lacks.
    * C12. Symptom: a Ctrl-C or a signal handler's exception (a SIGALRM timeout) arriving while
      pythonfmu prepares a doStep is fmi2Fatal, though the slave catches every exception in
      do_step. Cause: the interpreter runs a pending signal handler at a function's first
      instruction, before the slave's ``try``; pythonfmu turns the exception into fmi2Fatal.
      Reproduction: a SIGALRM handler that raises KeyboardInterrupt only when its frame is the
      slave's do_step at ``f_lasti == 0``, the timer re-armed every 20 us around fmpy's
      doStep calls (the first step is fmi2Fatal). Guard: nothing of the step ran, so it forwards
      the doStep once more with a NaN step, which the slave refuses (fmi2Discard, nothing
      changed) in the words of an interrupt (it asks ``wcr_guard_interrupted``).
    * C14. Symptom: after an fmi2Fatal of one instance (C12's interrupt; the guard forwards the
      doStep again) a slave that nothing else holds is freed inside that call and the next one
      segfaults (a slave whose pythonfmu variables' accessors referred to it survived one: after
      two, a segfault in the garbage collector, seen at exit in 1 of 5 runs). Cause:
      ``handle_py_exception`` runs ``cleanPyObject``, which releases pythonfmu's references to
      the slave's class, the slave and its log queue and keeps the pointers, which the binary
      goes on using and releases again at fmi2FreeInstance. Reproduction: the sys.getrefcount of
      ``type(slave)``, ``slave`` and ``slave.log_queue`` before and after a doStep made fmi2Fatal
      by a KeyboardInterrupt at do_step's first instruction: 6, 73, 4 -> 5, 72, 3 (two: 4, 71,
      2). Upstream: not reported yet (fix: clear the pointers, or do not release them there).
      Guard: the slave names the three objects at its construction (``Guard.python_objects``);
      the guard holds one reference to each until fmi2FreeInstance (or fmi2Reset), which
      carries them through cleanPyObject, and takes back what every fmi2Fatal of pythonfmu's
      binary released, under the GIL (``rebalance`` in fmu_src/fmi2_guard.c).
    * Statuses. Symptom: a refused setter, fmi2SetupExperiment, fmi2Enter/ExitInitializationMode,
      fmi2Terminate or FMU-state call returns fmi2OK. Cause: pythonfmu maps only doStep's
      result to a status (any exception becomes fmi2Fatal). Guard: the slave reports the refusal
      (``Guard.refuse``), the call returns fmi2Error at once, and nothing is kept for the next
      doStep.
    * Logging. Symptom: pythonfmu forwards messages only with logging on, so errors (even
      fmi2Instantiate's fatal one) are silent by default. Guard: errors and warnings reach the
      master's logger whether or not logging is on, other messages only with it on; every text
      verbatim (each ``%`` doubled, no arguments) and valid UTF-8 (the master's bad bytes
      quoted as ``\xNN``, a text cut at the buffer's end never inside a character).
    * Also refused with fmi2Error instead of crashing: a NULL or unknown component, a state
      pointer that is no live state of the instance (garbage, another instance's, freed), NULL
      arrays with n > 0. A get or set of nvr = 0 values (NULL arrays allowed) is fmi2OK.
    * Stale handles (the guard's own, issue 22). Symptom: after fmi2FreeInstance(a) a call
      through ``a`` returned OK and acted on the next instance (a second fmi2FreeInstance(a)
      freed it); a freed state's pointer could name a new one. Cause: handles were addresses,
      and freed instance slots (and malloc's state blocks) are re-used. Guard: a handle is a
      new number (a 64-bit counter, never re-used) looked up in its table at every call; one
      that names nothing gets fmi2Error and touches nothing.
    * Per-call status (the guard's own, issue 22). Symptom: with two threads on one instance a
      refused call could return OK. Cause: the status the slave raises was kept per instance,
      and the other thread's call reset it. Guard: it is kept in each call's frame on its
      thread's stack (FMI 2.0 promises no thread safety for one instance, but a refusal never
      reads as OK).
    """
    return _attach(_loaded_binary(resources, model_identifier, pythonfmus=False), Guard)


def _attach(library, guard_class):
    """A ``guard_class`` over ``library`` (a handle from RTLD_NOLOAD, always closed here), or None
    if there is no library or it is no guard (pythonfmu's or pythonfmu3's own binary: it lacks
    ``wcr_guard_refuse``). The guard's path is remembered for :func:`guard_refuse_any`, the most
    recent 64 of them."""
    if library is None:
        return None
    try:
        if not hasattr(library, "wcr_guard_refuse"):    # the Python binding's own binary: no guard
            return None
        guard = guard_class(library._name, library)     # a guard lacking a symbol fails here, loudly
    finally:
        import _ctypes
        _ctypes.dlclose(library._handle)
    _guard_paths.pop(guard.path, None)
    _guard_paths[guard.path] = None
    while len(_guard_paths) > 64:
        _guard_paths.pop(next(iter(_guard_paths)))
    return guard


def guard_refuse_any(status: int, text: str) -> bool:
    """``Guard.refuse`` through whichever guard of this process is in a call on this thread
    (for pythonfmu's class-level calls, fmi2DeSerializeFMUstate, which name no instance). Each
    guard is looked up afresh (RTLD_NOLOAD), so none that a host has unloaded is called."""
    for path in reversed(list(_guard_paths)):
        try:
            library = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        except OSError:
            continue
        try:
            if Guard(path, library).refuse(status, text):
                return True
        except AttributeError:
            pass
        finally:
            import _ctypes
            _ctypes.dlclose(library._handle)
    return False


# --- fmpy ----------------------------------------------------------------------------------

_callbacks = None


def process_wide_callbacks(log):
    """fmi2CallbackFunctions whose logger is ``log``, made once per process and never freed,
    called directly (not through fmpy's logging proxy).

    Symptom: ``fmpy.simulate_fmu(..., logger=f)`` followed by a later run of a pythonfmu FMU in the
    same process that logs anything crashes the host.
    Cause: two defects meet. fmpy's logging proxy (``fmpy.logging.addLoggerProxy``, which formats
    the variadic message) keeps a single global pointer to the last logger registered, so every
    instance's messages go to the most recent callbacks, whatever the instance was given; and
    pythonfmu 0.7.0's binary goes on calling the callbacks of an earlier instance after it was
    freed. Callbacks made per run (as simulate_fmu makes them for a custom logger) are then called
    after Python freed them.
    Reproduction: ``fmpy.simulate_fmu(fmu, logger=print)`` then ``fmpy.simulate_fmu(fmu)`` with a
    refused step (something logs): segmentation fault.
    Upstream: not reported yet (fmpy: one proxy logger per callbacks structure would do;
    pythonfmu: the logger outlives its instance). Called by ``wcr.fmi.runner`` (its first ``log``
    wins). The callbacks are registered without the proxy, so later ``simulate_fmu(logger=...)``
    calls cannot redirect them; ``log`` receives the message as the FMU passed it (the
    project's FMUs log their text verbatim, with every ``%`` doubled, and pass no arguments).
    """
    global _callbacks
    if _callbacks is None:
        from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        _callbacks = callbacks
    return _callbacks


# Not a function (the check runs where the project reads an FMU's model description, before fmpy
# is handed the FMU): fmpy 0.3.32 loads a library from outside the FMU when the FMU names one.
# Symptom: an FMU whose <CoSimulation modelIdentifier="/tmp/x/outside"> (or "../../../x/outside")
# runs /tmp/x/outside.so: simulate_fmu, FMU2Slave and the SSP runner load a library that is not in
# the archive, with the master's rights.
# Cause: fmpy.fmi1._FMU.__init__ (FMU2Slave's base) joins modelIdentifier to
# <unzipDirectory>/binaries/<platform> with os.path.join, unchecked: an absolute identifier
# replaces the folder, '..' leaves it. FMI 2.0 says the identifier is a C name.
# Reproduction: copy any FMI 2.0 binary (the robot's) to /tmp/x/outside.so; write an FMU of a
# modelDescription.xml with modelIdentifier="/tmp/x/outside" and one file under binaries/linux64/
# (fmpy changes into that folder); ``FMU2Slave(guid=..., unzipDirectory=fmpy.extract(fmu),
# modelIdentifier=md.coSimulation.modelIdentifier)``: /proc/self/maps lists /tmp/x/outside.so.
# Upstream: not reported yet (fix: refuse an identifier that is no C name before the join).
# Workaround: ``wcr.fmi.runner.model_identifier_problem`` refuses an identifier that is no C name,
# and one whose binaries/<platform>/<identifier>.so the FMU lacks; it is called by
# ``wcr.fmi.runner.check_fmu`` (wcr simulate --fmu, a user's own FMU of a wcr cosim DIR folder:
# wcr.cosim.mission) and by ``wcr.cosim.master`` for every component of an SSP (both masters),
# before fmpy is given the FMU. Tests: tests/test_user_inputs_generated.py.


# --- fmpy 0.3.32: simulate_ssp ----------------------------------------------------------
# The four below are used together by ``wcr.cosim.fmpy_ssp.simulate``. The three context
# managers replace a function of fmpy.ssp.simulation (which simulate_ssp looks up at each call)
# while they are open, so they are not for two threads running simulate_ssp at once.


def _fmpy_connections(component):
    """The (start connector, end connector) pairs of the whole system ``component`` is in."""
    root = component
    while getattr(root, "parent", None) is not None:
        root = root.parent
    return _ssd_connections(root)


def _ssd_connections(system, connectors=None):
    """(source, sink) connector pairs of the connections ``system`` and its subsystems declare,
    in the order of fmpy's ``get_connections`` (the system's output connectors, then each
    element's input connectors, then the subsystems'), but only for connectors that a connection
    names (see :func:`fmpy_ssp_unconnected_inputs`)."""
    from fmpy.ssp.ssd import System, build_path, find_connectors
    if connectors is None:
        connectors = {build_path(c): c for c in find_connectors(system)}
    base = build_path(system)

    def source(element, name):
        for c in system.connections:
            if (c.endElement, c.endConnector) == (element, name):
                other = (c.startElement, c.startConnector)
            elif (c.startElement, c.startConnector) == (element, name):
                other = (c.endElement, c.endConnector)
            else:
                continue
            return connectors.get(base + ("" if other[0] is None else "." + other[0]) + "." + other[1])
        return None

    pairs = [(source(None, c.name), c) for c in system.connectors if c.kind == "output"]
    pairs += [(source(e.name, c.name), c) for e in system.elements for c in e.connectors if c.kind == "input"]
    pairs = [(a, b) for a, b in pairs if a is not None]
    for element in system.elements:
        if isinstance(element, System):
            pairs += _ssd_connections(element, connectors)
    return pairs


@contextmanager
def fmpy_ssp_unconnected_inputs():
    """While open, fmpy's simulate_ssp leaves an input that no connection reaches unconnected.

    Symptom: ``simulate_ssp`` feeds an input connector that no connection names with the source
    of the input connector declared before it: the robot's external force F_dX, F_dY followed
    the adhesion controller's F_a (51-80 N), and the mission's robot, meant to climb to
    X = 0.183 m in 2 s, slid off to X = 48.6 m. An unconnected first input raises
    UnboundLocalError instead.
    Cause: ``fmpy.ssp.ssd.get_connections`` looks for each input's connection in a loop and, when
    none matches, uses the start path the loop left from the input before (it never checks that
    it found one).
    Reproduction: ``get_connections(read_ssd(ssp).system)`` of the mission's SSP
    (``wcr.cosim.mission.write()``) pairs ``adhesion.F_a`` with ``robot.F_dX`` and ``robot.F_dY``.
    Upstream: not reported yet; fix: skip an input connector that has no connection. Here
    simulate_ssp's ``get_connections`` is :func:`_ssd_connections`, which pairs only the
    connectors a connection names; with :func:`fmpy_ssp_exchange_after_initialisation` an
    unconnected input then keeps its value after initialisation (its start value) instead of
    simulate_ssp's 0.
    """
    import fmpy.ssp.simulation as simulation
    original = simulation.get_connections
    simulation.get_connections = _ssd_connections
    try:
        yield
    finally:
        simulation.get_connections = original


@contextmanager
def fmpy_ssp_exchange_after_initialisation():
    """While open, fmpy's simulate_ssp feeds the first step with the outputs after initialisation.

    Symptom: ``fmpy.ssp.simulation.simulate_ssp`` gives every input 0 in the first step: the robot
    refuses it ("F_a = 0 N: the adhesion force must be positive") and the controllers start from
    zero measurements (issue 14).
    Cause: simulate_ssp sets every connector's value to 0.0, instantiates and initialises the
    FMUs, and applies the connections only after every component has stepped; it never reads the
    outputs after initialisation. SSP 1.0 connectors carry no start value, so nothing an SSP can
    say changes that first step.
    Reproduction: ``simulate_ssp`` of an SSP whose FMU refuses an input of 0 at t = 0 (the
    mission, tests/test_mission.py), or of one whose outputs are not 0 after initialisation:
    their first step gets 0 instead.
    Upstream: not reported yet; fix: after instantiating all components, read their outputs and
    apply the connections once before the loop (as libcosim and the project's master do). Here
    fmpy's ``instantiate_fmu`` is wrapped: when a component is initialised, its output
    connectors take its outputs and each connector they are connected to (through systems too)
    takes the value, where the first step reads it.
    """
    import fmpy.ssp.simulation as simulation
    original = simulation.instantiate_fmu

    def instantiate_fmu(component, *args, **kwargs):
        original(component, *args, **kwargs)
        pairs = _fmpy_connections(component)

        def feed(start, value):
            for a, b in pairs:
                if a is start:
                    b.value = value
                    feed(b, value)
        fed = {id(b) for _, b in pairs}
        for connector in component.connectors:
            if connector.kind == "output":
                connector.value = simulation.get_value(component, connector.name)
                feed(connector, connector.value)
            elif connector.kind == "input" and id(connector) not in fed:
                # unconnected: keep the value it has after initialisation, not simulate_ssp's 0
                connector.value = simulation.get_value(component, connector.name)

    simulation.instantiate_fmu = instantiate_fmu
    try:
        yield
    finally:
        simulation.instantiate_fmu = original


@contextmanager
def fmpy_ssp_parameter_text():
    """While open, fmpy's simulate_ssp applies a parameter set's String and Boolean values.

    Symptom: ``simulate_ssp(ssp, parameter_set=read_ssv(...))`` fails at a String parameter
    ("Unsupported type: String": the guide's ``waypoints``), and applies a Boolean "false" as
    true.
    Cause: ``set_parameters`` hands each value as read from the .ssv (text) to ``set_value``,
    which is written for connector values (numbers): it has no String case and sets a Boolean to
    ``value != 0.0``, true for the text "false".
    Reproduction: ``simulate_ssp`` with a ParameterSet holding a String or a Boolean "false".
    Upstream: not reported yet; fix: convert by ``parameter.type`` in set_parameters. Here
    ``set_value`` is wrapped: a String variable is set with setString, a Boolean given as text
    from "true"/"1" or "false"/"0" (anything else is refused with its name); all else goes to
    fmpy's own.
    """
    import fmpy.ssp.simulation as simulation
    original = simulation.set_value

    def set_value(component, name, value):
        variable = component.variables[name]
        if variable.type == "String":
            component.fmu.setString([variable.valueReference], [str(value)])
        elif variable.type == "Boolean" and isinstance(value, str):
            if value.strip().lower() not in ("true", "1", "false", "0"):
                raise ValueError(f"{component.name}.{name} = {value!r}: a Boolean is true, false, 1 or 0")
            component.fmu.setBoolean([variable.valueReference], [value.strip().lower() in ("true", "1")])
        else:
            original(component, name, value)

    simulation.set_value = set_value
    try:
        yield
    finally:
        simulation.set_value = original


@contextmanager
def fmpy_ssp_temporary_folders(folder):
    """While fmpy's simulate_ssp runs, every temporary folder it makes lands in ``folder`` (the
    caller's own, removed by it whatever happens).

    Symptom: every ``wcr cosim --master fmpy`` run that failed (a parameter the robot refuses,
    ``--set robot.psi_start=2``) or was interrupted (Ctrl-C) left five folders in $TMPDIR,
    about 7 MB: the unpacked SSP and its four FMUs (red team 12).
    Cause: simulate_ssp extracts the SSP and each FMU with ``fmpy.extract`` into
    ``tempfile.mkdtemp()`` folders and removes them only at the end of a run that succeeded.
    Reproduction: ``simulate_ssp`` of an SSP whose FMU refuses its initialisation; list $TMPDIR.
    Workaround: ``tempfile.tempdir`` points into ``folder`` for the call (process-wide: the
    co-simulation runs in the main thread, and nothing else of wcr makes temporary files then).
    Upstream: not reported yet; fix: ``try``/``finally`` around its run.
    Used by ``wcr.cosim.fmpy_ssp.simulate``.
    """
    import tempfile
    inside = os.path.join(str(folder), "fmpy")
    os.makedirs(inside, mode=0o700, exist_ok=True)
    previous = tempfile.tempdir
    tempfile.tempdir = inside
    try:
        yield inside
    finally:
        tempfile.tempdir = previous


def fmpy_ssp_on_the_step_grid(simulate_ssp, ssp: str, start_time: float, stop_time: float, step: float, **kwargs):
    """fmpy's simulate_ssp over exactly round((stop - start) / step) steps, each row labelled with
    the time its values belong to.

    Symptom: simulate_ssp's result labels each row with the time at the start of the step whose
    end values it holds (its first row, "t = 0", holds the values at t = h; the values at the
    start are in no row), and it can take one step past the stop time (0 to 10 s at 10 ms:
    1,001 steps, the last to 10.01 s).
    Cause: its loop records ``time`` after the step and before ``time += step_size``, and
    compares that accumulated sum with the stop time.
    Reproduction: ``simulate_ssp(ssp, stop_time=10, step_size=0.01)``: 1,001 rows, the first at
    0.0, the last at 9.99999999999983.
    Upstream: not reported yet; fix: record ``time + step_size``, count the steps. Here the stop
    time given to fmpy is half a step short of the wanted one (fmpy then takes exactly the steps
    wanted) and the time column is replaced by start + k h, k = 1, 2, ...
    """
    import numpy as np
    n = int(round((stop_time - start_time) / step))
    result = simulate_ssp(ssp, start_time=start_time, stop_time=start_time + (n - 0.5) * step,
                          step_size=step, **kwargs)
    result = result.copy()
    result["time"] = start_time + step * np.arange(1, len(result) + 1)
    return result


# --- pythonfmu 0.7.0 and fmpy: resource locations ------------------------------------------

def _uri_safe(folder: str) -> bool:
    """True if pythonfmu 0.7.0 reads ``folder``'s file URI (as fmpy writes it) back as ``folder``:
    it undoes only ``%20``."""
    uri = Path(folder, "resources").absolute().as_uri()
    return uri.replace("%20", " ")[len("file://"):] == str(Path(folder, "resources").absolute())


def uri_safe_temporary_folder(prefix: str) -> str:
    """A new temporary folder whose path pythonfmu reads correctly from its file URI.

    Symptom: fmi2Instantiate segfaults when the FMU is unpacked under a path with characters
    that a file URI percent-encodes (``ü + # % = , @``, e.g. ``TMPDIR=/tmp/Düsseldorf``).
    Cause: fmpy passes ``Path(...).as_uri()`` as fmuResourceLocation (correctly percent-encoded);
    pythonfmu 0.7.0's fmi2Instantiate undoes only ``%20`` and cuts ``file://``, so it looks for
    the slave script in a folder that does not exist, and its error path crashes.
    Reproduction: ``TMPDIR=$(mktemp -d)/ü python -c "import fmpy; fmpy.simulate_fmu('X.fmu')"``
    for any pythonfmu 0.7.0 FMU.
    Upstream: not reported yet (a full percent-decoding of the URI fixes it). The project's runners
    (``wcr.fmi.runner.unpack``: wcr simulate, the co-simulation master, sweeps) unpack into a folder
    from here: under the system's temporary folder if its path is safe, else under the first safe
    one of /tmp, /var/tmp and the working directory.
    """
    import tempfile
    for base in (tempfile.gettempdir(), "/tmp", "/var/tmp", "."):
        if os.path.isdir(base) and os.access(base, os.W_OK) and _uri_safe(os.path.abspath(base)):
            folder = tempfile.mkdtemp(prefix=prefix, dir=os.path.abspath(base))
            if _uri_safe(folder):
                return folder
    raise OSError("no writable temporary folder whose path pythonfmu can read from a file URI "
                  "(it decodes only %20): set TMPDIR to a plain ASCII path")


# --- Dask distributed ----------------------------------------------------------------------

#: LocalCluster keyword arguments for a cluster with no dashboard whose scheduler does not take
#: port 8787.
#:
#: Symptom: ``wcr sweep`` printed "UserWarning: Port 8787 is already in use. Perhaps you already
#: have a cluster running? Hosting the HTTP server on port ... instead" (four lines on stderr)
#: when another Dask cluster (a user's, or a second sweep) held the port, although the cluster is
#: made with ``dashboard_address=None``.
#: Cause: distributed 2026.11 turns the dashboard off with None but still starts the scheduler's
#: HTTP server (its health and metrics routes) on the default port 8787 and warns when it is taken.
#: Reproduction: hold port 8787 (a listening socket), then ``LocalCluster(n_workers=1,
#: dashboard_address=None)`` in a ``__main__`` script: the warning. An explicit ``":0"`` for the
#: scheduler alone (``scheduler_kwargs``) takes a free port, silently, and keeps the dashboard off.
#: Upstream: by design (the HTTP server is not the dashboard); no option to turn it off.
#: Used by ``wcr.studies.sweep.run_study``.
DASK_HTTP_PORT = {"dashboard_address": None, "scheduler_kwargs": {"dashboard_address": ":0"}}


def _the_data(data):
    """A task that gives back its argument (see :func:`dask_data_that_survives_its_holder`)."""
    return data


def dask_data_that_survives_its_holder(client, data, key: str):
    """A future for ``data`` on the workers that Dask makes again when every worker holding it dies.

    Symptom: in a sweep whose worker was killed (the CI of 2026-12-21, on a LocalCluster with
    Dask's defaults), every batch still to run came back as ``FutureCancelledError:
    monte-carlo-4-5-... cancelled for reason: already forgotten``.
    Cause: the FMU was ``Client.scatter(data, broadcast=True)``. The Active Memory Manager (on by
    default) runs ReduceReplicas every 2 s and keeps one copy of data nobody waits on; scattered
    data has no task that could make it again, so it is "forgotten" with the worker holding that
    copy, and so is every task that needs it.
    Reproduction: ``LocalCluster(n_workers=2)``, ``f = client.scatter(b"x" * 800000,
    broadcast=True)``: ``client.who_has(f)`` lists 2 workers, one 1-2 s later; kill that worker's
    process and a task on ``f`` is cancelled (tests/test_sweeps.py kills the FMU's holders).
    Workaround: the data is the argument of a task (its bytes travel in the task, which the
    scheduler keeps), so a lost result is computed again on a live worker. Tasks that need it
    fetch it from a worker that holds it, as they fetched the scattered copy.
    Upstream: documented in ``Client.scatter`` (broadcast needs ReduceReplicas off, and a
    cluster a user runs may have it on); dask/distributed #3149 (scatter is not resilient to a
    worker's death) and PR #8796 (to warn) are open.
    The scheduler holds the bytes (in the task) for as long as the future lives: one FMU per
    study. Dask's client warns of a "large graph" above 10 MB; the bytes are meant to travel so,
    and a user's large FMU says nothing on stderr: the threshold is raised for this submission.
    Used by ``wcr.studies.sweep.run_study``.
    """
    import dask
    with dask.config.set({"distributed.admin.large-graph-warning-threshold": f"{len(data) + (10 << 20)}B"}):
        return client.submit(_the_data, data, key=key, pure=False)       # (checked in the call)


# --- SciPy ---------------------------------------------------------------------------------


def lsoda_single_step(ode, t_bound: float) -> None:
    """One internal step of SciPy's ``ode`` with LSODA (itask 2), updating ``ode``'s y and t.

    Symptom: ``ode.integrate(t, step=True)`` raises for LSODA ("step=True not supported").
    Cause: SciPy's ``ode`` offers single steps only for vode; its LSODA wrapper has the step method.
    Reproduction: ``scipy.integrate.ode(f).set_integrator("lsoda").integrate(1.0, step=True)``.
    Upstream: a known limitation of the legacy ``ode`` interface (solve_ivp's LSODA has no exact
    state save). Called by ``wcr.solver.solvers.LsodaSolver``.
    """
    ode._y, ode.t = ode._integrator.step(ode.f, ode.jac or (lambda: None), ode._y, ode.t, t_bound,
                                         ode.f_params, ode.jac_params)


def scipy_radau_warm_restart(solver, t0: float, y0, atol) -> None:
    """Restart SciPy's ``Radau`` from (t0, y0) keeping its step size and Jacobian as guesses.

    Symptom: a new ``Radau`` per input change (every communication step in a closed loop) costs a
    first-step search and a Jacobian each time: several times slower than going on.
    Cause: ``OdeSolver`` has no public way to change the state of a running solver.
    Reproduction: time ``Radau(f, t, y, ...)`` made anew at every 10 ms against one solver.
    Upstream: no API exists (a design choice of solve_ivp). The private attributes set here are
    those of SciPy 1.9-1.17. Called by ``wcr.solver.solvers.ScipyRadauSolver``.
    """
    solver.t = float(t0)
    solver.y = y0
    solver.f = solver.fun(solver.t, solver.y)
    solver.t_old = None
    solver.sol = None
    solver.h_abs_old = None
    solver.error_norm_old = None
    solver.LU_real = solver.LU_complex = None
    solver.current_jac = False
    solver.atol = atol


# --- pythonfmu3 0.3.4 (the FMI 3.0 FMU, wcr/fmi/fmi3_slave.py) -------------------------------

def pythonfmu3_flags(root) -> None:
    """Write the capability flags of an FMI 3.0 modelDescription ``root`` (an ElementTree
    element) as the FMU has them.

    Symptom: pythonfmu3 writes canHandleVariableCommunicationStepSize (CoSimulation) and
    needsCompletedIntegratorStep (ModelExchange) with the value of the last common option
    (canSerializeFMUState), whatever was asked.
    Cause: Fmi3SlaveBase.to_xml loops over FMI3_MODEL_OPTIONS_COSIM/_MX with ``value`` left over
    from the previous loop (``options_cs[option.name] = str(value).lower()``).
    Reproduction: build any pythonfmu3 0.3.4 FMU without canSerializeFMUState: the co-simulation
    element says canHandleVariableCommunicationStepSize="false".
    Upstream: not reported yet. Called by wcr.fmi.build.fmi3_model_description.
    """
    cs = root.find("CoSimulation")
    if cs is not None:
        cs.set("canHandleVariableCommunicationStepSize", "true")
    me = root.find("ModelExchange")
    if me is not None:
        # pythonfmu3's fmi3CompletedIntegratorStep never calls Python (it answers OK): the model
        # needs no call there.
        me.set("needsCompletedIntegratorStep", "false")


# Not a function: pythonfmu3 0.3.4 finds the slave class by a regular expression over the
# script's text (builder.get_class_name and the C findClassName: ``class X(... Fmi3Slave[Base]
# ...)``), so a class deriving from a class of another module is not found ("Unable to find class
# extending Fmi3SlaveBase!") unless Fmi3SlaveBase is written among its bases. The workaround is in
# fmu_src/wcr_robot_fmi3_slave.py (the bases list names it). Reproduction: a script with
# ``class M(other.Slave):``. Upstream: not reported yet.

# Not a function: pythonfmu3 0.3.4 reports every Python exception that leaves a callback as
# fmi3Fatal ("Fatal py exception encountered"), and only doStep can return another status
# (Fmi3StepResult.status). So wcr/fmi/fmi3_slave.py lets nothing out of a callback, and a refused
# call changes nothing and keeps the reason in ``message``; the FMI 3.0 guard (fmi3_guard below,
# P4 and P6) returns fmi3Error at that call, and without the guard the next doStep is refused
# (Discard). Reproduction: set a parameter outside its range through pythonfmu3's own
# set_float64 of a slave that raises. Upstream: not reported yet.


class Pythonfmu3DiscreteStates:
    """What update_discrete_states of a pythonfmu3 0.3.4 slave returns, with the attribute names
    its C code reads.

    Symptom: fmi3UpdateDiscreteStates leaves discreteStatesNeedUpdate and
    nominalsOfContinuousStatesChanged as the host passed them in: a host that starts them at true
    (the Reference-FMUs' fmusim) repeats the call for ever at the first event iteration.
    Cause: the C code (PySlaveInstance::UpdateDiscreteStates) reads ``discreteStatesNeedUpdate``
    and ``nominalContinuousStatesChanged``, but pythonfmu3's Fmi3UpdateDiscreteStatesResult spells
    them ``discreteStateNeedUpdate`` and ``nominalsOfContinuousStatesChanged``, so neither is ever
    written.
    Reproduction: ``fmusim --interface-type me`` of a pythonfmu3 ME FMU whose update_discrete_states
    returns Fmi3UpdateDiscreteStatesResult(): it never leaves initialisation (666 530 calls of
    fmi3UpdateDiscreteStates in 30 s, each answered discreteStatesNeedUpdate=1).
    Upstream: not reported yet. Used by wcr/fmi/fmi3_slave.py.
    """
    __slots__ = ("discreteStatesNeedUpdate", "terminateSimulation", "nominalContinuousStatesChanged",
                 "valuesOfContinuousStatesChanged", "nextEventTimeDefined", "nextEventTime")

    def __init__(self, terminate: bool = False):
        self.discreteStatesNeedUpdate = False
        self.terminateSimulation = bool(terminate)
        self.nominalContinuousStatesChanged = False
        self.valuesOfContinuousStatesChanged = False
        self.nextEventTimeDefined = False
        self.nextEventTime = 0.0


# Not a function: fmusim of the Reference-FMUs (0.0.39) does not restart CVODE at an input event
# (FMI3MESimulation.c resets the solver only if the FMU reports nominals or values of its states
# changed), and CVODE has then already integrated past the event with the old inputs: the step of
# the input is lost. Symptom: Case 1 (torque -0.5 N.m from 7.5 s) by `fmusim --interface-type me`
# ended at X(20 s) = 0.598 m, fmpy's CVODE and the FMI 2.0 FMU at -1.443 m. Workaround
# (wcr/fmi/fmi3_slave.py, update_discrete_states): where the inputs changed since the last event
# the FMU reports valuesOfContinuousStatesChanged (the states are unchanged: re-reading them is
# harmless), so every host restarts its solver. Reproduction: fmusim --interface-type me
# --input-file examples/case1_input.csv on a build without it. Upstream: not reported yet.


# --- pythonfmu3 0.3.4: what only C can fix (fmu_src/fmi3_guard.c) ---------------------------

#: The C source of the FMI 3.0 guard (in the slave scripts' folder, fmu_src/).
FMI3_GUARD_SOURCE = "fmi3_guard.c"
#: The platform folder of FMI 3.0 binaries on Linux.
FMI3_PLATFORM = "x86_64-linux"


def fmi3_guard(resources, model_identifier: str):
    r"""The FMI 3.0 guard the FMU's binary is (a :class:`Guard`), or None if the binary is
    pythonfmu3's own (a build without a C compiler, or the slave class made in Python).

    The build (``wcr.fmi.build.add_fmi3_guard``) compiles fmu_src/fmi3_guard.c into
    ``binaries/x86_64-linux/<modelIdentifier>.so`` and renames pythonfmu3's binary to
    ``<modelIdentifier>_pythonfmu.so``, which the guard loads from its own folder. Found with
    RTLD_NOLOAD when the slave is made (inside the guard's instantiation); ``Guard.refuse`` acts
    on the call in progress on the calling thread (pythonfmu3, like pythonfmu, runs the slave's
    Python on the caller's thread under PyGILState_Ensure).

    The defects of pythonfmu3 0.3.4's binary (the C++ of pythonfmu-export/src, shipped in the
    FMU's sources/) the guard answers, each measured with tests/fmi3_probe.c on the FMU built
    without the guard (tests/test_fmi3_guard.py runs both builds, each scenario in a child
    process; exit statuses 139 = SIGSEGV, 134 = abort). None is reported upstream yet; the
    reproductions are written to be filed as they are (docs/reliability.md):

    * P1. Symptom: a call through the handle of a freed instance segfaults the host (after
      ``fmi3FreeInstance(a)``, ``fmi3InstantiateCoSimulation`` of b, ``fmi3SetFloat64(a, ...)``:
      exit 139). Cause: the instance handle is the C++ object's address, deleted at free and
      used unchecked. Reproduction: ``fmi3_probe DIR TOKEN freed_handle``. Guard: handles are
      numbers (a 64-bit counter, never re-used) looked up at every call; a stale one gets
      fmi3Error and touches nothing (b is untouched: its torque stays as set).
    * P2. Symptom: a NULL instance segfaults every function (``null_instance``: 139). Cause:
      no check. Guard: fmi3Error (fmi3FreeInstance(NULL) does nothing).
    * P3. Symptom: fmi3GetFloat32 (and every Int8..UInt32 getter/setter, Binary, Clock,
      variable dependencies, interval/shift functions, fmi3EvaluateDiscreteStates,
      fmi3ActivateModelPartition) and fmi3InstantiateScheduledExecution abort the host
      (``terminate called after throwing an instance of 'std::logic_error'``, exit 134).
      Cause: their bodies ``throw std::logic_error`` out of ``extern "C"`` functions.
      Reproduction: ``not_implemented``, ``scheduled_execution``. Guard: each refused with
      fmi3Error (NULL for the instantiation) and a message naming what the FMU lacks.
    * P4. Symptom: after a Python exception (any, e.g. ``fmi3GetInt32`` of a Float64 variable:
      pythonfmu3's own ``get_int32`` raises TypeError) the call returns fmi3Fatal, and the
      instance goes on answering fmi3OK. Cause: ``handle_py_exception`` runs ``cleanPyObject``,
      which releases the slave's class, instance and log queue without clearing the pointers;
      every later call uses released objects and fmi3FreeInstance releases them again (the
      class's count, shared by every instance of the FMU, ends one short). Reproduction:
      ``python_exception`` (get_after 0). Guard: the types the FMU has no variables of are
      refused before Python (no exception), and a fmi3Fatal from pythonfmu3 locks the instance:
      every later call but fmi3FreeInstance is refused, and pythonfmu3's instance is not freed
      again (leaked rather than released twice). wcr/fmi/fmi3_slave.py lets no exception out.
    * P5. Symptom: calls FMI 3.0's state machine forbids return fmi3OK: doStep in
      initialisation mode or after fmi3Terminate (refused by the slave only as Discard),
      fmi3EnterInitializationMode twice, fmi3ExitInitializationMode twice, model-exchange
      functions on a co-simulation instance (fmi3GetContinuousStateDerivatives: OK with
      nothing written), fmi3EnterConfigurationMode with no structural parameter, setters after
      fmi3Terminate. Cause: pythonfmu3's Component::state is written by a few functions and read
      by none. Reproduction: ``wrong_state``. Guard: the state (Instantiated, Initialization,
      Event, Continuous-Time, Step, Terminated) and the interface are kept per instance and a
      call outside its states is refused with fmi3Error naming the state (the states each call
      is allowed in follow the FMI 3.0 standard's tables, as the Reference FMUs' masks do).
    * P6. Symptom: a setter that the slave refuses (a mass of -1 kg, a torque of 1e9 N.m, a fixed
      parameter after initialisation) returns fmi3OK; so do refused
      fmi3ExitInitializationMode and fmi3SetFMUState. Cause: pythonfmu3 maps only doStep's
      result to a status. Reproduction: ``setter_refused``. Guard: the slave reports the
      refusal (``Guard.refuse``), the call returns fmi3Error, nothing is kept for the next
      doStep (without the guard the slave still refuses that doStep with Discard).
    * P7. Symptom: any instantiationToken is accepted (NULL too). Cause: ignored. Guard:
      compared with the modelDescription.xml's; another one is refused (NULL) naming both.
    * P8. Symptom: fmi3SetFMUState(NULL) returns fmi3Fatal, a pointer that is no state
      segfaults (``state_garbage``: 139), a freed state's pointer is read (``state_freed``).
      Cause: the state is a ``PyObject*`` used unchecked. Guard: states are numbered handles of
      the instance that made them; anything else gets fmi3Error.
    * P9. Symptom: a non-UTF-8 or NULL instance name segfaults the instantiation (``bad_name``),
      so does a NULL logMessage at the first message (``no_logger``; FMI 3.0 allows NULL), and
      NULL arrays (fmi3SetDebugLogging's categories, fmi3GetNumberOfContinuousStates' result,
      a getter's values: ``null_arguments``). Cause: unchecked ``Py_BuildValue``, a logger
      called unchecked, no argument checks. Guard: refused with fmi3Error (NULL) and a message
      (the name's bad bytes as \xNN); messages go to the master's logger only if it has one.
    * P10. Symptom: a resource path that is no FMU's resources folder (``/tmp/``) makes the
      instantiation fail, and the host then hangs at exit (killed after 60 s). Cause: after
      ``Unable to find class extending Fmi3SlaveBase!`` the constructor throws without releasing
      the GIL it took, and Py_Finalize at exit waits for it. Also: pythonfmu3 turns every
      ``%20`` of the path into a space and cuts ``file://`` wherever it occurs. Reproduction:
      ``odd_resources``. Guard: the path must hold slavemodule.txt and the module it names, and
      contain neither ``%20`` nor ``file://``; a file URI is decoded in full first.
    * P11. Symptom: fmi3GetFMUState into an existing state leaks the old one (6.6 KB per call
      with the robot), and fmi3FreeFMUState leaves ``*state`` as it was. Cause: the new
      ``PyObject*`` is assigned over the old; FreeFMUState does not clear the pointer.
      Reproduction: ``state_reuse`` (reused_same_handle 0, freed_is_null 0). Guard: the state
      passed in is re-used (its inner state freed), and set to NULL when freed.
    * P12. Symptom: fmi3SerializeFMUState with the master's buffer size copies that many bytes
      out of the Python bytes object (a 1 MB buffer for a 6.6 KB state: 1,040,477 bytes of the
      process's heap written into it), and with a NULL buffer segfaults. Cause: the copy loop
      runs to ``size``, not to the state's length; no NULL check. Reproduction:
      ``serialize_sizes``. Guard: exactly the state's bytes are written; a smaller or NULL
      buffer is refused.
    * P13. Symptom: nValues other than nValueReferences (every variable is a scalar) returns
      fmi3OK with a Python error left set (``PyList_GetItem`` past the end); Latin-1 bytes in
      fmi3SetString return fmi3Fatal (P4 follows). Reproduction: ``values_count``,
      ``latin1_string``. Guard: refused with fmi3Error before anything is forwarded (nValues
      must be the variables' elements: the guide's Float64 array waypoint_table counts 96, the
      build's -DWCR_ARRAY_VR/-DWCR_ARRAY_SIZE; the robot has scalars only).
    * P14. Symptom: fmi3DoStep never writes ``*eventHandlingNeeded`` and ``*earlyReturn``, and
      ``*terminateSimulation`` only if the slave's result has the attribute; the host reads
      what it passed in. Guard: every output flag is written (false where the FMU has no such
      event), ``*lastSuccessfulTime`` too.
    """
    return _attach(_loaded_binary(resources, model_identifier, pythonfmus=False, platform=FMI3_PLATFORM), Guard3)


class Guard3(Guard):
    """The FMI 3.0 guard as the slave sees it: :class:`Guard`'s ``refuse``, and ``restored(phase)``
    telling it the phase an FMU state brought back (fmu_src/fmi3_guard.c, wcr_guard_phase)."""

    PHASES = {"instantiated": 1, "initialisation": 2, "running": 3, "terminated": 4}

    def restored(self, phase: str) -> bool:
        return bool(self._phase(self.PHASES.get(phase, 0)))


def fmi3_end_interpreter_before_extensions(resources, model_identifier: str) -> None:
    """In a host that is not Python, end the interpreter at exit before extension modules' C++
    static destructors have run: pythonfmu3 0.3.4 has pythonfmu 0.7.0's defect (see
    end_interpreter_before_extensions above for symptom, cause and fix), with its binary in
    FMI 3.0's platform folder (``binaries/x86_64-linux/<model>_pythonfmu.so`` behind the guard).

    Symptom (P15): ``env -i fmusim --interface-type me`` of the robot wrote its whole result and
    then segfaulted at exit (139): Py_Finalize, run by pythonfmu3's PyState worker among the
    static destructors, freed SciPy's ``_uarray`` functions after their C++ statics were gone
    (backtrace: ``Function::clear`` in _uarray.cpython-311, from ``PyState::Worker``).
    Reproduction: that command on a build without this call. Upstream: not reported yet.
    The FMI 2.0 entry's registration (_end_at_exit) with the other binary path (an entry of its
    own, so that either can be deleted alone); both share the one per-process record
    (_interpreter_owner).
    Called at the start of an FMI 3.0 FMU (host_env.start_fmi3), and by its slave at instantiation
    and at the end of initialisation (modules imported since are covered by a new
    registration)."""
    if not _python_host():
        _end_at_exit(_loaded_binary(resources, model_identifier, platform=FMI3_PLATFORM))


# Not a function (P16): pythonfmu3 0.3.4 segfaults when the slave script fails to import
# (PySlaveInstance's constructor prints the error with PyErr_Print, which clears it, so
# handle_py_exception sees none and the NULL module is used: exit 139, measured with
# `env -i fmusim` while the script still imported pythonfmu3 before libpython's symbols were
# global: "math.cpython-311 ...so: undefined symbol: PyFloat_Type", then the crash). The
# workaround is in fmu_src/wcr_robot_fmi3_slave.py: its imports sit in a try, and a failure
# defines a slave class whose constructor raises with the reason, which pythonfmu3 reports
# properly (the instantiation returns NULL with the message). Reproduction: a pythonfmu3 FMU
# whose script raises ImportError at import, in any host. Upstream: not reported yet.
