"""The WaypointGuide as an FMI 3.0 co-simulation FMU (pythonfmu3): the variables of the FMI 2.0
guide from the same table (variables.GUIDE_VARIABLES), plus the waypoints as one FMI 3.0 Float64
array parameter, ``waypoint_table`` (32 rows of X, Y, hold in m, m, s) with its row count
``waypoint_rows``.

The one rule for which waypoints the guide drives: **``waypoint_rows`` >= 1 selects the table's
first ``waypoint_rows`` rows** (the String ``waypoints`` and the wp_* scalars are then ignored);
``waypoint_rows`` = 0, the default, leaves the FMI 2.0 rule (wcr.control.waypoint_arrays:
``wp_count`` >= 1 the wp_* scalars, else the String).

The table is validated when it is set, like the String: every element finite and within its
range (X, Y within the wall's positions, hold 0 .. 1e7 s), the whole table, used rows or not; a
refused set changes nothing (through the FMU's C guard, fmu_src/fmi3_guard.c compiled for this
FMU with its array and Int32 variables, the call returns fmi3Error). ``waypoint_rows`` must lie
within 0 .. 32.

The behaviour is the FMI 2.0 guide's own (controller_slaves.GuideSlave's initialize and step run
on this slave's values), so both give the same commands for the same waypoints. No FMU state
(canGetAndSetFMUState is false).
"""
from __future__ import annotations

import math

from pythonfmu3 import CoSimulation, Fmi3SlaveBase, Fmi3StepResult
from pythonfmu3.enums import Fmi3Causality, Fmi3Variability
from pythonfmu3.variables import Dimension, Float64, Int32

from .. import stack_defects
from .._version import __version__
from ..control.controllers import WAYPOINT_RANGES, parse_waypoints
from ..control.waypoint_arrays import COUNT, FIELDS, WP_ARRAY_MAX, array_name
from .controller_slaves import GuideSlave
from .fmi3_adapter import Table3Adapter, typed_accessors
from .variables import GUIDE_VARIABLES, range_refusal

TABLE = "waypoint_table"
ROWS = "waypoint_rows"
#: The table's shape: rows of (X, Y, hold).
TABLE_SHAPE = (WP_ARRAY_MAX, len(FIELDS))
_VARIABLES = {v.name: v for v in GUIDE_VARIABLES}
_OUTPUTS = tuple(v.name for v in GUIDE_VARIABLES if v.causality == "output" and v.name != "message")


def table_refusal(values) -> str | None:
    """Why the flat row-major ``values`` cannot be the waypoint table, or None."""
    values = list(values)
    if len(values) != TABLE_SHAPE[0] * TABLE_SHAPE[1]:
        return f"{TABLE}: {len(values)} values, not {TABLE_SHAPE[0]} rows of {TABLE_SHAPE[1]} (X, Y, hold)"
    for i, v in enumerate(values):
        row, field = divmod(i, TABLE_SHAPE[1])
        (low, high), unit, what = WAYPOINT_RANGES[FIELDS[field]]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and low <= v <= high):
            return (f"{TABLE}[{row + 1}, {field + 1}] = {v!r} {unit}: the {what} of waypoint {row + 1} must "
                    f"lie within [{low:g}, {high:g}] {unit}")
    return None


def table_values(points) -> list:
    """The flat table (zeros after the last row) that holds ``points`` ((X, Y, hold) tuples)."""
    points = list(points)
    if len(points) > TABLE_SHAPE[0]:
        raise ValueError(f"{len(points)} waypoints: {TABLE} holds at most {TABLE_SHAPE[0]}")
    flat = [float(x) for p in points for x in p]
    return flat + [0.0] * (TABLE_SHAPE[0] * TABLE_SHAPE[1] - len(flat))


class _GuideValues:
    """The values GuideSlave's initialize and step read and write, as attributes."""
    _PARAMETERS, _SETTINGS, _INPUT_RANGES = GuideSlave._PARAMETERS, GuideSlave._SETTINGS, GuideSlave._INPUT_RANGES

    def __init__(self, values):
        self.__dict__.update(values)


