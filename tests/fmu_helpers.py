"""Shared helpers for the FMU tests: build once per session, open an FMU2Slave on it."""
import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from wcr.fmi.runner import ensure_robot_fmu


def robot_fmu() -> Path:
    """The robot FMU of this tree (``WCR_TEST_ROBOT_FMU`` names another, e.g. main's build or a
    copy without the guard, to check that a test fails or holds there)."""
    import os
    other = os.environ.get("WCR_TEST_ROBOT_FMU")
    return Path(other) if other else ensure_robot_fmu()


def guarded(fmu) -> bool:
    """True if the FMU's binary is the FMI 2.0 guard (fmu_src/fmi2_guard.c) in front of
    pythonfmu's binary (wcr.fmi.build.add_fmi2_guard)."""
    import zipfile
    with zipfile.ZipFile(fmu) as z:
        return any(n.endswith("_pythonfmu.so") for n in z.namelist())


def unguarded_copy(fmu, dest) -> Path:
    """A copy of ``fmu`` as a build without a C compiler makes it: pythonfmu's binary alone
    (the guard deleted, pythonfmu's binary back under the FMU's name)."""
    import zipfile
    dest = Path(dest)
    with zipfile.ZipFile(fmu) as z:
        members = {n: z.read(n) for n in z.namelist()}
    out = {}
    for name, data in members.items():
        if name.endswith("_pythonfmu.so"):
            out[name.replace("_pythonfmu.so", ".so")] = data
        elif not (name.startswith("binaries/linux64/") and f"{name[:-3]}_pythonfmu.so" in members) \
                and not name.endswith("fmi2_guard.sha256"):
            out[name] = data
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_STORED) as z:
        for name, data in out.items():
            z.writestr(name, data)
    return dest


def slave_object(instance_name: str):
    """The robot's slave object (in this process: pythonfmu runs it in the host's interpreter) of
    the live instance ``instance_name``; give each instance its own name, as a freed one may
    still be alive until the garbage collector runs."""
    import gc
    return next(o for o in gc.get_objects() if type(o).__name__ == "WallClimbingRobot"
                and getattr(o, "instance_name", None) == instance_name)


_kept_callbacks = []      # pythonfmu may call an instance's logger after it was freed


def recording_callbacks(lines: list):
    """fmi2CallbackFunctions whose logger appends each message (its %% undone) to ``lines`` and
    prints it as fmpy's default logger does; kept for the life of the process."""
    from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

    def log(env, name, status, category, message):
        text = message.decode("utf-8", "replace").replace("%%", "%")
        lines.append((int(status), text))
        label = {0: "OK", 1: "WARNING", 2: "DISCARD", 3: "ERROR", 4: "FATAL"}.get(status, status)
        print(f"[{label}] {text}", flush=True)

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    _kept_callbacks.append(callbacks)
    return callbacks


class OpenSlave:
    """An instantiated, initialised robot FMU with name-based access (fmpy FMU2Slave)."""

    def __init__(self, fmu=None, start_values=None, instance_name="robot", tolerance=None,
                 initialize=True, logging_on=True, record=False):
        fmu = str(fmu or robot_fmu())
        self.md = read_model_description(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.unzipdir = extract(fmu)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.logged = []          # with ``record``: (status, text) of every message logged
        if record:                # else fmpy's own (printf-style) logger
            self.fmu.instantiate(loggingOn=logging_on, callbacks=recording_callbacks(self.logged))
        else:
            self.fmu.instantiate(loggingOn=logging_on)
        self.fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (start_values or {}).items():
            self.set(name, value)
        self.time = 0.0
        self.init_status = None   # of exitInitializationMode: 0, or the status it was refused with
        if initialize:
            from fmpy.fmi1 import FMICallException
            try:
                self.fmu.exitInitializationMode()
                self.init_status = 0
            except FMICallException as exc:     # refused start values: the FMU is in its error state
                self.init_status = int(exc.status)

    def set(self, name, value):
        if isinstance(value, bool):
            self.fmu.setBoolean([self.vr[name]], [value])
        else:
            self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, *names):
        values = self.fmu.getReal([self.vr[n] for n in names])
        return values[0] if len(names) == 1 else values

    def message(self):
        return self.fmu.getString([self.vr["message"]])[0].decode()

    def step(self, h):
        status = self.fmu.doStep(self.time, h)
        self.time += h
        return status

    def close(self):
        from fmpy.fmi1 import FMICallException
        try:
            self.fmu.terminate()
        except FMICallException:      # refused where FMI 2.0 does not allow it (not initialised)
            pass
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.unzipdir, ignore_errors=True)


def with_archive_changed(fmu, dest, change) -> Path:
    """A copy of the robot FMU ``fmu`` at ``dest`` in which ``change(inner, script)`` changed its
    sources archive: ``inner`` its members ({path below the package: bytes}: the sources, the
    compiled model, pythonfmu's package), ``script`` the slave script's text (the new text is
    returned, or None to keep it); the archive is then packed as the build packs it and its new
    SHA-256 written into the script, as a build would: the copy is consistent, only what the
    change did differs (the compiled model missing, altered or for another Python)."""
    import hashlib
    import io
    import zipfile
    from wcr.fmi.build import STORED_MEMBER
    with zipfile.ZipFile(fmu) as z:
        members = {n: z.read(n) for n in z.namelist()}
    archive = next(n for n in members if n.startswith("resources/wcr_") and n.endswith(".zip"))
    script_name = f"resources/{members['resources/slavemodule.txt'].decode().strip()}.py"
    with zipfile.ZipFile(io.BytesIO(members[archive])) as z:
        inner = {n: z.read(n) for n in z.namelist()}
    script = members[script_name].decode()
    script = change(inner, script) or script
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for name, data in inner.items():
            z.writestr(name, data, zipfile.ZIP_STORED if name == STORED_MEMBER else zipfile.ZIP_DEFLATED)
    old, new = (hashlib.sha256(d).hexdigest() for d in (members[archive], out.getvalue()))
    assert old in script
    members[archive], members[script_name] = out.getvalue(), script.replace(old, new).encode()
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_STORED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return dest


def compiled_member(inner) -> str:
    """The compiled model's path among a sources archive's members (with_archive_changed)."""
    from wcr.solver import radau
    return next(n for n in inner if n.startswith(f"solver/{radau.EXTENSION}."))
