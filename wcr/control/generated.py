"""Missions made up for the guidance's proof of generality: polylines with legs in any direction,
holds anywhere, waypoints 3 cm to several metres apart, any start heading, robots of 1-3 kg with
mu_r 0.3-0.9 (tests/test_guidance.py draws them with hypothesis, benchmarks/missions.py with a
seeded random generator; both through :func:`generate`, so they draw the same family).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..physics.parameters import Parameters
from .holding import adhesion_settings, turn_slide

#: The family: how many waypoints, how far apart (m, drawn log-uniformly), hold times (s), the
#: robot's mass (kg) and rolling friction, the wall area the waypoints stay within (m, from
#: the start at (0, 0)).
WAYPOINT_COUNT = (1, 4)
SPACING = (0.03, 3.0)
HOLD = (0.5, 3.0)
HOLD_CHANCE = 0.4
MASS = (1.0, 3.0)
MU_R = (0.3, 0.9)
AREA = {"X": (-3.0, 3.0), "Y": (-3.0, 3.0)}


@dataclass(frozen=True)
class Mission:
    waypoints: tuple        # ((X, Y, hold), ...) in m, m, s
    start: tuple            # (X, Y, psi) in m, m, rad
    m: float                # kg
    mu_r: float             # 1

    @property
    def text(self) -> str:
        """The waypoints as the guide's parameter reads them."""
        return "; ".join(f"{X:g},{Y:g},{hold:g}" for X, Y, hold in self.waypoints)

    @property
    def stop_time(self) -> float:
        """Time enough at the guide's pace: 0.05 m/s on the legs, the holds, 100 s per waypoint
        for its turns (s): a quarter turn on the end of a traverse takes up to 80 s (a light
        robot's), the drift that carries the robot into the corner slowing as it comes round."""
        points = [self.start[:2]] + [w[:2] for w in self.waypoints]
        length = sum(math.dist(a, b) for a, b in zip(points, points[1:]))
        return round(30.0 + length / 0.05 + sum(w[2] for w in self.waypoints) + 100.0 * len(self.waypoints), 1)

    def __str__(self):
        return (f"waypoints '{self.text}', start ({self.start[0]:g}, {self.start[1]:g}) m psi {self.start[2]:.3f} rad, "
                f"m {self.m:g} kg, mu_r {self.mu_r:g}")


def generate(uniform) -> Mission:
    """A mission from ``uniform(low, high)``, a source of numbers drawn uniformly in [low, high]."""
    count = min(WAYPOINT_COUNT[1], int(uniform(WAYPOINT_COUNT[0], WAYPOINT_COUNT[1] + 1)))
    psi = round(uniform(-math.pi, math.pi), 3)
    X, Y = 0.0, 0.0
    points = []
    for _ in range(count):
        # half of the legs up, down or across, the others in any direction
        if uniform(0.0, 1.0) < 0.5:
            direction = math.pi / 2 * min(3, int(uniform(0.0, 4.0)))
        else:
            direction = uniform(-math.pi, math.pi)
        length = 10 ** uniform(math.log10(SPACING[0]), math.log10(SPACING[1]))
        X = round(min(max(X + length * math.cos(direction), AREA["X"][0]), AREA["X"][1]), 3)
        Y = round(min(max(Y + length * math.sin(direction), AREA["Y"][0]), AREA["Y"][1]), 3)
        hold = round(uniform(*HOLD), 1) if uniform(0.0, 1.0) < HOLD_CHANCE else 0.0
        points.append((X, Y, hold))
    return Mission(tuple(points), (0.0, 0.0, psi), round(uniform(*MASS), 2), round(uniform(*MU_R), 2))


def controller_settings(m: Mission):
    """(robot Parameters, adhesion controller keyword arguments, guide keyword arguments) for
    mission ``m``'s robot, as a mission written for it binds them: the adhesion controller's
    thrust settings from the holding criterion (wcr.control.holding.adhesion_settings, as
    wcr.cosim.mission.follow_robot writes them), the guide's ``slide`` the creep of a turn at
    the largest of those thrusts (holding.turn_slide)."""
    p = Parameters(m=m.m, mu_r=m.mu_r)
    limits = adhesion_settings(p)
    adhesion = {"F_a" if k == "F_a_start" else k: v for k, v in limits.items()}
    adhesion.update(tau=0.3, tau_down=2.0)
    return p, adhesion, {"slide": round(turn_slide(p.m, p.g, p.mu_r, p.mu_s, limits["F_a_max"]), 4)}


#: The shapes :func:`shaped` draws (the red team of issue 23 found the guide's misses among them:
#: a traverse into a hold with a leg up after it, a leg straight back along itself with holds,
#: a start past sideways onto a traverse), beside the random polylines of :func:`generate`.
SHAPES = ("square", "zigzag", "reversal", "spiral", "repeated", "close", "offstart", "holds", "long")
#: m: the legs of a shape (the long legs of "long" up to LONG).
SHAPE_LEG = (0.15, 1.2)
LONG = (3.0, 15.0)
#: m: waypoints of the "close" shape this near each other.
CLOSE = (0.005, 0.03)


