"""The controller FMUs' behaviour: each steps one controller of controllers.py over doStep, with
its inputs held, and publishes its outputs at the end of the step."""
from __future__ import annotations

import math
import operator
import sys

from ..control.controllers import AdhesionController, MotionController, PlanError, WaypointGuide, plan
from ..control.waypoint_arrays import COUNT, waypoints_of
from ..solver import state_fields
from ..solver.state_fields import StateError
from .slave import STEPPING, TERMINATED, Refusal, TableSlave, require_derived
from .variables import ADHESION_VARIABLES, GUIDE_VARIABLES, MOTION_VARIABLES, range_refusal


def _reals(variables, causality):
    return tuple(v for v in variables if v.type == "Real" and v.causality == causality)


def _check_range(v, value):
    """Refuse ``value`` of variable ``v`` if it lies outside its range (variables.py)."""
    reason = range_refusal(v, value)
    if reason is not None:
        raise Refusal(reason)


def _bounds(v):
    """(low, high) of variable ``v``: range_refusal accepts a value v exactly when low <= v <= high
    (its range, an infinite end moved to the largest float: range_refusal refuses infinities)."""
    low, high = v.range
    return max(float(low), -sys.float_info.max), min(float(high), sys.float_info.max)


class _Ranges:
    """The ranges of some Real variables, to judge all their values with two comparisons each;
    the first value outside is refused with range_refusal's words."""

    def __init__(self, variables):
        self.variables = tuple(variables)
        names = [v.name for v in self.variables]
        self._read = (operator.attrgetter(*names) if len(names) > 1
                      else (lambda slave, name=names[0]: (getattr(slave, name),)) if names else (lambda slave: ()))
        self._lows, self._highs = zip(*map(_bounds, self.variables)) if names else ((), ())

    def check(self, slave):
        values = self._read(slave)
        if all(map(operator.le, self._lows, values)) and all(map(operator.le, values, self._highs)):
            return
        for v, value in zip(self.variables, values):
            _check_range(v, value)


def _check_ranges(slave, variables):
    """Refuse the first of ``variables`` whose value lies outside its range."""
    for v in variables:
        _check_range(v, getattr(slave, v.name))


def _finite_after_step(h, names, values, rollback):
    """Refuse a step whose results ``values`` (named by ``names``) are not all finite, after
    ``rollback()``: the controllers' laws are bounded for values within the ranges, so only a
    communication step of astronomical length can overflow them."""
    if all(map(math.isfinite, values)):
        return
    for name, value in zip(names, values):
        if not math.isfinite(value):
            rollback()
            raise Refusal(f"a step of {h:g} s makes the controller's {name} overflow to {value}: "
                          "nothing of it was applied; use shorter communication steps")


_TORQUES = ("u_r1", "u_r2", "u_r3", "u_r4")
#: What each controller's step makes, by the names its refusal of a non-finite one uses.
_MOTION_RESULTS = ("speed integral", "turn integral", *_TORQUES)
_GUIDE_RESULTS = ("v_cmd", "psi_cmd", "manoeuvre", "hold time", "heading command", "speed command", "crab angle")


class _ControllerSlave(TableSlave):
    """What the three controller slaves share: an input set while stepping is judged against its
    range at once (through the FMU's guard the setter then returns fmi2Error, the value ignored);
    each step judges all inputs again (inputs set in initialisation mode, builds without the
    guard)."""
    _INPUTS: tuple = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls._INPUT_BY_NAME = {v.name: v for v in cls._INPUTS}
        cls._INPUT_RANGES = _Ranges(cls._INPUTS)

    def check_input(self, name, value):
        v = self._INPUT_BY_NAME.get(name)
        if v is not None:
            _check_range(v, value)

    def input_bounds(self, name):
        v = self._INPUT_BY_NAME.get(name)
        return _bounds(v) if v is not None else (-math.inf, math.inf)

    def _construction_outputs(self, saved):
        """Before initialisation the outputs are those the instance was made with (initial_outputs
        where a slave has them): a saved one that differs is refused."""
        self.initial_outputs()
        for name, value in saved.items():
            if name != "message":
                start = self._by_name[name].start
                require_derived(name, value, getattr(self, name) if name in self._DERIVED_EARLY
                                else type(value)(start if start is not None else 0.0))
            setattr(self, name, value)

    _DERIVED_EARLY: tuple = ()

    @staticmethod
    def _unreachable(reason):
        if reason is not None:
            raise StateError(f"its controller's state cannot come from the controller's law: {reason}")


