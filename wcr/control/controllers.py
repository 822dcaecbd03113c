"""Controllers for the robot as plain Python (the controller FMUs are thin adapters over these).

Sign conventions are the model's (docs/model.md): psi clockwise seen from outside the wall,
omega counter-clockwise, psi_dot = -omega; the body x axis is (cos psi, -sin psi) in (X, Y).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..physics.parameters import Parameters


def wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def bearing(dX: float, dY: float) -> float:
    """The heading psi that points the body x axis along (dX, dY) on the wall."""
    return math.atan2(-dY, dX)


@dataclass
class MotionController:
    """Forward-speed PI with gravity feed-forward, heading PD, anti-windup and torque saturation.

    Outputs four wheel torques: a common part for the speed and +/- a differential part for the
    heading (left wheels 1, 3 get +, right wheels 2, 4 get -: that turns the robot clockwise,
    i.e. increases psi).
    """
    k_v: float = 4.0          # N m per (m/s), speed proportional gain (per wheel)
    k_i: float = 8.0          # N m per m, speed integral gain (per wheel)
    k_psi: float = 0.8        # N m per rad, heading proportional gain
    k_omega: float = 0.15     # N m per (rad/s), heading damping
    u_max: float = 2.0        # N m, torque limit per wheel
    turn_max: float = 1.3     # N m, limit of the differential (turning) torque: turning harder
    #                           uses up the friction that holds the robot against gravity
    mass: float = Parameters().m
    p: Parameters = field(default_factory=Parameters)
    integral: float = 0.0     # N m, the integral part of the common torque

    def feed_forward(self, v_cmd: float, psi: float) -> float:
        """Torque per wheel holding m g cos(psi) against gravity plus the damping at v_cmd."""
        return self.p.r * self.mass * self.p.g * math.cos(psi) / 4 + self.p.c_r * v_cmd / self.p.r

    def step(self, h: float, v_cmd: float, psi_cmd: float, v_x: float, psi: float, omega: float):
        """Advance the integrator by h (s) and return (u_r1, u_r2, u_r3, u_r4) in N m."""
        error = v_cmd - v_x
        common = self.feed_forward(v_cmd, psi) + self.k_v * error + self.integral
        turn = self.k_psi * wrap(psi_cmd - psi) + self.k_omega * omega
        turn = max(-self.turn_max, min(self.turn_max, turn))
        room = max(0.0, self.u_max - abs(turn))
        # Anti-windup: integrate only while the common torque is not pinned at its limit, or
        # when the error would bring it back.
        if abs(common) < room or common * error < 0:
            self.integral += self.k_i * error * h
        common = max(-room, min(room, common))
        left = max(-self.u_max, min(self.u_max, common + turn))
        right = max(-self.u_max, min(self.u_max, common - turn))
        return left, right, left, right


def parse_waypoints(text: str):
    """'X,Y,hold; X,Y,hold; ...' (m, m, s) into a list of (X, Y, hold) tuples."""
    points = []
    for i, item in enumerate(p for p in text.split(";") if p.strip()):
        parts = [float(v) for v in item.split(",")]
        if len(parts) != 3 or not all(math.isfinite(v) for v in parts) or parts[2] < 0:
            raise ValueError(f"waypoint {i + 1} = {item.strip()!r}: expected 'X,Y,hold' with a "
                             "finite position in m and a hold time >= 0 s")
        points.append(tuple(parts))
    if not points:
        raise ValueError("waypoints is empty: give at least one 'X,Y,hold'")
    return points


@dataclass
class WaypointGuide:
    """Turns wall waypoints into speed and heading commands.

    It heads for the current waypoint at up to ``v_max``, slowing within ``slow_radius``; within
    ``tolerance`` it holds station (speed 0, heading up or down, whichever is nearer: sideways the
    robot creeps downhill) for the waypoint's hold time, then moves on. After the last waypoint
    it keeps holding there and reports the mission complete.
    """
    waypoints: list
    v_max: float = 0.08       # m/s
    slow_radius: float = 0.15  # m
    tolerance: float = 0.01   # m
    turn_first: float = 0.35  # rad: above this heading error, turn before driving
    index: int = 0            # 0-based waypoint being approached or held
    held: float = 0.0         # s held at the current waypoint
    holding: bool = False
    done: bool = False
    hold_psi: float = 0.0     # heading kept while holding

    def step(self, h: float, X: float, Y: float, psi: float):
        """(v_cmd, psi_cmd) for the next h seconds, from the measured pose."""
        tx, ty, hold = self.waypoints[self.index]
        dX, dY = tx - X, ty - Y
        distance = math.hypot(dX, dY)
        if self.holding or distance <= self.tolerance:
            if not self.holding:
                # keep the arrival heading (turning in place drags the robot), unless it is
                # sideways, where the robot would creep downhill: then face up or down
                self.hold_psi = psi if abs(math.sin(psi)) < 0.5 else (0.0 if math.cos(psi) >= 0 else math.pi)
            self.holding = True
            self.held += h
            if self.held >= hold and self.index + 1 < len(self.waypoints):
                self.index += 1
                self.held = 0.0
                self.holding = False
            elif self.held >= hold:
                self.done = True
            # station keeping: creep back towards the point along the held heading
            along = dX * math.cos(self.hold_psi) - dY * math.sin(self.hold_psi)
            return max(-0.02, min(0.02, 0.5 * along)), self.hold_psi
        psi_cmd = bearing(dX, dY)
        if abs(wrap(psi_cmd - psi)) > self.turn_first:
            return 0.0, psi_cmd
        speed = self.v_max * min(1.0, distance / self.slow_radius)
        return max(0.01, speed), psi_cmd


@dataclass
class AdhesionController:
    """Sets the thrust F_a from the measured normal forces: enough that the smallest normal force
    stays above ``margin``, no more, with a first-order thrust lag and limits.

    The normal forces are F_a/4 minus the load transfer; so the thrust needed is four times
    (margin + load transfer). The lag is integrated exactly over each step.
    """
    margin: float = 10.0      # N
    F_a_min: float = 30.0     # N
    F_a_max: float = 120.0    # N
    tau: float = 0.2          # s, thrust time constant
    F_a: float = 51.5         # N, current thrust

    def command(self, F_N) -> float:
        transfer = self.F_a / 4 - min(F_N)
        return max(self.F_a_min, min(self.F_a_max, 4 * (self.margin + transfer)))

    def step(self, h: float, F_N) -> float:
        target = self.command(F_N)
        self.F_a += (target - self.F_a) * (1 - math.exp(-h / self.tau))
        self.F_a = max(self.F_a_min, min(self.F_a_max, self.F_a))
        return self.F_a
