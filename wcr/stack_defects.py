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
import sys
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


_pinned_binaries: dict = {}


def pin_own_binary(resources, model_identifier: str) -> None:
    """Keep an FMU's binary loaded for the life of the process.

    Symptom: after a master unloads the FMU (fmpy's freeLibrary at the end of simulate_fmu,
    libcosim), the host segfaults at some later point, typically at the next instances.
    Cause: pythonfmu 0.7.0's binary starts a worker thread (its PyState) that outlives the
    library's unloading and then runs unmapped code.
    Reproduction: ``fmpy.simulate_fmu`` of a pythonfmu FMU, then instantiate another FMU in the
    same process and step it for a while.
    Upstream: not reported yet. Holding one more reference to the library prevents the unload;
    the cost is one mapping per distinct unpacked copy of the FMU. Called by ``TableSlave``.
    """
    if not resources or not sys.platform.startswith("linux"):
        return
    binary = Path(resources).parent / "binaries" / "linux64" / f"{model_identifier}.so"
    key = str(binary.resolve())
    if key not in _pinned_binaries and binary.exists():
        try:
            _pinned_binaries[key] = ctypes.CDLL(key)
        except OSError:
            pass


_exit_guard_installed = False


def install_exit_guard() -> None:
    """End a Python host with its real exit status before pythonfmu's C++ teardown runs.

    Symptom: a Python host (the fmpy command line) aborts after all work is done ("corrupted
    double-linked list", exit status 134).
    Cause: pythonfmu 0.7.0's library keeps a static shared_ptr (pyState) that the C++ runtime
    destroys among the exit handlers; its unload hook then assigns to it again and writes to the
    freed control block.
    Reproduction: ``fmpy simulate`` of any pythonfmu 0.7.0 FMU, repeated until the heap layout
    makes it abort (seen in a few runs of ten).
    Upstream: not reported yet. Once Python has finalised (the atexit callback registered here runs
    during that), C stdio is flushed and an on_exit handler ends the process with its status.
    C hosts never run Python's atexit, so they are not affected. Called once by ``TableSlave``.
    """
    global _exit_guard_installed
    if _exit_guard_installed or not sys.platform.startswith("linux"):
        return
    _exit_guard_installed = True
    import atexit

    def register_exit():
        try:
            libc = ctypes.CDLL(None)
            libc.fflush(None)
            handler = ctypes.cast(libc._exit, ctypes.c_void_p)
            libc.on_exit(handler, None)
        except (AttributeError, OSError):
            pass

    atexit.register(register_exit)


def build_in_child_process(script: Path, dest: Path, project_dir: Path) -> None:
    """Run pythonfmu's builder in a child process.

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
            "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], project_files=[sys.argv[3]], "
            "canGetAndSetFMUstate=True, canSerializeFMUstate=True)")
    done = subprocess.run([sys.executable, "-c", code, str(script), str(dest), str(project_dir)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"pythonfmu could not build {Path(dest).name}:\n{done.stderr[-3000:]}")


# Not a function: pythonfmu 0.7.0 re-runs a slave script at every instantiation with the __file__
# of the first import, whose folder the master may have deleted since (symptom: "module
# 'wcr_robot_slave' has no attribute ''" at a later instantiation). The workaround must run before
# the FMU's package can be imported, so it is the `if CORE in sys.modules` branch at the top of
# fmu_src/wcr_robot_slave.py, which touches its folder only on the first import. Reproduction:
# two fmpy.simulate_fmu runs of the robot FMU in one process. Upstream: not reported yet.


# --- fmpy ----------------------------------------------------------------------------------

_callbacks = None


def process_wide_callbacks(log):
    """fmi2CallbackFunctions whose logger is ``log``, made once per process and never freed.

    Symptom: ``fmpy.simulate_fmu(..., logger=f)`` followed by a later run of a pythonfmu FMU in the
    same process crashes the host.
    Cause: fmpy keeps one global logger pointer in its logging proxy, and pythonfmu 0.7.0's binary
    goes on calling the callbacks of an earlier instance after it was freed; callbacks made per run
    (as simulate_fmu makes them for a custom logger) are called after Python freed them.
    Reproduction: ``fmpy.simulate_fmu(fmu, logger=print)`` then ``fmpy.simulate_fmu(fmu)`` with a
    refused step (something logs).
    Upstream: not reported yet. Called by ``wcr.fmi.runner`` (its first ``log`` wins).
    """
    global _callbacks
    if _callbacks is None:
        from ctypes import byref

        from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
        from fmpy.logging import addLoggerProxy
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(callbacks))
        _callbacks = callbacks
    return _callbacks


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