class MotionSlave(_ControllerSlave):
    variables = MOTION_VARIABLES
    description = "Speed and heading controller for WallClimbingRobot (wcr)"
    _GAINS = ("k_v", "k_i", "T_psi", "rate_max", "k_r", "k_ri", "k_r_speed", "v_full", "u_max", "turn_max", "mass",
              "r", "c_r", "g")
    _PARAMETERS, _INPUTS = _reals(MOTION_VARIABLES, "parameter"), _reals(MOTION_VARIABLES, "input")

    def initialize(self):
        _check_ranges(self, self._PARAMETERS)
        if not self.turn_max < self.u_max:
            raise Refusal(f"turn_max = {self.turn_max:g} N.m, u_max = {self.u_max:g} N.m: the limit of the "
                          "turning torque must be below the torque limit per wheel (a wheel's torque is the "
                          "common part plus the turning part)")
        controller = MotionController(**{n: getattr(self, n) for n in self._GAINS})
        hold = controller.holding_torque()
        if not self.u_max - self.turn_max > hold:
            raise Refusal(f"u_max - turn_max = {self.u_max - self.turn_max:g} N.m: what a wheel has left for "
                          f"climbing while turning at the limit must exceed r mass g / 4 = {hold:.3g} N.m, the "
                          f"torque per wheel that holds the robot (mass = {self.mass:g} kg, r = {self.r:g} m, "
                          f"g = {self.g:g} m/s2) against gravity")
        self.controller = controller
        self._started = self.time
        self._output(self.controller.step(0.0, self.v_cmd, self.psi_cmd, self.v_x, self.psi, self.omega))

    def _output(self, u):
        self.u_r1, self.u_r2, self.u_r3, self.u_r4 = u

    def step(self, t, h):
        self._INPUT_RANGES.check(self)
        c = self.controller
        before = c.integral, c.turn_integral

        def rollback():
            c.integral, c.turn_integral = before

        u = c.step(h, self.v_cmd, self.psi_cmd, self.v_x, self.psi, self.omega)
        _finite_after_step(h, _MOTION_RESULTS, (c.integral, c.turn_integral, *u), rollback)
        self._output(u)
        self.time = t + h

    _CORE = {"integral": float, "turn_integral": float, "started": float}

    def get_core_state(self):
        c = getattr(self, "controller", None)
        return {"integral": None if c is None else c.integral,
                "turn_integral": None if c is None else c.turn_integral,
                "started": None if c is None else self._started}

    def check_core_state(self, core, values, fields):
        _check_core(core, fields, self._CORE)
        if core["started"] is not None and not core["started"] <= fields["fmu.time"]:
            raise StateError(f"field core.started = {core['started']!r} s: after the FMU's time")

    def set_core_state(self, core):
        self.controller = None
        if core["integral"] is not None:
            self.initialize()
            self.controller.integral, self.controller.turn_integral = core["integral"], core["turn_integral"]
            self._started = core["started"]

    def restore_outputs(self, saved):
        """Before initialisation: the outputs the instance was made with. After: torques and
        integrators within the law's reach over the time since the start (errors bounded by the
        inputs' ranges)."""
        c = self.controller
        if c is None:
            return self._construction_outputs(saved)
        ranges = {v.name: v.range for v in self._INPUTS}
        speed_error = max(abs(ranges["v_cmd"][1] - ranges["v_x"][0]), abs(ranges["v_x"][1] - ranges["v_cmd"][0]))
        rate_error = c.rate_max + max(abs(b) for b in ranges["omega"])
        self._unreachable(c.unreachable([saved[f"u_r{i}"] for i in range(1, 5)], self.time - self._started,
                                        speed_error, rate_error))
        for name, value in saved.items():
            setattr(self, name, value)


def _guide_waypoints(value):
    """The guide's waypoints from its parameters (``value(name)``): the String ``waypoints`` or,
    if ``wp_count`` >= 1, the arrays (the one rule of wcr.control.waypoint_arrays)."""
    return waypoints_of(value("waypoints"), value(COUNT), value)