def _pick(uniform, items):
    return items[min(len(items) - 1, int(uniform(0.0, len(items))))]


def shaped(uniform, shapes=SHAPES) -> Mission:
    """A mission of one of ``shapes`` from ``uniform(low, high)``: a closed square or rectangle, a
    zig-zag at 15-75 degrees, legs straight back along themselves, a square spiral, a waypoint
    repeated, waypoints 5 mm-3 cm apart (then a leg), a start 0.1-1 m off the first waypoint away
    from (0, 0), holds at every waypoint (and at the start), or legs of 3-15 m; half of the starts
    face up, down or along the first leg within 0.2 rad (as a user would start the robot), the
    others any heading; a robot of 1-3 kg with mu_r 0.3-0.9."""
    kind = _pick(uniform, shapes)
    axes = (0.0, math.pi / 2, math.pi, -math.pi / 2)
    X0 = Y0 = 0.0
    legs, holds = [], []

    def hold(chance):
        return round(uniform(*HOLD), 1) if uniform(0.0, 1.0) < chance else 0.0

    if kind == "square":
        a, b = uniform(*SHAPE_LEG), uniform(*SHAPE_LEG)
        first, turn = _pick(uniform, axes), _pick(uniform, (1.0, -1.0)) * math.pi / 2
        legs = [(first, a), (first + turn, b), (first + 2 * turn, a), (first + 3 * turn, b)]
        holds = [hold(0.5) for _ in legs]
    elif kind == "zigzag":
        angle, main = math.radians(uniform(15.0, 75.0)), _pick(uniform, axes)
        length = uniform(*SHAPE_LEG)
        legs = [(main + (angle if k % 2 == 0 else -angle), length) for k in range(int(uniform(3, 6.999)))]
        holds = [hold(0.25) for _ in legs]
    elif kind == "reversal":
        direction = _pick(uniform, axes) if uniform(0.0, 1.0) < 0.6 else uniform(-math.pi, math.pi)
        length = uniform(0.1, SHAPE_LEG[1])
        legs = [(direction + (math.pi if k % 2 else 0.0), length) for k in range(int(uniform(2, 4.999)))]
        holds = [hold(0.5) for _ in legs]
    elif kind == "spiral":
        first, turn = _pick(uniform, axes), _pick(uniform, (1.0, -1.0)) * math.pi / 2
        base, grow = uniform(0.1, 0.3), uniform(0.05, 0.15)
        legs = [(first + k * turn, base + grow * k) for k in range(int(uniform(5, 8.999)))]
        holds = [hold(0.2) for _ in legs]
    elif kind == "long":
        legs = [(_pick(uniform, axes + tuple(d + math.pi / 4 for d in axes)), uniform(*LONG))
                for _ in range(int(uniform(1, 2.999)))]
        holds = [hold(0.4) for _ in legs]
    else:
        count = int(uniform(2, 4.999))
        spacing = CLOSE if kind == "close" else SHAPE_LEG
        legs = [(_pick(uniform, axes) if uniform(0.0, 1.0) < 0.5 else uniform(-math.pi, math.pi), uniform(*spacing))
                for _ in range(count)]
        if kind == "close" and uniform(0.0, 1.0) < 0.5:
            legs.append((_pick(uniform, axes), uniform(*SHAPE_LEG)))
        holds = [round(uniform(*HOLD), 1) if kind == "holds" else hold(0.4) for _ in legs]
        if kind == "offstart":
            X0, Y0 = round(uniform(-2.0, 2.0), 3), round(uniform(-2.0, 2.0), 3)
            legs[0] = (uniform(-math.pi, math.pi), uniform(0.1, 1.0))
    X, Y = X0, Y0
    points = []
    for (direction, length), h in zip(legs, holds):
        X, Y = round(X + length * math.cos(direction), 3), round(Y + length * math.sin(direction), 3)
        points.append((X, Y, h))
    if kind == "repeated":
        k = min(len(points) - 1, int(uniform(0.0, len(points))))
        points.insert(k + 1, (points[k][0], points[k][1], hold(0.6)))
    if kind == "holds" and uniform(0.0, 1.0) < 0.5:
        points.insert(0, (X0, Y0, round(uniform(*HOLD), 1)))        # a hold where the robot starts
    if uniform(0.0, 1.0) < 0.5:
        first = next(((pX, pY) for pX, pY, _ in points if math.hypot(pX - X0, pY - Y0) > 1e-9), None)
        if first is None or uniform(0.0, 1.0) < 0.3:
            psi = _pick(uniform, (0.0, math.pi))
        else:
            psi = math.atan2(-(first[1] - Y0), first[0] - X0) + _pick(uniform, (0.0, 0.0, math.pi)) + uniform(-0.2, 0.2)
        psi = math.atan2(math.sin(psi), math.cos(psi))
    else:
        psi = uniform(-math.pi, math.pi)
    return Mission(tuple(points), (X0, Y0, round(psi, 3)), round(uniform(*MASS), 2), round(uniform(*MU_R), 2))
