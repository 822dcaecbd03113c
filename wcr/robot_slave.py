"""The WallClimbingRobot FMU's behaviour: parameters and start values in, the core's integrator
stepped by doStep, every published output refreshed at the end of each step."""
from __future__ import annotations

import math

from ._version import __version__
from .integrator import Integrator
from .model import OUTPUT_NAMES, Model
from .parameters import INPUT_NAMES, PARAMETERS, Parameters, STATE_NAMES
from .slave import TableSlave
from .variables import ROBOT_VARIABLES

_PUBLISHED = STATE_NAMES + OUTPUT_NAMES
_STARTS = tuple(f"{name}_start" for name in STATE_NAMES)


def fmu_description() -> str:
    return (f"Four-wheeled wall-climbing robot (Chokshi & Mehta), wcr {__version__}: consistent-sign "
            "model by default; paper_signs = true selects the printed signs (diverges)")


class RobotSlave(TableSlave):
    variables = ROBOT_VARIABLES
    version = __version__
    description = fmu_description()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.integrator = None

    def _inputs(self):
        return tuple(getattr(self, name) for name in INPUT_NAMES)

    def _publish(self):
        e = self.integrator.model.evaluate(self.integrator.x, self._inputs_held)
        self.__dict__.update(zip(_PUBLISHED, (*self.integrator.x, *e.outputs())))

    def initialize(self):
        parameters = Parameters(**{p.name: getattr(self, p.name) for p in PARAMETERS})
        rtol = self.rtol
        if "rtol" not in self._explicit and self._master_tolerance is not None and self._master_tolerance > 0:
            rtol = float(self._master_tolerance)
        self.integrator = Integrator(Model(parameters, bool(self.paper_signs)),
                                     [getattr(self, name) for name in _STARTS], self.time, rtol)
        self.rtol = self.integrator.rtol
        # Inputs are judged at each doStep: during initialisation a master may not have set them
        # yet (libcosim initialises connections from outputs that are still 0).
        self._inputs_held = tuple(v if math.isfinite(v) else 0.0 for v in self._inputs())
        self._publish()

    def step(self, t, h):
        u = self._inputs()
        self.integrator.advance(t + h, u)
        self._inputs_held = self.integrator.u
        self.time = t + h
        self._publish()

    def get_core_state(self):
        if self.integrator is None:
            return None
        return {"integrator": self.integrator.get_state(), "held": self._inputs_held}

    def set_core_state(self, state):
        if state is None:
            self.integrator = None
            return
        if self.integrator is None:
            self.initialize()
        self.integrator.set_state(state["integrator"])
        self._inputs_held = state["held"]