class GuideSlave(_ControllerSlave):
    variables = GUIDE_VARIABLES
    description = "Waypoint guide for WallClimbingRobot (wcr): waypoints to speed and heading commands"
    _SETTINGS = ("v_max", "accel", "turn_rate", "lookahead", "lookahead_time", "k_station", "v_station", "k_cross", "w_cross",
                 "tolerance", "heading_tolerance", "anticipation", "crab_tau", "slide", "slide_margin", "stall_time",
                 "stall_distance", "stall_turn")

    _PARAMETERS, _INPUTS = _reals(GUIDE_VARIABLES, "parameter"), _reals(GUIDE_VARIABLES, "input")

    def initialize(self):
        try:
            points = _guide_waypoints(lambda name: getattr(self, name))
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
        self._INPUT_RANGES.check(self)
        g = self.guide
        before = g.get_state()
        try:        # the plan, made at the first step from the pose the robot reports
            out = g.step(h, self.X, self.Y, self.psi, self.v_x, self.v_y)
        except PlanError as exc:
            g.set_state(before)
            raise Refusal(f"the mission cannot be driven from the start ({self.X:g}, {self.Y:g}) m, "
                          f"psi = {self.psi:g} rad: {exc}") from None
        _finite_after_step(h, _GUIDE_RESULTS, (*out, g.held, g.psi_ref, g.v_ref, g.crab),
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
                points = _guide_waypoints(values.__getitem__)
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
        self.guide = None
        if core["task"] is not None:
            self.initialize()
            pose0 = (core["X0"], core["Y0"], core["psi0"]) if core["planned"] else None
            self.guide.set_state((pose0, core["task"], core["held"], core["done"], core["psi_ref"],
                                  core["v_ref"], core["crab"], core["best"], core["since"]))
            self.stalled = self.guide.stalled

    def restore_outputs(self, saved):
        """Commands, waypoint and flags from the restored guide (before its first step: those of
        initialisation); the manoeuvre within 0..1; before initialisation, the outputs the
        instance was made with."""
        g = self.guide
        if g is None:
            return self._construction_outputs(saved)
        self._unreachable(g.unreachable())
        if g.tasks is None:                      # initialised, not stepped (psi_cmd: psi then)
            derived = {"v_cmd": 0.0, "manoeuvre": 0.0, "waypoint": 1, "holding": False, "done": False}
        else:
            derived = {"v_cmd": g.v_ref, "psi_cmd": g.psi_ref, "waypoint": g.index + 1,
                       "holding": g.holding, "done": g.done}
        for name, value in derived.items():
            require_derived(name, saved[name], value)
        if not 0.0 <= saved["manoeuvre"] <= 1.0:
            self._unreachable(f"manoeuvre = {saved['manoeuvre']!r} (0..1)")
        for name, value in saved.items():
            setattr(self, name, value)


class AdhesionSlave(_ControllerSlave):
    variables = ADHESION_VARIABLES
    description = "Adhesion (thrust) controller for WallClimbingRobot (wcr): follows the wheels' friction use"
    _SETTINGS = ("S_ref", "margin", "F_a_min", "F_a_max", "tau", "tau_down", "rate", "F_a_start", "reserve", "S_after")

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
        self.controller = AdhesionController(**{"F_a" if n == "F_a_start" else n: getattr(self, n)
                                                for n in self._SETTINGS})
        self.F_a = self.controller.F_a

    def step(self, t, h):
        self._INPUT_RANGES.check(self)
        values = [getattr(self, v.name) for v in self._INPUTS]
        c = self.controller
        before = c.F_a
        F_a = c.step(h, values[:4], values[4:8], values[8])
        _finite_after_step(h, ("F_a",), (F_a,), lambda: setattr(c, "F_a", before))
        self.F_a = F_a
        self.time = t + h

    def get_core_state(self):
        c = getattr(self, "controller", None)
        return {"F_a": None if c is None else c.F_a}

    def check_core_state(self, core, values, fields):
        _check_core(core, fields, {"F_a": float})

    def set_core_state(self, core):
        self.controller = None
        if core["F_a"] is not None:
            self.initialize()
            self.controller.F_a = core["F_a"]

    _DERIVED_EARLY = ("F_a",)

    def restore_outputs(self, saved):
        """F_a is the controller's thrust (within [F_a_min, F_a_max]); before initialisation
        F_a_start, as the instance was made."""
        c = self.controller
        if c is None:
            return self._construction_outputs(saved)
        self._unreachable(c.unreachable())
        require_derived("F_a", saved["F_a"], c.F_a)
        self.message = saved["message"]
        self.F_a = c.F_a


def _check_core(core, fields, kinds):
    """A controller's fields: all of ``kinds`` (name -> type), all set (finite) where a live
    instance has its controller, all None where it has none. It has one while stepping and once
    terminated from there; none before initialisation, in the error state (only a refused
    exitInitializationMode leads there, and the controller is made last) and once terminated from
    it (the FMU keeps the reason)."""
    state_fields.require_names(core, kinds)
    initialised = core[next(iter(kinds))] is not None
    phase = fields["fmu.phase"]
    if initialised != (phase == STEPPING or (phase == TERMINATED and fields["fmu.error"] is None)):
        after_error = " (terminated from the error state)" if phase == TERMINATED else ""
        raise StateError("the controller's fields do not match the FMU's phase "
                         f"{fields['fmu.phase']!r}{after_error}")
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
