"""The paper's three simulation cases (Chokshi & Mehta, Section 3) as data.

Each case is a schedule of wheel torques, piecewise constant, plus the initial heading; all start
at rest at X = Y = 0 with F_a = 51.5 N, no external force, and run for 20 s. Examples, tests, the CLI and the docs read
them from here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .parameters import F_A_PAPER, STATE_NAMES


@dataclass(frozen=True)
class Segment:
    """Torques (u_r1..u_r4, N m) applied from ``start`` (s) until the next segment."""
    start: float
    torques: tuple


@dataclass(frozen=True)
class Case:
    number: int
    title: str
    psi0: float
    segments: tuple
    stop_time: float = 20.0
    F_a: float = F_A_PAPER
    F_dX: float = 0.0           # external force on the centre of mass, world frame, N (constant)
    F_dY: float = 0.0

    @property
    def name(self) -> str:
        return f"case{self.number}"

    def initial_state(self) -> tuple:
        x = [0.0] * len(STATE_NAMES)
        x[STATE_NAMES.index("psi")] = self.psi0
        return tuple(x)

    def inputs_at(self, t: float) -> tuple:
        """(u_r1..u_r4, F_a, F_dX, F_dY) at time t. At a switching time the later segment applies, which
        matches the paper's intervals (0 <= t <= 7.5, 7.5 < t <= 15) up to a set of measure zero."""
        torques = self.segments[0].torques
        for seg in self.segments:
            if t >= seg.start:
                torques = seg.torques
        return (*torques, self.F_a, self.F_dX, self.F_dY)

    def switch_times(self) -> tuple:
        return tuple(seg.start for seg in self.segments[1:])


def _all(u: float) -> tuple:
    return (u, u, u, u)


CASES = {
    1: Case(1, "psi0 = 0; u = 0.5 N m (0-7.5 s), -0.5 N m (7.5-15 s), 0 (15-20 s)", 0.0,
            (Segment(0.0, _all(0.5)), Segment(7.5, _all(-0.5)), Segment(15.0, _all(0.0)))),
    2: Case(2, "as Case 1 with psi0 = pi/2", math.pi / 2,
            (Segment(0.0, _all(0.5)), Segment(7.5, _all(-0.5)), Segment(15.0, _all(0.0)))),
    3: Case(3, "psi0 = 0; u_r1 = u_r3 = 2 N m, u_r2 = u_r4 = 0.5 N m (0-20 s)", 0.0,
            (Segment(0.0, (2.0, 0.5, 2.0, 0.5)),)),
}
