"""The controller FMUs' behaviour: each steps one controller of controllers.py over doStep, with
its inputs held, and publishes its outputs at the end of the step."""
from __future__ import annotations

import math

from ..control.controllers import (AdhesionController, MotionController, PlanError, WaypointGuide,
                                   parse_waypoints, plan)
from ..physics.parameters import Parameters
from ..solver import state_fields
from ..solver.state_fields import StateError
from .slave import ERROR, STEPPING, TERMINATED, Refusal, TableSlave
from .variables import ADHESION_VARIABLES, GUIDE_VARIABLES, MOTION_VARIABLES, range_refusal


def _reals(variables, causality):
    return tuple(v for v in variables if v.type == "Real" and v.causality == causality)


def _check_range(v, value):
    """Refuse ``value`` of variable ``v`` if it lies outside its range (variables.py)."""
    reason = range_refusal(v, value)
    if reason is not None:
        raise Refusal(reason)


def _check_ranges(slave, variables):
    """Refuse the first of ``variables`` whose value lies outside its range."""
    for v in variables:
        _check_range(v, getattr(slave, v.name))


def _finite_after_step(h, values, rollback):
    """Refuse a step whose results (name -> value) are not all finite, after ``rollback()``: the
    controllers' laws are bounded for values within the ranges, so only a communication step of
    astronomical length can overflow them."""
    bad = next((name for name, value in values.items() if not math.isfinite(value)), None)
    if bad is not None:
        rollback()
        raise Refusal(f"a step of {h:g} s makes the controller's {bad} overflow to {values[bad]}: "
                      "nothing of it was applied; use shorter communication steps")


class _ControllerSlave(TableSlave):
    """What the three controller slaves share: an input set while stepping is judged against its
    range at once (through the FMU's guard the setter then returns fmi2Error, the value ignored);
    each step judges all inputs again (inputs set in initialisation mode, builds without the
    guard)."""
    _INPUTS: tuple = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls._INPUT_BY_NAME = {v.name: v for v in cls._INPUTS}

    def check_input(self, name, value):
        v = self._INPUT_BY_NAME.get(name)
        if v is not None:
            _check_range(v, value)


class MotionSlave(_ControllerSlave):
    variables = MOTION_VARIABLES
    description = "Speed and heading controller for WallClimbingRobot (wcr)"
    _GAINS = ("k_v", "k_i", "T_psi", "rate_max", "k_r", "k_ri", "u_max", "turn_max", "mass")
    _PARAMETERS, _INPUTS = _reals(MOTION_VARIABLES, "parameter"), _reals(MOTION_VARIABLES, "input")

    def initialize(self):
        _check_ranges(self, self._PARAMETERS)
        if not self.turn_max < self.u_max:
            raise Refusal(f"turn_max = {self.turn_max:g} N.m, u_max = {self.u_max:g} N.m: the limit of the "
                          "turning torque must be below the torque limit per wheel (a wheel's torque is the "
                          "common part plus the turning part)")
        p = Parameters()
        hold = p.r * self.mass * p.g / 4
        if not self.u_max - self.turn_max > hold:
            raise Refusal(f"u_max - turn_max = {self.u_max - self.turn_max:g} N.m: what a wheel has left for "
                          f"climbing while turning at the limit must exceed r mass g / 4 = {hold:.3g} N.m, the "
                          f"torque per wheel that holds the robot (mass = {self.mass:g} kg) against gravity")
        self.controller = MotionController(*(getattr(self, n) for n in self._GAINS), p=p)
        self._output(self.controller.step(0.0, self.v_cmd, self.psi_cmd, self.v_x, self.psi, self.omega))

    def _output(self, u):
        self.u_r1, self.u_r2, self.u_r3, self.u_r4 = u

    def step(self, t, h):
        _check_ranges(self, self._INPUTS)
        c = self.controller
        before = c.integral, c.turn_integral

        def rollback():
            c.integral, c.turn_integral = before

        u = c.step(h, self.v_cmd, self.psi_cmd, self.v_x, self.psi, self.omega)
        _finite_after_step(h, {"speed integral": c.integral, "turn integral": c.turn_integral,
                               **{f"u_r{i}": v for i, v in enumerate(u, start=1)}}, rollback)
        self._output(u)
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


