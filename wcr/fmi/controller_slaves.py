"""The controller FMUs' behaviour: each steps one controller of controllers.py over doStep, with
its inputs held, and publishes its outputs at the end of the step."""
from __future__ import annotations

import math

from ..control.controllers import AdhesionController, MotionController, WaypointGuide, parse_waypoints, plan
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
    _GAINS = ("k_v", "k_i", "T_psi", "rate_max", "k_r", "k_ri", "u_max", "turn_max", "mass")

    def initialize(self):
        _positive(self, ("T_psi", "rate_max", "u_max", "turn_max", "mass"))
        for name in ("k_v", "k_i", "k_r", "k_ri"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise Refusal(f"{name} = {getattr(self, name)}: gains must be finite and not negative")
        self.controller = MotionController(*(getattr(self, n) for n in self._GAINS), p=Parameters())
        self._output(self.controller.step(0.0, self.v_cmd, self.psi_cmd, self.v_x, self.psi, self.omega))

    def _output(self, u):
        self.u_r1, self.u_r2, self.u_r3, self.u_r4 = u

    def step(self, t, h):
        _finite(self, ("v_cmd", "psi_cmd", "v_x", "psi", "omega"))
        self._output(self.controller.step(h, self.v_cmd, self.psi_cmd, self.v_x, self.psi, self.omega))
        self.time = t + h

    _CORE = {"integral": float, "turn_integral": float}

    def get_core_state(self):
        c = getattr(self, "controller", None)
        return {name: None if c is None else getattr(c, name) for name in self._CORE}

    def check_core_state(self, core, values, fields):
        _check_core(core, fields, self._CORE)

    def set_core_state(self, core):
        if core["integral"] is not None:
            self.initialize()
            for name in self._CORE:
                setattr(self.controller, name, core[name])


class GuideSlave(TableSlave):
    variables = GUIDE_VARIABLES
    description = "Waypoint guide for WallClimbingRobot (wcr): waypoints to speed and heading commands"
    _SETTINGS = ("v_max", "accel", "turn_rate", "lookahead", "lookahead_time", "k_station", "v_station", "k_cross", "w_cross",
                 "tolerance", "heading_tolerance", "anticipation", "crab_tau", "pre_turn_distance")

    def initialize(self):
        try:
            points = parse_waypoints(self.waypoints)
        except ValueError as exc:
            raise Refusal(str(exc))
        _positive(self, self._SETTINGS)
        self.guide = WaypointGuide(points, **{n: getattr(self, n) for n in self._SETTINGS})
        # the plan is made at the first step, from the pose the robot then reports
        self.v_cmd, self.psi_cmd, self.manoeuvre = 0.0, self.psi, 0.0
        self.waypoint, self.holding, self.done = 1, False, False

    def step(self, t, h):
        _finite(self, ("X", "Y", "psi", "v_x", "v_y"))
        g = self.guide
        self.v_cmd, self.psi_cmd, self.manoeuvre = g.step(h, self.X, self.Y, self.psi, self.v_x, self.v_y)
        self.waypoint, self.holding, self.done = g.index + 1, g.holding, g.done
        self.time = t + h

    _CORE = {"planned": bool, "X0": float, "Y0": float, "psi0": float, "task": int, "held": float,
             "done": bool, "psi_ref": float, "v_ref": float, "crab": float}

    def get_core_state(self):
        g = getattr(self, "guide", None)
        return {name: None if g is None else value for name, value in zip(self._CORE, self._core(g))}

    @staticmethod
    def _core(g):
        if g is None:
            return (None,) * 10
        X0, Y0, psi0 = g.pose0 if g.pose0 is not None else (0.0, 0.0, 0.0)
        return (g.pose0 is not None, X0, Y0, psi0, g.task, g.held, g.done, g.psi_ref, g.v_ref, g.crab)

    def check_core_state(self, core, values, fields):
        _check_core(core, fields, self._CORE)
        if core["task"] is not None:
            try:
                points = parse_waypoints(values["waypoints"])
            except ValueError as exc:
                raise StateError(f"its waypoints are invalid: {exc}") from None
            count = len(plan(points, (core["X0"], core["Y0"]), core["psi0"])) if core["planned"] else 1
            if not 0 <= core["task"] < count:
                raise StateError(f"field core.task = {core['task']}: the guide's plan has {count} tasks")

    def set_core_state(self, core):
        if core["task"] is not None:
            self.initialize()
            pose0 = (core["X0"], core["Y0"], core["psi0"]) if core["planned"] else None
            self.guide.set_state((pose0, core["task"], core["held"], core["done"], core["psi_ref"],
                                  core["v_ref"], core["crab"]))


class AdhesionSlave(TableSlave):
    variables = ADHESION_VARIABLES
    description = "Adhesion (thrust) controller for WallClimbingRobot (wcr): follows the wheels' friction use"
    _SETTINGS = ("S_ref", "margin", "F_a_min", "F_a_max", "tau", "tau_down", "rate", "F_a_start")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.initial_outputs()

    def initial_outputs(self):
        self.F_a = self.F_a_start

    def initialize(self):
        _positive(self, self._SETTINGS)
        if not self.S_ref < 1:
            raise Refusal(f"S_ref = {self.S_ref}: the friction use to aim at must lie in (0, 1)")
        if not self.F_a_min <= self.F_a_start <= self.F_a_max:
            raise Refusal(f"F_a_start = {self.F_a_start} N must lie within [F_a_min, F_a_max] = "
                          f"[{self.F_a_min}, {self.F_a_max}] N")
        self.controller = AdhesionController(*(getattr(self, n) for n in self._SETTINGS))
        self.F_a = self.controller.F_a

    def step(self, t, h):
        names = ("F_N1", "F_N2", "F_N3", "F_N4", "S_f1", "S_f2", "S_f3", "S_f4", "manoeuvre")
        _finite(self, names)
        values = [getattr(self, n) for n in names]
        self.F_a = self.controller.step(h, values[:4], values[4:8], values[8])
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
    phase = fields["fmu.phase"]
    if initialised != (phase == STEPPING) and phase not in (TERMINATED, ERROR):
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
