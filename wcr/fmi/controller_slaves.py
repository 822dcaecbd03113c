"""The controller FMUs' behaviour: each steps one controller of controllers.py over doStep, with
its inputs held, and publishes its outputs at the end of the step."""
from __future__ import annotations

import math

from ..control.controllers import AdhesionController, MotionController, WaypointGuide, parse_waypoints
from ..physics.parameters import Parameters
from ..solver import state_fields
from ..solver.state_fields import StateError
from .slave import ERROR, STEPPING, TERMINATED, Refusal, TableSlave
from .variables import ADHESION_VARIABLES, GUIDE_VARIABLES, MOTION_VARIABLES


def _finite(slave, names):
    for name in names:
        value = getattr(slave, name)
        if not math.isfinite(value):
            raise Refusal(f"{name} = {value}: inputs must be finite")


def _positive(slave, names):
    for name in names:
        value = getattr(slave, name)
        if not (math.isfinite(value) and value > 0):
            raise Refusal(f"{name} = {value}: must be positive and finite")


class MotionSlave(TableSlave):
    variables = MOTION_VARIABLES
    description = "Speed and heading controller for WallClimbingRobot (wcr)"

    def initialize(self):
        _positive(self, ("u_max", "turn_max", "mass"))
        for name in ("k_v", "k_i", "k_psi", "k_omega"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise Refusal(f"{name} = {getattr(self, name)}: gains must be finite and not negative")
        self.controller = MotionController(self.k_v, self.k_i, self.k_psi, self.k_omega, self.u_max,
                                           self.turn_max, self.mass, Parameters())
        self._output(self.controller.step(0.0, self.v_cmd, self.psi_cmd, self.v_x, self.psi, self.omega))

    def _output(self, u):
        self.u_r1, self.u_r2, self.u_r3, self.u_r4 = u

    def step(self, t, h):
        _finite(self, ("v_cmd", "psi_cmd", "v_x", "psi", "omega"))
        self._output(self.controller.step(h, self.v_cmd, self.psi_cmd, self.v_x, self.psi, self.omega))
        self.time = t + h

    def get_core_state(self):
        c = getattr(self, "controller", None)
        return {"integral": None if c is None else c.integral}

    def check_core_state(self, core, values, fields):
        _check_core(core, fields, {"integral": float})

    def set_core_state(self, core):
        if core["integral"] is not None:
            self.initialize()
            self.controller.integral = core["integral"]


class GuideSlave(TableSlave):
    variables = GUIDE_VARIABLES
    description = "Waypoint guide for WallClimbingRobot (wcr): waypoints to speed and heading commands"

    def initialize(self):
        try:
            points = parse_waypoints(self.waypoints)
        except ValueError as exc:
            raise Refusal(str(exc))
        _positive(self, ("v_max", "slow_radius", "tolerance", "turn_first"))
        self.guide = WaypointGuide(points, self.v_max, self.slow_radius, self.tolerance, self.turn_first)
        self._output(self.guide.step(0.0, self.X, self.Y, self.psi))

    def _output(self, command):
        self.v_cmd, self.psi_cmd = command
        self.waypoint = self.guide.index + 1
        self.holding = self.guide.holding
        self.done = self.guide.done

    def step(self, t, h):
        _finite(self, ("X", "Y", "psi"))
        self._output(self.guide.step(h, self.X, self.Y, self.psi))
        self.time = t + h

    _CORE = {"index": int, "held": float, "holding": bool, "done": bool, "hold_psi": float}

    def get_core_state(self):
        g = getattr(self, "guide", None)
        return {name: None if g is None else getattr(g, name) for name in self._CORE}

    def check_core_state(self, core, values, fields):
        _check_core(core, fields, self._CORE)
        if core["index"] is not None:
            try:
                count = len(parse_waypoints(values["waypoints"]))
            except ValueError as exc:
                raise StateError(f"its waypoints are invalid: {exc}") from None
            if not 0 <= core["index"] < count:
                raise StateError(f"field core.index = {core['index']}: there are {count} waypoints")

    def set_core_state(self, core):
        if core["index"] is not None:
            self.initialize()
            for name in self._CORE:
                setattr(self.guide, name, core[name])


class AdhesionSlave(TableSlave):
    variables = ADHESION_VARIABLES
    description = "Adhesion (thrust) controller for WallClimbingRobot (wcr)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.initial_outputs()

    def initial_outputs(self):
        self.F_a = self.F_a_start

    def initialize(self):
        _positive(self, ("margin", "F_a_min", "F_a_max", "tau", "F_a_start"))
        if not self.F_a_min <= self.F_a_start <= self.F_a_max:
            raise Refusal(f"F_a_start = {self.F_a_start} N must lie within [F_a_min, F_a_max] = "
                          f"[{self.F_a_min}, {self.F_a_max}] N")
        self.controller = AdhesionController(self.margin, self.F_a_min, self.F_a_max, self.tau, self.F_a_start)
        self.F_a = self.controller.F_a

    def step(self, t, h):
        _finite(self, ("F_N1", "F_N2", "F_N3", "F_N4"))
        self.F_a = self.controller.step(h, (self.F_N1, self.F_N2, self.F_N3, self.F_N4))
        self.time = t + h

    def get_core_state(self):
        c = getattr(self, "controller", None)
        return {"F_a": None if c is None else c.F_a}

    def check_core_state(self, core, values, fields):
        _check_core(core, fields, {"F_a": float})

    def set_core_state(self, core):
        if core["F_a"] is not None:
            self.initialize()
            self.controller.F_a = self.F_a = core["F_a"]


def _check_core(core, fields, kinds):
    """A controller's fields: all of ``kinds`` (name -> type), all set (finite) once the FMU is
    initialised, or all None before."""
    state_fields.require_names(core, kinds)
    initialised = core[next(iter(kinds))] is not None
    if initialised != (fields["fmu.phase"] in (STEPPING, TERMINATED)) and fields["fmu.phase"] != ERROR:
        raise StateError("the controller's fields do not match the FMU's phase "
                         f"{fields['fmu.phase']!r}")
    for name, kind in kinds.items():
        if not initialised:
            if core[name] is not None:
                raise StateError(f"field core.{name}: set although the controller is not initialised")
        elif kind is float:
            state_fields.require_float(core, name)
        elif kind is int:
            state_fields.require_int(core, name, 0, 1 << 31)
        else:
            state_fields.require(core, name, kind, kind.__name__)
