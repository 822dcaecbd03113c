"""The FMUs' variable tables: one row per variable, read by the slaves, the build and the docs.

A row gives the FMI name, type, causality, variability, initial, SI unit, one-line description and
start value; ``depends_on`` lists the names an output's initial value is computed from (the build
writes it to ModelStructure/InitialUnknowns). Units are spelled as in UNITS below.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..physics.model import OUTPUT_NAMES
from ..physics.parameters import (INPUT_RANGES, INPUTS, PARAMETERS, RTOL_RANGE, STATE, STATE_NAMES, STATE_RANGES,
                                  WHEELS)


def article(word: str) -> str:
    """'an' or 'a' before ``word`` (a variable's type or causality: an Integer, a parameter)."""
    return "an" if word[:1].lower() in "aeiou" else "a"


#: SI units used by the FMUs, as exponents of the SI base units (and rad), for UnitDefinitions.
UNITS = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "s/m": {"s": 1, "m": -1},
    "N.m.s/m": {"kg": 1, "m": 1, "s": -1},
    "N.m/m": {"kg": 1, "m": 1, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "1/s": {"s": -1},
    "N/s": {"kg": 1, "m": 1, "s": -3},
    "m/rad": {"m": 1, "rad": -1},
}


@dataclass(frozen=True)
class Variable:
    name: str
    type: str                 # "Real", "Boolean", "Integer" or "String"
    causality: str            # "input", "output" or "parameter"
    variability: str          # "continuous", "discrete", "fixed" or "tunable"
    description: str
    unit: str | None = None
    start: object = None
    initial: str | None = None   # "exact" or "calculated" (outputs)
    depends_on: tuple = field(default=())
    range: tuple | None = None   # (low, high) the FMU accepts, from physics/parameters.py

    def __post_init__(self):
        if self.type == "Real" and self.unit not in UNITS:
            raise ValueError(f"{self.name}: unit {self.unit!r} is not declared in UNITS")


def _wheel_outputs():
    """Descriptions and units of the model's outputs other than the state (OUTPUT_NAMES)."""
    rows = {}
    for i, wheel in enumerate(WHEELS, start=1):
        rows[f"s_x{i}"] = ("m/s", f"Longitudinal slip of wheel {i} ({wheel}): r omega_r{i} minus the contact's forward speed; > 0 driving, < 0 braking")
        rows[f"s_y{i}"] = ("m/s", f"Lateral slip of wheel {i} ({wheel}): leftward sliding speed of its contact point")
        rows[f"F_N{i}"] = ("N", f"Normal force of the wall on wheel {i} ({wheel}); must stay > 0")
        rows[f"F_x{i}"] = ("N", f"Longitudinal friction force on wheel {i} ({wheel}), forward > 0")
        rows[f"F_y{i}"] = ("N", f"Lateral friction force on wheel {i} ({wheel}), leftward > 0")
    rows["a_x"] = ("m/s2", "Forward acceleration of the centre of mass in the body frame (dv_x/dt - omega v_y)")
    rows["a_y"] = ("m/s2", "Leftward acceleration of the centre of mass in the body frame (dv_y/dt + omega v_x)")
    for i, wheel in enumerate(WHEELS, start=1):
        rows[f"S_f{i}"] = ("1", f"Friction use of wheel {i} ({wheel}): S_f(s_{i}) = (2/pi) atan(k_s s_{i}) in [0, 1), "
                                f"the friction force over its limit, sqrt((F_x{i}/(mu_r F_N{i}))^2 + (F_y{i}/(mu_s F_N{i}))^2); "
                                "near 1 the wheel slides")
    return rows


def robot_variables() -> tuple:
    """The WallClimbingRobot FMU's variables, in value-reference order."""
    rows = []
    input_names = tuple(name for name, *_ in INPUTS)
    for name, unit, description, start in INPUTS:
        rows.append(Variable(name, "Real", "input", "continuous", description, unit, start,
                             range=INPUT_RANGES[name]))
    start_names = tuple(f"{name}_start" for name in STATE_NAMES)
    parameter_names = tuple(p.name for p in PARAMETERS) + ("paper_signs",)
    for (name, unit, description), start_name in zip(STATE, start_names):
        rows.append(Variable(name, "Real", "output", "continuous", description, unit,
                             initial="calculated", depends_on=(start_name,)))
    everything = input_names + start_names + parameter_names
    derived = _wheel_outputs()
    for name in OUTPUT_NAMES:
        unit, description = derived[name]
        rows.append(Variable(name, "Real", "output", "continuous", description, unit,
                             initial="calculated", depends_on=everything))
    rows.append(Variable("message", "String", "output", "discrete",
                         "Why the last call was refused (empty while all is well)", start="", initial="exact"))
    for p in PARAMETERS:
        rows.append(Variable(p.name, "Real", "parameter", "fixed", p.description, p.unit, p.default,
                             range=p.range))
    for (name, unit, description), start_name in zip(STATE, start_names):
        rows.append(Variable(start_name, "Real", "parameter", "fixed", f"Initial value of {name}: {description[0].lower()}{description[1:]}", unit, 0.0,
                             range=STATE_RANGES[name]))
    rows.append(Variable("paper_signs", "Boolean", "parameter", "fixed",
                         "Use the paper's printed signs (diverges; for comparison only)", start=False))
    rows.append(Variable("rtol", "Real", "parameter", "fixed",
                         "Relative tolerance of the internal solver (a tolerance from fmi2SetupExperiment replaces the default unless this is set)",
                         "1", 1e-6, range=RTOL_RANGE))
    return tuple(rows)


ROBOT_VARIABLES = robot_variables()


def by_name(variables) -> dict:
    return {v.name: v for v in variables}


def markdown_table(variables=ROBOT_VARIABLES) -> str:
    """The variable table as Markdown (the README embeds it; a test keeps them equal)."""
    lines = ["| name | causality | type | unit | start | range | description |", "|---|---|---|---|---|---|---|"]
    for v in _array_rows(variables):
        start = "" if v.start is None else (str(v.start).lower() if isinstance(v.start, bool) else f"{v.start:g}"
                                            if isinstance(v.start, float) else repr(v.start))
        accepted = "" if v.range is None else f"{v.range[0]:g} to {v.range[1]:g}"
        lines.append(f"| `{v.name}` | {v.causality} | {v.type} | {v.unit or ''} | {start} | {accepted} | {v.description} |")
    return "\n".join(lines)


# --- controller FMUs ------------------------------------------------------------------------
#
# Every Real parameter and input of the controllers has a range (the FMU refuses a value outside
# it, the modelDescription gives it as min/max, the docs' tables show it). Gains start at 0 (off);
# time constants, limits and tolerances are positive with generous bounds for a robot of metres
# and seconds; what the controllers measure of the robot is bounded well beyond what the robot
# can reach (a value outside is a wrong connection or a broken plant, not a state to act on); the
# torque and thrust limits are those the robot accepts (physics/parameters.py). How parameters
# must agree with each other (F_a_min < F_a_max, ...) is checked by the slaves
# (controller_slaves.py).

POSITION = STATE_RANGES["X"]      # m: where the robot may be (its start-value range, X and Y alike)
HEADING = (-1e6, 1e6)             # rad: headings are unwrapped; a million radians of turning
SPEED = (-100.0, 100.0)           # m/s: measured speeds, beyond anything the robot reaches
YAW_RATE = (-1000.0, 1000.0)      # rad/s
TIME_CONSTANT = (1e-3, 1e3)       # s
GAIN = (0.0, 1e3)                 # any gain of the loops, 0 = off
FORCE = (-1e4, 1e4)               # N: measured normal forces (the thrust is at most 5000 N)
TORQUE_LIMIT = (1e-3, INPUT_RANGES["u_r1"][1])     # N.m: what the robot accepts per wheel
THRUST = (1e-2, INPUT_RANGES["F_a"][1])            # N: what the robot accepts as F_a
FRACTION = (0.0, 1.0)


def _message(description="Why the last call was refused (empty while all is well)"):
    return Variable("message", "String", "output", "discrete", description, start="", initial="exact")


def _inputs(rows):
    """Input rows (name, unit, description, range), starting at 0."""
    return [Variable(n, "Real", "input", "continuous", d, u, 0.0, range=r) for n, u, d, r in rows]


def _params(obj, rows):
    """Parameter rows (name, unit, description, range) whose defaults come from a controller
    dataclass instance."""
    return [Variable(name, "Real", "parameter", "fixed", description, unit, float(getattr(obj, name)), range=accepted)
            for name, unit, description, accepted in rows]


def _array_rows(variables):
    """``variables`` with each FMI 2 array (``name[1]``, ``name[2]``, ...) shown as one row
    ``name[1..n]`` for the docs' tables."""
    import re
    element = re.compile(r"(.+)\[(\d+)\]$")
    arrays = {}
    for v in variables:
        m = element.match(v.name)
        if m:
            arrays.setdefault(m.group(1), []).append(int(m.group(2)))
    for v in variables:
        m = element.match(v.name)
        if not m:
            yield v
        elif m.group(2) == "1":
            n = max(arrays[m.group(1)])
            yield Variable(f"{m.group(1)}[1..{n}]", v.type, v.causality, v.variability,
                           v.description.replace("waypoint 1 ", "waypoint k ").replace(">= 1)", ">= k)"), v.unit,
                           v.start, v.initial, v.depends_on, v.range)


def range_refusal(v: Variable, value) -> str | None:
    """Why ``value`` is refused for variable ``v`` (its range, in the user's terms), or None."""
    unit = "" if v.unit in (None, "1") else f" {v.unit}"
    what = v.description[0].lower() + v.description[1:]
    if not math.isfinite(value):
        return f"{v.name} = {value}{unit}: {what} must be finite"
    low, high = v.range
    if not low <= value <= high:
        return f"{v.name} = {value:g}{unit}: {what} must lie within [{low:g}, {high:g}]{unit}"
    return None


def motion_variables() -> tuple:
    from ..control.controllers import MotionController
    c = MotionController()
    inputs = [("v_cmd", "m/s", "Commanded forward speed", (-10.0, 10.0)),
              ("psi_cmd", "rad", "Commanded heading (clockwise, 0 = up)", HEADING),
              ("v_x", "m/s", "Measured forward speed (robot output v_x)", SPEED),
              ("psi", "rad", "Measured heading (robot output psi)", HEADING),
              ("omega", "rad/s", "Measured yaw rate, counter-clockwise (robot output omega)", YAW_RATE)]
    rows = _inputs(inputs)
    names = [n for n, *_ in inputs]
    rows += [Variable(f"u_r{i}", "Real", "output", "continuous", f"Torque for wheel {i} ({w})", "N.m",
                      initial="calculated", depends_on=tuple(names) + ("mass", "r", "c_r", "g"))
             for i, w in enumerate(WHEELS, start=1)]
    rows.append(_message())
    mass = next(p for p in PARAMETERS if p.name == "m").range
    rows += _params(c, [("k_v", "N.m.s/m", "Speed proportional gain, per wheel", GAIN),
                        ("k_i", "N.m/m", "Speed integral gain, per wheel", GAIN),
                        ("T_psi", "s", "Heading time constant (the yaw rate asked for is the heading error over T_psi)",
                         TIME_CONSTANT),
                        ("rate_max", "rad/s", "Largest yaw rate the heading loop asks for", (1e-3, 100.0)),
                        ("k_r", "N.m.s/rad", "Yaw-rate proportional gain (differential torque)", GAIN),
                        ("k_ri", "N.m/rad", "Yaw-rate integral gain (differential torque)", GAIN),
                        ("k_r_speed", "1", "Share by which the yaw-rate gain k_r grows with the commanded speed, "
                         "whole at v_full", GAIN),
                        ("v_full", "m/s", "Commanded speed at which the yaw-rate gain's growth k_r_speed is whole",
                         (1e-3, 100.0)),
                        ("u_max", "N.m", "Torque limit per wheel",
                         TORQUE_LIMIT),
                        ("turn_max", "N.m", "Limit of the differential (turning) torque", TORQUE_LIMIT),
                        ("mass", "kg", "Robot mass used by the gravity feed-forward", mass)])
    # the other plant constants of the feed-forward, bound from the robot's values (one SSP value)
    rows += _params(c, [(name, p.unit, f"{p.description} used by the feed-forward (the robot's {name})", p.range)
                        for name in ("r", "c_r", "g") for p in PARAMETERS if p.name == name])
    return tuple(rows)


def guide_variables() -> tuple:
    from ..control.controllers import MAX_WAYPOINTS, WAYPOINT_RANGES, WaypointGuide
    g = WaypointGuide(waypoints=[(0.0, 0.0, 0.0)])
    inputs = [("X", "m", "Measured position up the wall (robot output X)", POSITION),
              ("Y", "m", "Measured position across the wall (robot output Y)", POSITION),
              ("psi", "rad", "Measured heading (robot output psi)", HEADING),
              ("v_x", "m/s", "Measured forward velocity (robot output v_x)", SPEED),
              ("v_y", "m/s", "Measured leftward velocity, the creep across the heading (robot output v_y)", SPEED)]
    rows = _inputs(inputs)
    deps = tuple(n for n, *_ in inputs) + ("waypoints",)
    (x_low, x_high), _, _ = WAYPOINT_RANGES["X"]
    _, hold_high = WAYPOINT_RANGES["hold"][0]
    rows += [Variable("v_cmd", "Real", "output", "continuous", "Commanded forward speed (< 0: backwards)", "m/s",
                      initial="calculated", depends_on=deps),
             Variable("psi_cmd", "Real", "output", "continuous", "Commanded heading", "rad",
                      initial="calculated", depends_on=deps),
             Variable("manoeuvre", "Real", "output", "continuous",
                      "A turn ahead or under way, 0..1: the adhesion controller raises the thrust", "1",
                      initial="calculated", depends_on=deps),
             Variable("waypoint", "Integer", "output", "discrete", "Waypoint being approached or held (1-based)",
                      initial="calculated", depends_on=deps),
             Variable("holding", "Boolean", "output", "discrete",
                      "Holding station at the waypoint (facing up or down, after its turn)",
                      initial="calculated", depends_on=deps),
             Variable("done", "Boolean", "output", "discrete", "The mission is complete (last hold finished)",
                      initial="calculated", depends_on=deps),
             Variable("stalled", "Boolean", "output", "discrete",
                      "No progress towards the current waypoint for stall_time s (the reason is in message)",
                      initial="calculated", depends_on=deps),
             _message("Why the last call was refused, or while stalled why the guide makes no progress "
                      "(empty while all is well)"),
             Variable("waypoints", "String", "parameter", "fixed",
                      "Waypoints 'X,Y,hold; X,Y,hold; ...' in m, m, s (FMI 2 has no arrays): 1 to "
                      f"{MAX_WAYPOINTS} waypoints, X and Y within [{x_low:g}, {x_high:g}] m, hold 0 to {hold_high:g} s",
                      start="1.0,0.0,0; 1.0,-1.0,5; 0.2,-1.0,1")]
    rows += _params(g, [("v_max", "m/s", "Largest commanded speed", (1e-3, 10.0)),
                        ("accel", "m/s2", "Ramp of the speed command", (1e-3, 100.0)),
                        ("turn_rate", "rad/s", "Ramp of the heading command (the yaw rate of a turn)", (1e-3, 100.0)),
                        ("lookahead", "m", "Least look-ahead of the cross-track correction atan(e / look-ahead)",
                         (1e-3, 1e3)),
                        ("lookahead_time", "s", "Look-ahead per m/s of speed (at least lookahead)", TIME_CONSTANT),
                        ("k_station", "1/s", "Speed along the line per metre to a stop point", (1e-3, 1e3)),
                        ("v_station", "m/s", "Largest speed towards a holding point", (1e-3, 10.0)),
                        ("k_cross", "1/s", "Speed back to the line per metre off it", (1e-3, 1e3)),
                        ("w_cross", "1", "Weight of the cross-line velocity in the speed command's fit", (1e-3, 1e6)),
                        ("tolerance", "m", "Distance from a leg's end at which it counts as driven", (1e-5, 10.0)),
                        ("heading_tolerance", "rad", "Heading error at which a hold may start", (1e-5, 3.14)),
                        ("anticipation", "m", "Distance before a corner at which manoeuvre rises to 1", (1e-3, 1e3)),
                        ("crab_tau", "s", "Time constant of the crab-angle filter", TIME_CONSTANT),
                        ("slide", "m/rad", "The robot's downhill creep per radian of a turn facing sideways, at "
                         "the thrust of a turn (the plan's model of where a turn may be made)", (1e-4, 10.0)),
                        ("slide_margin", "m", "The most a turn may slide the robot off the polyline "
                         "(more is refused before the run)", (0.0, 10.0)),
                        ("stall_time", "s", "Time without progress after which the guide reports stalled", (1e-3, 1e7)),
                        ("stall_distance", "m", "Approach to the current waypoint that counts as progress",
                         (1e-6, 10.0)),
                        ("stall_turn", "m/rad", "Weight of the heading still to turn at a hold in the progress "
                         "measure (m per rad)", (0.0, 1e3))])
    rows += waypoint_array_variables()
    return tuple(rows)


def waypoint_array_variables() -> list:
    """The guide's waypoints in FMI 2's array style (wcr.control.waypoint_arrays), for masters
    that cannot set the String ``waypoints``: ``wp_count`` >= 1 selects the arrays."""
    from ..control.controllers import WAYPOINT_RANGES
    from ..control.waypoint_arrays import COUNT, FIELDS, WP_ARRAY_MAX, array_name
    rows = [Variable(COUNT, "Integer", "parameter", "fixed",
                     f"Number of waypoints in the arrays wp_X, wp_Y, wp_hold, 0 to {WP_ARRAY_MAX}: at least 1 selects "
                     "the arrays (the String waypoints is then ignored), 0 the String", start=0)]
    for k in range(1, WP_ARRAY_MAX + 1):
        for f in FIELDS:
            accepted, unit, what = WAYPOINT_RANGES[f]
            rows.append(Variable(array_name(f, k), "Real", "parameter", "fixed",
                                 f"{what[0].upper()}{what[1:]} of waypoint {k} (array form, read if wp_count >= {k})",
                                 unit, 0.0, range=accepted))
    return rows


def adhesion_variables() -> tuple:
    from ..control.controllers import AdhesionController
    a = AdhesionController()
    rows = [Variable(f"F_N{i}", "Real", "input", "continuous", f"Measured normal force on wheel {i} ({w})", "N", 12.875,
                     range=FORCE)
            for i, w in enumerate(WHEELS, start=1)]
    rows += _inputs([(f"S_f{i}", "1", f"Measured friction use of wheel {i} ({w}), 0..1 (robot output S_f{i})", FRACTION)
                     for i, w in enumerate(WHEELS, start=1)])
    rows += _inputs([("manoeuvre", "1", "A turn ahead or under way, 0..1 (guide output manoeuvre)", FRACTION)])
    rows.append(Variable("F_a", "Real", "output", "continuous", "Thrust (adhesion force) command after the lag", "N",
                         initial="calculated", depends_on=("F_a_start",)))
    rows.append(_message())
    rows += _params(a, [("S_ref", "1", "Friction use to aim at (the largest wheel's)", (0.01, 0.99)),
                        ("margin", "N", "Smallest normal force to keep",
                         (0.0, THRUST[1] / 4)),
                        ("F_a_min", "N", "Lower thrust limit", THRUST),
                        ("F_a_max", "N", "Upper thrust limit", THRUST),
                        ("tau", "s", "Time constant of the thrust lag when raising the thrust", TIME_CONSTANT),
                        ("tau_down", "s", "Time constant of the thrust lag when lowering the thrust", TIME_CONSTANT),
                        ("rate", "N/s", "Rate limit of the thrust", (1e-3, 1e6))])
    rows.append(Variable("F_a_start", "Real", "parameter", "fixed",
                         "Thrust at the start", "N", a.F_a, range=THRUST))
    rows += _params(a, [("reserve", "N", "Loss of thrust (a dip) after which the friction use stays at most S_after",
                         (0.0, THRUST[1])),
                        ("S_after", "1", "Largest friction use after a loss of the reserve", (0.01, 0.99))])
    return tuple(rows)


MOTION_VARIABLES = motion_variables()
GUIDE_VARIABLES = guide_variables()
ADHESION_VARIABLES = adhesion_variables()


#: The Markdown tables the docs embed, between <!-- NAME:begin --> and <!-- NAME:end -->
#: (tests/test_docs.py keeps them equal; ``python -m wcr.fmi.variables`` rewrites them).
DOC_TABLES = {"README.md": {"variables": ROBOT_VARIABLES},
              "docs/cosimulation.md": {"motion-variables": MOTION_VARIABLES, "guide-variables": GUIDE_VARIABLES,
                                       "adhesion-variables": ADHESION_VARIABLES}}


def embedded_tables(text: str, tables: dict) -> str:
    """``text`` with each marked table replaced by the table of its variables."""
    for name, variables in tables.items():
        begin, end = f"<!-- {name}:begin -->\n", f"<!-- {name}:end -->"
        head, rest = text.split(begin, 1)
        text = head + begin + markdown_table(variables) + "\n" + end + rest.split(end, 1)[1]
    return text


if __name__ == "__main__":          # rewrite the docs' tables in a source tree
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent.parent
    for doc, tables in DOC_TABLES.items():
        path = root / doc
        path.write_text(embedded_tables(path.read_text(), tables))
        print(f"wrote the tables {', '.join(tables)} of {path}")
