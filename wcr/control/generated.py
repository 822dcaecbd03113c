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