class Guide3Slave(Table3Adapter, Fmi3SlaveBase, CoSimulation):
    """The waypoint guide, FMI 3.0 co-simulation."""
    _TABLE = _VARIABLES

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.version = __version__
        self.description = GuideSlave.description + ", FMI 3.0 co-simulation (waypoints also as a Float64 array)"
        self.time = 0.0
        self._values = {}
        for v in GUIDE_VARIABLES:
            start = v.start
            if start is None:
                start = {"Real": 0.0, "Integer": 0, "Boolean": False}.get(v.type, "")
            self._values[v.name] = start
            self._register(v)
        self._values["waypoint"] = 1
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, unit="s",
                                       description="Simulation time", getter=lambda: self.time, setter=None))
        self._values[ROWS] = 0
        self.register_variable(Int32(
            ROWS, causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed, start=0,
            description=f"Rows of {TABLE} the guide drives, 0 to {TABLE_SHAPE[0]}: at least 1 selects the "
                        "table (the String waypoints and the wp_* scalars are then ignored), 0 the FMI 2.0 rule",
            getter=self._getter(ROWS), setter=self._setter(ROWS)))
        self._vr[ROWS] = len(self.vars) - 1
        self._values[TABLE] = tuple(table_values([]))
        (x_low, x_high), _, _ = WAYPOINT_RANGES["X"]
        self.register_variable(Float64(
            TABLE, causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
            dimensions=[Dimension(start=str(TABLE_SHAPE[0])), Dimension(start=str(TABLE_SHAPE[1]))],
            description=f"Waypoints as rows (X m, Y m, hold s), read if {ROWS} >= 1: X and Y within "
                        f"[{x_low:g}, {x_high:g}] m, hold 0 to {WAYPOINT_RANGES['hold'][0][1]:g} s",
            getter=lambda: list(self._values[TABLE]), setter=self._setter(TABLE)))
        self._vr[TABLE] = len(self.vars) - 1
        self._phase = "instantiated"
        self._pending = None
        self._refusals = 0
        self._core = None
        self._attach_guard()

    # --- values -----------------------------------------------------------------------------

    def _set_value(self, name, value):
        """Apply one value unless it is refused (then nothing changes)."""
        try:
            if name == TABLE:
                value = tuple(float(x) for x in value)
                reason = table_refusal(value)
            elif name == ROWS:
                value = int(value)
                reason = (None if 0 <= value <= TABLE_SHAPE[0] else
                          f"{ROWS} = {value}: the rows of {TABLE} the guide drives must be 0 to {TABLE_SHAPE[0]}")
            else:
                v = _VARIABLES.get(name)
                if v is None or v.causality == "output":
                    return self._refuse(f"set refused: {name} is not settable")
                reason = None
                if v.type == "Real":
                    value = float(value)
                    reason = range_refusal(v, value) if v.range is not None else None
                elif v.type == "Integer":
                    value = int(value)
                    if name == COUNT and not 0 <= value <= WP_ARRAY_MAX:
                        reason = f"{COUNT} = {value}: the number of waypoints in the arrays must be 0 to {WP_ARRAY_MAX}"
                elif v.type == "Boolean":
                    value = bool(value)
                else:
                    value = str(value)
                    if len(value) > 1 << 16:
                        reason = f"{name}: a text of {len(value)} characters"
                    elif name == "waypoints":
                        try:
                            parse_waypoints(value)
                        except ValueError as exc:
                            reason = str(exc)
            fixed = name in (TABLE, ROWS) or _VARIABLES[name].variability == "fixed"
            if reason is None and fixed and self._phase not in ("instantiated", "initialisation"):
                reason = f"{name} is a fixed parameter: it cannot be changed after initialisation"
            if reason is not None:
                kept = f"it stays {self._values[name]!r}" if name != TABLE else "the table stays as it was"
                return self._refuse(f"set refused: {reason} ({kept})")
            self._values[name] = value
        except BaseException as exc:        # nothing leaves a callback (fmi3Fatal otherwise)
            self._values["message"] = f"set of {name} refused: {type(exc).__name__}: {exc}"

    def _core_values(self):
        """The values GuideSlave reads: the table, where ``waypoint_rows`` >= 1 selects it, in the
        FMI 2.0 array form (wp_count and the wp_* scalars) of the first rows."""
        values = dict(self._values)
        rows = values.pop(ROWS)
        table = values.pop(TABLE)
        if rows >= 1:
            values[COUNT] = rows
            for k in range(1, rows + 1):
                for j, f in enumerate(FIELDS):
                    values[array_name(f, k)] = table[(k - 1) * len(FIELDS) + j]
        return values

    # --- FMI calls --------------------------------------------------------------------------

    def exit_initialization_mode(self):
        try:
            core = _GuideValues(self._core_values())
            try:
                GuideSlave.initialize(core)
            except BaseException as exc:
                return self._refuse(f"initialisation refused: {exc}")
            self._core = core
            self._publish()
            self._phase = "running"
            stack_defects.fmi3_end_interpreter_before_extensions(self.resources, type(self).__name__)
        except BaseException as exc:
            self._refuse(f"initialisation refused: {exc}")

    def _publish(self):
        for name in _OUTPUTS:
            self._values[name] = getattr(self._core, name)

    def do_step(self, current_time, step_size):
        try:
            reason = self._step_refusal(step_size)
            if reason is not None:
                return self._refused_step(current_time, reason)
            core = self._core
            for v in GuideSlave._INPUTS:
                setattr(core, v.name, self._values[v.name])
            GuideSlave.step(core, current_time, step_size)
            self._publish()
            self.time = current_time + step_size
            self._values["message"] = core.guide.stall_reason if core.stalled else ""
            return Fmi3StepResult()
        except BaseException as exc:
            return self._refused_step(current_time, exc)

    get_int32, set_int32 = typed_accessors(int, 0)       # the robot has no Int32 variables

    def _get_fmu_state(self):
        self._refuse("fmi3GetFMUState refused: this FMU has no FMU state (canGetAndSetFMUState is false)")
        return b""

    def _set_fmu_state(self, state):
        self._refuse("fmi3SetFMUState refused: this FMU has no FMU state (canGetAndSetFMUState is false)")
