"""The robot's parameters: paper defaults, SI units, meanings and validation, in one place.

Everything that needs a parameter name, default, unit or description (the model, the FMU's
variable table, the docs, the CLI) reads it from :data:`PARAMETERS` or :class:`Parameters`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace


class ParameterError(ValueError):
    """A parameter value breaks a physical rule; the message names the parameter and the rule."""


def _param(default: float, unit: str, description: str, rule: str, low: float, high: float):
    return field(default=default, metadata={"unit": unit, "description": description, "rule": rule,
                                            "range": (low, high)})


# rule: "positive" (> 0) or "non-negative" (>= 0); every value must also be finite and lie within
# its range [low, high]: generous physical bounds for a robot of this kind, which also keep the
# model's time scales within what the solver resolves (k_s = 1e9 or b = 5e-324 are refused here,
# not found out by a hung or failing solver).
@dataclass(frozen=True)
class Parameters:
    """Physical parameters of the robot (Chokshi & Mehta, Section 3; SI units)."""

    m: float = _param(1.75, "kg", "Mass of the robot", "positive", 0.01, 100)
    I_z: float = _param(0.1174, "kg.m2", "Moment of inertia about the wall normal through the centre of mass", "positive", 1e-05, 100)
    b: float = _param(0.61, "m", "Distance between the left and right wheels", "positive", 0.01, 10)
    l_f: float = _param(0.17501, "m", "Distance from the centre of mass to the front axle", "non-negative", 0, 10)
    l_r: float = _param(0.17501, "m", "Distance from the centre of mass to the rear axle", "non-negative", 0, 10)
    H: float = _param(0.03338, "m", "Height of the centre of mass above the wall", "positive", 0.0001, 10)
    r: float = _param(0.035, "m", "Wheel radius", "positive", 0.001, 1)
    J_r: float = _param(3.68e-5, "kg.m2", "Moment of inertia of one wheel about its axle", "positive", 1e-08, 1)
    c_r: float = _param(0.1, "N.m.s/rad", "Rotational damping of one wheel", "non-negative", 0, 100)
    mu_r: float = _param(0.5, "1", "Longitudinal (rolling) friction coefficient", "non-negative", 0, 5)
    mu_s: float = _param(0.9, "1", "Lateral (sliding) friction coefficient", "non-negative", 0, 5)
    g: float = _param(9.81, "m/s2", "Gravitational acceleration (acts along -X)", "non-negative", 0, 100)
    k_s: float = _param(90.0, "s/m", "Steepness of the friction curve S_f(s) = (2/pi) atan(k_s s)", "positive", 0.001, 10000.0)

    def __post_init__(self):
        validate(self)

    def replace(self, **changes: float) -> "Parameters":
        """A copy with some values changed (validated)."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def validate(p: Parameters) -> None:
    """Raise :class:`ParameterError` naming the first parameter that breaks its rule."""
    for f in fields(p):
        value = getattr(p, f.name)
        unit = f.metadata["unit"]
        what = f.metadata["description"].lower()
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{f.name} = {value!r}: {what} must be a real number")
        if not math.isfinite(value):
            raise ParameterError(f"{f.name} = {value} {unit}: {what} must be finite")
        if f.metadata["rule"] == "positive" and not value > 0:
            raise ParameterError(f"{f.name} = {value} {unit}: {what} must be positive")
        if f.metadata["rule"] == "non-negative" and not value >= 0:
            raise ParameterError(f"{f.name} = {value} {unit}: {what} must not be negative")
        low, high = f.metadata["range"]
        if not low <= value <= high:
            raise ParameterError(f"{f.name} = {value:g} {unit}: {what} must lie within "
                                 f"[{low:g}, {high:g}] {unit}")
    if not p.l_f + p.l_r > 0:
        raise ParameterError(
            f"l_f + l_r = {p.l_f + p.l_r} m: the wheelbase (front to rear axle) must be positive")


@dataclass(frozen=True)
class ParameterInfo:
    name: str
    default: float
    unit: str
    description: str
    rule: str
    range: tuple


