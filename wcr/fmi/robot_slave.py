"""The WallClimbingRobot FMU's behaviour: parameters and start values in, the core's integrator
stepped by doStep, every published output refreshed at the end of each step."""
from __future__ import annotations

import math
import operator

from .._version import __version__
from ..solver.integrator import Integrator
from ..physics.model import OUTPUT_NAMES, Model
from ..physics.parameters import INPUT_NAMES, PARAMETERS, Parameters, STATE_NAMES
from .slave import TableSlave
from .variables import ROBOT_VARIABLES

_PUBLISHED = STATE_NAMES + OUTPUT_NAMES
_STARTS = tuple(f"{name}_start" for name in STATE_NAMES)
_read_inputs = operator.attrgetter(*INPUT_NAMES)          # slave -> tuple of the input values
_PUBLISHED_INDEX = {name: i for i, name in enumerate(_PUBLISHED)}


def fmu_description() -> str:
    return (f"Four-wheeled wall-climbing robot (Chokshi & Mehta), wcr {__version__}: consistent-sign "
            "model by default; paper_signs = true selects the printed signs (diverges)")


class RobotSlave(TableSlave):
    variables = ROBOT_VARIABLES
    version = __version__
    description = fmu_description()

    # The published outputs (state, slips, forces, accelerations) live in one list, as the
    # compiled model returns them, not in 32 attributes: getReal of exactly those outputs (what
    # masters ask at every step) returns a copy of the list; reads of single outputs go through
    # __getattr__. That spares the 32 attribute writes of each step (1 us measured) and their
    # 32 reads in getReal.

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.integrator = None
        self._values = []
        self._adopt_published()
        self._published_vrs = [vr for vr, name in sorted(self._names.items()) if name in _PUBLISHED_INDEX]
        assert [self._names[vr] for vr in self._published_vrs] == list(_PUBLISHED)

    def _adopt_published(self):
        """Move published outputs that were set as attributes (at construction, by a restored FMU
        state) into the list."""
        # a new list: the old one may be the integrator's cached outputs
        values = list(self._values) if self._values else [0.0] * len(_PUBLISHED)
        for name, i in _PUBLISHED_INDEX.items():
            if name in self.__dict__:
                values[i] = self.__dict__.pop(name)
        self._values = values

    def __getattr__(self, name):
        index = _PUBLISHED_INDEX.get(name)
        values = self.__dict__.get("_values")
        if index is None or values is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return values[index]

    def get_real(self, vrs):
        if vrs == self._published_vrs:
            return self._values[:]
        return super().get_real(vrs)

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        self._adopt_published()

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
        self._inputs_held = tuple(v if math.isfinite(v) else 0.0 for v in _read_inputs(self))
        x = self.integrator.x
        self._values = [*x, *self.integrator.model.evaluate(x, self._inputs_held).outputs()]

    def step(self, t, h):
        integrator = self.integrator
        integrator.advance(t + h, _read_inputs(self))
        self._inputs_held = integrator.u
        self.time = t + h
        self._values = integrator.published()   # a new list each step (get_real hands out copies)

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
