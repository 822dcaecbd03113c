"""The FMUs' variable tables: one row per variable, read by the slaves, the build and the docs.

A row gives the FMI name, type, causality, variability, initial, SI unit, one-line description and
start value; ``depends_on`` lists the names an output's initial value is computed from (the build
writes it to ModelStructure/InitialUnknowns). Units are spelled as in UNITS below.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ..physics.model import OUTPUT_NAMES
from ..physics.parameters import (INPUT_RANGES, INPUTS, PARAMETERS, RTOL_RANGE, STATE, STATE_NAMES, STATE_RANGES,
                                  WHEELS)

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
    for v in variables:
        start = "" if v.start is None else (str(v.start).lower() if isinstance(v.start, bool) else f"{v.start:g}"
                                            if isinstance(v.start, float) else repr(v.start))
        accepted = "" if v.range is None else f"{v.range[0]:g} to {v.range[1]:g}"
        lines.append(f"| `{v.name}` | {v.causality} | {v.type} | {v.unit or ''} | {start} | {accepted} | {v.description} |")
    return "\n".join(lines)


# --- controller FMUs ------------------------------------------------------------------------

def _message():
    return Variable("message", "String", "output", "discrete",
                    "Why the last call was refused (empty while all is well)", start="", initial="exact")


def _params(obj, rows):
    """Parameter rows whose defaults come from a controller dataclass instance."""
    return [Variable(name, "Real", "parameter", "fixed", description, unit, float(getattr(obj, name)))
            for name, unit, description in rows]


def motion_variables() -> tuple:
    from ..control.controllers import MotionController
    c = MotionController()
    inputs = [("v_cmd", "m/s", "Commanded forward speed"), ("psi_cmd", "rad", "Commanded heading (clockwise, 0 = up)"),
              ("v_x", "m/s", "Measured forward speed (robot output v_x)"),
              ("psi", "rad", "Measured heading (robot output psi)"),
              ("omega", "rad/s", "Measured yaw rate, counter-clockwise (robot output omega)")]
    rows = [Variable(n, "Real", "input", "continuous", d, u, 0.0) for n, u, d in inputs]
    names = [n for n, *_ in inputs]
    rows += [Variable(f"u_r{i}", "Real", "output", "continuous", f"Torque for wheel {i} ({w})", "N.m",
                      initial="calculated", depends_on=tuple(names) + ("mass",))
             for i, w in enumerate(WHEELS, start=1)]
    rows.append(_message())
    rows += _params(c, [("k_v", "N.m.s/m", "Speed proportional gain, per wheel"),
                        ("k_i", "N.m/m", "Speed integral gain, per wheel"),
                        ("T_psi", "s", "Heading time constant: the yaw rate asked for is the heading error over T_psi"),
                        ("rate_max", "rad/s", "Largest yaw rate the heading loop asks for"),
                        ("k_r", "N.m.s/rad", "Yaw-rate proportional gain (differential torque)"),
                        ("k_ri", "N.m/rad", "Yaw-rate integral gain (differential torque)"),
                        ("u_max", "N.m", "Torque limit per wheel"),
                        ("turn_max", "N.m", "Limit of the differential (turning) torque"),
                        ("mass", "kg", "Robot mass used by the gravity feed-forward")])
    return tuple(rows)


def guide_variables() -> tuple:
    from ..control.controllers import WaypointGuide
    g = WaypointGuide(waypoints=[(0.0, 0.0, 0.0)])
    inputs = [("X", "m", "Measured position up the wall (robot output X)"),
              ("Y", "m", "Measured position across the wall (robot output Y)"),
              ("psi", "rad", "Measured heading (robot output psi)"),
              ("v_x", "m/s", "Measured forward velocity (robot output v_x)"),
              ("v_y", "m/s", "Measured leftward velocity, the creep across the heading (robot output v_y)")]
    rows = [Variable(n, "Real", "input", "continuous", d, u, 0.0) for n, u, d in inputs]
    deps = tuple(n for n, *_ in inputs) + ("waypoints",)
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
             _message(),
             Variable("waypoints", "String", "parameter", "fixed",
                      "Waypoints 'X,Y,hold; X,Y,hold; ...' in m, m, s (FMI 2 has no arrays)",
                      start="1.0,0.0,0; 1.0,-1.0,5; 0.2,-1.0,1")]
    rows += _params(g, [("v_max", "m/s", "Largest commanded speed"),
                        ("accel", "m/s2", "Ramp of the speed command"),
                        ("turn_rate", "rad/s", "Ramp of the heading command (the yaw rate of a turn)"),
                        ("lookahead", "m", "Least look-ahead of the cross-track correction atan(e / look-ahead)"),
                        ("lookahead_time", "s", "Look-ahead per m/s of speed (at least lookahead)"),
                        ("k_station", "1/s", "Speed along the line per metre to a stop point"),
                        ("v_station", "m/s", "Largest speed towards a holding point"),
                        ("k_cross", "1/s", "Speed back to the line per metre off it"),
                        ("w_cross", "1", "Weight of the cross-line velocity in the speed command's fit"),
                        ("tolerance", "m", "Distance from a leg's end at which it counts as driven"),
                        ("heading_tolerance", "rad", "Heading error at which a hold may start"),
                        ("anticipation", "m", "Distance before a corner at which manoeuvre rises to 1"),
                        ("crab_tau", "s", "Time constant of the crab-angle filter"),
                        ("pre_turn_distance", "m", "Distance before a corner at which the turn onto a leg that goes up begins")])
    return tuple(rows)


def adhesion_variables() -> tuple:
    from ..control.controllers import AdhesionController
    a = AdhesionController()
    rows = [Variable(f"F_N{i}", "Real", "input", "continuous", f"Measured normal force on wheel {i} ({w})", "N", 12.875)
            for i, w in enumerate(WHEELS, start=1)]
    rows += [Variable(f"S_f{i}", "Real", "input", "continuous",
                      f"Measured friction use of wheel {i} ({w}), 0..1 (robot output S_f{i})", "1", 0.0)
             for i, w in enumerate(WHEELS, start=1)]
    rows.append(Variable("manoeuvre", "Real", "input", "continuous",
                         "A turn ahead or under way, 0..1 (guide output manoeuvre)", "1", 0.0))
    rows.append(Variable("F_a", "Real", "output", "continuous", "Thrust (adhesion force) command after the lag", "N",
                         initial="calculated", depends_on=("F_a_start",)))
    rows.append(_message())
    rows += _params(a, [("S_ref", "1", "Friction use to aim at (the largest wheel's)"),
                        ("margin", "N", "Smallest normal force to keep"),
                        ("F_a_min", "N", "Lower thrust limit"), ("F_a_max", "N", "Upper thrust limit"),
                        ("tau", "s", "Time constant of the thrust lag when raising the thrust"),
                        ("tau_down", "s", "Time constant of the thrust lag when lowering the thrust"),
                        ("rate", "N/s", "Rate limit of the thrust")])
    rows.append(Variable("F_a_start", "Real", "parameter", "fixed", "Thrust at the start", "N", a.F_a))
    return tuple(rows)


MOTION_VARIABLES = motion_variables()
GUIDE_VARIABLES = guide_variables()
ADHESION_VARIABLES = adhesion_variables()