class GuideSlave(_ControllerSlave):
    variables = GUIDE_VARIABLES
    description = "Waypoint guide for WallClimbingRobot (wcr): waypoints to speed and heading commands"
    _SETTINGS = ("v_max", "accel", "turn_rate", "lookahead", "lookahead_time", "k_station", "v_station", "k_cross", "w_cross",
                 "tolerance", "heading_tolerance", "anticipation", "crab_tau", "slide", "slide_margin", "stall_time",
                 "stall_distance", "stall_turn")

    _PARAMETERS, _INPUTS = _reals(GUIDE_VARIABLES, "parameter"), _reals(GUIDE_VARIABLES, "input")

    def initialize(self):
        try:
            points = parse_waypoints(self.waypoints)
        except ValueError as exc:
            raise Refusal(str(exc))
        _check_ranges(self, self._PARAMETERS)
        if not self.v_station <= self.v_max:
            raise Refusal(f"v_station = {self.v_station:g} m/s, v_max = {self.v_max:g} m/s: the speed towards "
                          "a holding point must not exceed the largest commanded speed")
        self.guide = WaypointGuide(points, **{n: getattr(self, n) for n in self._SETTINGS})
        # the plan is made at the first step, from the pose the robot then reports
        self.v_cmd, self.psi_cmd, self.manoeuvre = 0.0, self.psi, 0.0
        self.waypoint, self.holding, self.done, self.stalled = 1, False, False, False

    def step(self, t, h):
        _check_ranges(self, self._INPUTS)
        g = self.guide
        before = g.get_state()
        try:        # the plan, made at the first step from the pose the robot reports
            out = g.step(h, self.X, self.Y, self.psi, self.v_x, self.v_y)
        except PlanError as exc:
            g.set_state(before)
            raise Refusal(f"the mission cannot be driven from the start ({self.X:g}, {self.Y:g}) m, "
                          f"psi = {self.psi:g} rad: {exc}") from None
        _finite_after_step(h, {"v_cmd": out[0], "psi_cmd": out[1], "manoeuvre": out[2], "hold time": g.held,
                               "heading command": g.psi_ref, "speed command": g.v_ref, "crab angle": g.crab},
                           lambda: g.set_state(before))
        self.v_cmd, self.psi_cmd, self.manoeuvre = out
        self.waypoint, self.holding, self.done, self.stalled = g.index + 1, g.holding, g.done, g.stalled
        self.time = t + h

    def do_step(self, current_time, step_size):
        ok = super().do_step(current_time, step_size)
        if ok and self.stalled:         # the reason is the message while the guide is stalled
            self.message = self.guide.stall_reason
        return ok

    _CORE = {"planned": bool, "X0": float, "Y0": float, "psi0": float, "task": int, "held": float,
             "done": bool, "psi_ref": float, "v_ref": float, "crab": float, "best": float, "since": float}

    def get_core_state(self):
        g = getattr(self, "guide", None)
        return {name: None if g is None else value for name, value in zip(self._CORE, self._core(g))}

    @staticmethod
    def _core(g):
        if g is None:
            return (None,) * 12
        X0, Y0, psi0 = g.pose0 if g.pose0 is not None else (0.0, 0.0, 0.0)
        return (g.pose0 is not None, X0, Y0, psi0, g.task, g.held, g.done, g.psi_ref, g.v_ref, g.crab, g.best,
                g.since)

    def check_core_state(self, core, values, fields):
        _check_core(core, fields, self._CORE)
        if core["task"] is not None:
            try:
                points = parse_waypoints(values["waypoints"])
            except ValueError as exc:
                raise StateError(f"its waypoints are invalid: {exc}") from None
            try:
                count = len(plan(points, (core["X0"], core["Y0"]), core["psi0"], values["tolerance"], values["slide"],
                                 values["slide_margin"])) if core["planned"] else 1
            except PlanError as exc:
                raise StateError(f"its plan is refused: {exc}") from None
            if not 0 <= core["task"] < count:
                raise StateError(f"field core.task = {core['task']}: the guide's plan has {count} tasks")

    def set_core_state(self, core):
        if core["task"] is not None:
            self.initialize()
            pose0 = (core["X0"], core["Y0"], core["psi0"]) if core["planned"] else None
            self.guide.set_state((pose0, core["task"], core["held"], core["done"], core["psi_ref"],
                                  core["v_ref"], core["crab"], core["best"], core["since"]))
            self.stalled = self.guide.stalled


class AdhesionSlave(_ControllerSlave):
    variables = ADHESION_VARIABLES
    description = "Adhesion (thrust) controller for WallClimbingRobot (wcr): follows the wheels' friction use"
    _SETTINGS = ("S_ref", "margin", "F_a_min", "F_a_max", "tau", "tau_down", "rate", "F_a_start")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.initial_outputs()

    def initial_outputs(self):
        self.F_a = self.F_a_start

    _PARAMETERS, _INPUTS = _reals(ADHESION_VARIABLES, "parameter"), _reals(ADHESION_VARIABLES, "input")

    def initialize(self):
        _check_ranges(self, self._PARAMETERS)
        if not self.F_a_min < self.F_a_max:
            raise Refusal(f"F_a_min = {self.F_a_min:g} N, F_a_max = {self.F_a_max:g} N: the lower thrust limit "
                          "must be below the upper one")
        if not self.F_a_min <= self.F_a_start <= self.F_a_max:
            raise Refusal(f"F_a_start = {self.F_a_start:g} N: the thrust at the start must lie within "
                          f"[F_a_min, F_a_max] = [{self.F_a_min:g}, {self.F_a_max:g}] N")
        if not 4 * self.margin < self.F_a_max:
            raise Refusal(f"margin = {self.margin:g} N: the four normal forces share the thrust, so the smallest "
                          f"is at most F_a_max / 4 = {self.F_a_max / 4:g} N; the margin must be below that")
        self.controller = AdhesionController(*(getattr(self, n) for n in self._SETTINGS))
        self.F_a = self.controller.F_a

    def step(self, t, h):
        _check_ranges(self, self._INPUTS)
        values = [getattr(self, v.name) for v in self._INPUTS]
        c = self.controller
        before = c.F_a
        F_a = c.step(h, values[:4], values[4:8], values[8])
        _finite_after_step(h, {"F_a": F_a}, lambda: setattr(c, "F_a", before))
        self.F_a = F_a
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
