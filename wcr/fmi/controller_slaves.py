"""The controller FMUs' behaviour: each steps one controller of controllers.py over doStep, with
its inputs held, and publishes its outputs at the end of the step."""
from __future__ import annotations

import math

from ..control.controllers import AdhesionController, MotionController, WaypointGuide, parse_waypoints
from ..physics.parameters import Parameters
from .slave import Refusal, TableSlave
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
        return getattr(self, "controller", None) and self.controller.integral

    def set_core_state(self, state):
        if state is not None:
            self.initialize()
            self.controller.integral = state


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

    def get_core_state(self):
        g = getattr(self, "guide", None)
        return None if g is None else (g.index, g.held, g.holding, g.done, g.hold_psi)

    def set_core_state(self, state):
        if state is not None:
            self.initialize()
            self.guide.index, self.guide.held, self.guide.holding, self.guide.done, self.guide.hold_psi = state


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
        return None if c is None else c.F_a

    def set_core_state(self, state):
        if state is not None:
            self.initialize()
            self.controller.F_a = self.F_a = state