#: The parameters in declaration order, with their metadata.
PARAMETERS: tuple[ParameterInfo, ...] = tuple(
    ParameterInfo(f.name, f.default, f.metadata["unit"], f.metadata["description"], f.metadata["rule"],
                  f.metadata["range"])
    for f in fields(Parameters)
)

#: The adhesion (thrust) force of the paper's simulations, N. It is an input, not a parameter.
F_A_PAPER = 51.5

#: The state vector's components, in order, with units and meanings.
STATE = (
    ("X", "m", "Position up the wall (world X)"),
    ("Y", "m", "Position across the wall (world Y, the robot's left at psi = 0)"),
    ("psi", "rad", "Heading, clockwise seen from outside the wall; 0 = facing up"),
    ("v_x", "m/s", "Forward velocity of the centre of mass (body x)"),
    ("v_y", "m/s", "Leftward velocity of the centre of mass (body y)"),
    ("omega", "rad/s", "Yaw rate, counter-clockwise seen from outside the wall (psi_dot = -omega)"),
    ("omega_r1", "rad/s", "Spin rate of wheel 1 (front left)"),
    ("omega_r2", "rad/s", "Spin rate of wheel 2 (front right)"),
    ("omega_r3", "rad/s", "Spin rate of wheel 3 (rear left)"),
    ("omega_r4", "rad/s", "Spin rate of wheel 4 (rear right)"),
)
STATE_NAMES = tuple(name for name, _, _ in STATE)
#: Range of each start value (same units as STATE): positions anywhere on a (large) wall, speeds
#: and spin rates a robot of this size can have (r = 35 mm at 1000 rad/s is 35 m/s).
STATE_RANGES = {"X": (-1e6, 1e6), "Y": (-1e6, 1e6), "psi": (-1e3, 1e3), "v_x": (-20.0, 20.0),
                "v_y": (-20.0, 20.0), "omega": (-100.0, 100.0),
                **{f"omega_r{i}": (-1000.0, 1000.0) for i in range(1, 5)}}

#: The inputs, held constant over a step, in order.
INPUTS = (
    ("u_r1", "N.m", "Drive torque on wheel 1 (front left)", 0.0),
    ("u_r2", "N.m", "Drive torque on wheel 2 (front right)", 0.0),
    ("u_r3", "N.m", "Drive torque on wheel 3 (rear left)", 0.0),
    ("u_r4", "N.m", "Drive torque on wheel 4 (rear right)", 0.0),
    ("F_a", "N", "Adhesion (thrust) force pressing the robot to the wall", F_A_PAPER),
    ("F_dX", "N", "External force on the centre of mass along world X (up the wall): a tether, a gust", 0.0),
    ("F_dY", "N", "External force on the centre of mass along world Y (across the wall, the robot's left at psi = 0)", 0.0),
)
INPUT_NAMES = tuple(name for name, *_ in INPUTS)
#: The paper's inputs (u_r1..u_r4, F_a): a sequence of only these has no external force.
PAPER_INPUT_COUNT = 5
#: Range of each input: a wheel motor of a robot of this kind, a thrust unit's force, and an
#: external force (each component) at most as large as the largest thrust.
INPUT_RANGES = {**{f"u_r{i}": (-50.0, 50.0) for i in range(1, 5)}, "F_a": (0.0, 5000.0),
                "F_dX": (-5000.0, 5000.0), "F_dY": (-5000.0, 5000.0)}

#: Relative tolerances the solver accepts (rtol).
RTOL_RANGE = (1e-13, 1e-2)

WHEELS = ("front left", "front right", "rear left", "rear right")


def markdown_table() -> str:
    """The parameters as Markdown (docs/model.md embeds it; a test keeps them equal)."""
    lines = ["| name | paper value | unit | meaning | rule | range |", "|---|---|---|---|---|---|"]
    for p in PARAMETERS:
        lines.append(f"| `{p.name}` | {p.default:g} | {p.unit} | {p.description} | {p.rule} | "
                     f"{p.range[0]:g} to {p.range[1]:g} |")
    return "\n".join(lines)
