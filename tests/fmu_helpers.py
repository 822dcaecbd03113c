"""Shared helpers for the FMU tests: build once per session, open an FMU2Slave on it."""
import shutil
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from wcr.fmi.runner import ensure_robot_fmu


def robot_fmu() -> Path:
    return ensure_robot_fmu()


class OpenSlave:
    """An instantiated, initialised robot FMU with name-based access (fmpy FMU2Slave)."""

    def __init__(self, fmu=None, start_values=None, instance_name="robot", tolerance=None,
                 initialize=True):
        fmu = str(fmu or robot_fmu())
        self.md = read_model_description(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.unzipdir = extract(fmu)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(loggingOn=True)
        self.fmu.setupExperiment(tolerance=tolerance, startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (start_values or {}).items():
            self.set(name, value)
        self.time = 0.0
        if initialize:
            self.fmu.exitInitializationMode()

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
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            shutil.rmtree(self.unzipdir, ignore_errors=True)
