"""Controllers for the robot as plain Python (the controller FMUs are thin adapters over these).

Sign conventions are the model's (docs/model.md): psi clockwise seen from outside the wall,
omega counter-clockwise, psi_dot = -omega; the body x axis is (cos psi, -sin psi) in (X, Y).

Two facts of the plant shape every law here (docs/cosimulation.md derives them):
* speed and yaw rate follow the wheel torques within a few milliseconds (the wheel damping and
  the friction's slip stiffness dominate the inertia), so for a co-simulation master the plant
  is static with a delay of one or two communication steps: gains are chosen so that the loop
  gain per step stays far below 1 at 50 ms, and the commands change smoothly (rate limits), so
  nothing switches on and off;
* turning scrubs the wheels sideways at l omega whatever the thrust, so the friction a turn uses
  is set by its yaw rate, and while it turns the robot creeps downhill across its heading: turns
  are slow, with the thrust raised beforehand, made while the speed command holds the robot on
  the next leg against that creep, and a heading reversal is avoided by driving backwards.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from ..physics.parameters import STATE_RANGES, Parameters


def wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def bearing(dX: float, dY: float) -> float:
    """The heading psi that points the body x axis along (dX, dY) on the wall."""
    return math.atan2(-dY, dX)


def clamp(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


def toward(value: float, target: float, step: float) -> float:
    """``value`` moved towards ``target`` by at most ``step``."""
    return value + clamp(target - value, -step, step)


@dataclass
class MotionController:
    """Wheel torques from a speed and a heading command: a common torque for the speed, a
    differential one (left wheels 1, 3 +, right wheels 2, 4 -, which turns the robot clockwise,
    i.e. increases psi) for the heading.

    Speed: feed-forward of the torque that holds gravity and the wheel damping at ``v_cmd``, plus
    a PI on the speed error (the plant is static: k_v r / c_r = 0.35 per step at most, so no
    limit cycle from the one-step delay). Heading: a rate command psi_dot_ref = e_psi / T_psi,
    limited to ``rate_max``, followed by a PI on the yaw-rate error. Both integrators stop while
    their torque is at its limit (anti-windup).
    """
    k_v: float = 0.5          # N m per (m/s), speed proportional gain (per wheel)
    k_i: float = 6.0          # N m per m, speed integral gain (per wheel)
    T_psi: float = 0.7        # s, heading time constant
    rate_max: float = 0.1     # rad/s, largest yaw rate the heading loop asks for
    k_r: float = 0.5          # N m per (rad/s), yaw-rate proportional gain
    k_ri: float = 4.0         # N m per rad, yaw-rate integral gain
    u_max: float = 2.0        # N m, torque limit per wheel
    turn_max: float = 1.0     # N m, limit of the differential (turning) torque
    mass: float = Parameters().m
    p: Parameters = field(default_factory=Parameters)
    integral: float = 0.0     # N m, integral part of the common torque
    turn_integral: float = 0.0  # N m, integral part of the differential torque

    def feed_forward(self, v_cmd: float, psi: float) -> float:
        """Torque per wheel holding m g cos(psi) against gravity plus the damping at v_cmd."""
        return self.p.r * self.mass * self.p.g * math.cos(psi) / 4 + self.p.c_r * v_cmd / self.p.r

    def step(self, h: float, v_cmd: float, psi_cmd: float, v_x: float, psi: float, omega: float):
        """Advance the integrators by h (s) and return (u_r1, u_r2, u_r3, u_r4) in N m."""
        rate_ref = clamp(wrap(psi_cmd - psi) / self.T_psi, -self.rate_max, self.rate_max)
        rate_error = rate_ref + omega                 # psi_dot = -omega
        turn = self.k_r * rate_error + self.turn_integral
        if abs(turn) < self.turn_max or turn * rate_error < 0:
            self.turn_integral += self.k_ri * rate_error * h
        turn = clamp(turn, -self.turn_max, self.turn_max)
        error = v_cmd - v_x
        common = self.feed_forward(v_cmd, psi) + self.k_v * error + self.integral
        room = max(0.0, self.u_max - abs(turn))
        if abs(common) < room or common * error < 0:
            self.integral += self.k_i * error * h
        common = clamp(common, -room, room)
        left, right = common + turn, common - turn
        return left, right, left, right

    def unreachable(self, u, duration: float, speed_error: float, rate_error: float) -> str | None:
        """Why torques ``u`` and the integrators cannot come from this law within ``duration`` s
        of speed errors up to ``speed_error`` m/s and yaw-rate errors up to ``rate_error`` rad/s
        (each step adds k_i e h and k_ri e h; the torques are clamped), or None. For restored
        states."""
        slack = 1 + 1e-9                               # round-off of the clamps
        steps = 1 + 1e-5            # a master's times may differ from t + h by 1e-6 h (slave.py)
        left, right = u[0], u[1]
        if not (u[2] == left and u[3] == right):
            return "the left wheels' torques (u_r1, u_r3) or the right wheels' (u_r2, u_r4) differ"
        if max(abs(left), abs(right)) > self.u_max * slack or abs(left - right) > 2 * self.turn_max * slack:
            return f"torques {left:g}, {right:g} N.m beyond u_max = {self.u_max:g} or turn_max = {self.turn_max:g} N.m"
        if abs(self.integral) > self.k_i * speed_error * duration * steps:
            return f"speed integral {self.integral:g} N.m beyond k_i e t = {self.k_i * speed_error * duration:g} N.m"
        if abs(self.turn_integral) > self.k_ri * rate_error * duration * steps:
            return f"turn integral {self.turn_integral:g} N.m beyond k_ri e t = {self.k_ri * rate_error * duration:g} N.m"
        return None


#: What a waypoint may hold: X and Y anywhere the robot may start (physics/parameters.py's
#: STATE_RANGES), hold times up to about four months; at most MAX_WAYPOINTS of them (the guide's
#: plan, made at its first step, costs a few microseconds per waypoint).
WAYPOINT_RANGES = {"X": (STATE_RANGES["X"], "m", "position up the wall"),
                   "Y": (STATE_RANGES["Y"], "m", "position across the wall"),
                   "hold": ((0.0, 1e7), "s", "hold time")}
MAX_WAYPOINTS = 1000
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NOT_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_UNEXPECTED = re.compile(r"[^\x20-\x7e\t\r\n]")
_FORMAT = "X,Y,hold (three numbers separated by commas, in m, m and s)"


def _quoted(item: str) -> str:
    """``item`` quoted for a message, cut to 40 characters."""
    return repr(item if len(item) <= 40 else item[:37] + "...")


def parse_waypoints(text: str):
    """'X,Y,hold; X,Y,hold; ...' (m, m, s) into a list of (X, Y, hold) tuples.

    Only ASCII decimal numbers are read (no 'nan', 'inf', '1_000' or other digits that Python's
    float() takes); a ValueError says what is wrong and where, in the words of the format."""
    if not isinstance(text, str):
        raise ValueError(f"waypoints = {text!r}: expected text 'X,Y,hold; X,Y,hold; ...'")
    bad = _UNEXPECTED.search(text)
    if bad is not None:
        at, char = bad.start(), bad.group()
        raise ValueError(f"waypoints: character {at + 1} (in waypoint {text.count(';', 0, at) + 1}) is "
                         f"{char!r} (U+{ord(char):04X}): write 'X,Y,hold; X,Y,hold; ...' with ASCII "
                         "digits, signs, '.', 'e', ',' and ';' only")
    items = text.split(";")
    if items and not items[-1].strip():
        items.pop()                     # one ';' after the last waypoint is fine
    if not items:
        raise ValueError("waypoints is empty: give at least one waypoint 'X,Y,hold' (m, m, s), "
                         "e.g. '1.0,0.0,0; 1.0,-1.0,5'")
    if len(items) > MAX_WAYPOINTS:
        raise ValueError(f"waypoints: {len(items)} waypoints, at most {MAX_WAYPOINTS}")
    points = []
    for i, item in enumerate(items, start=1):
        where = f"waypoint {i} ({_quoted(item.strip())})"
        parts = item.split(",")
        if not item.strip():
            raise ValueError(f"waypoint {i} is empty (two ';' with nothing between): expected {_FORMAT}")
        if len(parts) != 3:
            raise ValueError(f"{where}: expected {_FORMAT}, found {len(parts)} "
                             f"{'value' if len(parts) == 1 else 'values'}")
        values = []
        for (name, ((low, high), unit, what)), part in zip(WAYPOINT_RANGES.items(), parts):
            word = part.strip()
            if _NOT_FINITE.fullmatch(word):
                raise ValueError(f"{where}: {name} = {word}: the {what} must be a finite number of {unit}")
            if not _NUMBER.fullmatch(word):
                raise ValueError(f"{where}: {name} = {_quoted(word)} is not a number: expected {_FORMAT}")
            value = float(word)
            if not low <= value <= high:
                rule = ("must not be negative" if value < 0 and low == 0 else
                        f"must lie within [{low:g}, {high:g}] {unit}")
                raise ValueError(f"{where}: {name} = {word} {unit}: the {what} {rule}")
            values.append(value)
        points.append(tuple(values))
    return points


DRIVE, TURN, HOLD = "drive", "turn", "hold"


@dataclass(frozen=True)
class Task:
    """One piece of the guide's plan: drive a leg, turn in place, or hold a point."""
    kind: str                 # DRIVE, TURN or HOLD
    point: tuple              # (X, Y): the leg's end, or where to turn or hold, m
    heading: float            # rad, heading to drive at, to turn to, or to hold (unwrapped)
    waypoint: int             # 0-based waypoint the task leads to or is at
    origin: tuple = None      # (X, Y) where a leg starts, m
    direction: float = 1.0    # +1 forwards, -1 backwards (DRIVE)
    hold: float = 0.0         # s (HOLD)
    pre_turn: bool = False    # DRIVE: its turn is made on the end of the leg before


def leg_heading(a, b, psi: float, creep=None):
    """(heading, direction) for driving from a to b: the leg's bearing forwards or the opposite
    heading backwards, whichever is nearer to psi, unwrapped near psi (the robot never turns
    round). On a tie (a quarter turn either way) the one whose turn creeps forwards along the
    leg: turning, the robot creeps downhill across its heading, along -sin(psi) (sin psi, cos psi)
    on the wall, and a creep along the leg is one the drive takes up; then forwards."""
    tX, tY = b[0] - a[0], b[1] - a[1]
    forward = psi + wrap(bearing(tX, tY) - psi)
    cX, cY = (tX, tY) if creep is None else creep
    backward = psi + wrap(forward + math.pi - psi)

    def creep_along(heading):
        middle = 0.5 * (psi + heading)
        return -math.sin(middle) * (math.sin(middle) * cX + math.cos(middle) * cY)

    gap = abs(backward - psi) - abs(forward - psi)
    if gap < -1e-6 or (abs(gap) <= 1e-6 and creep_along(backward) > creep_along(forward) + 1e-9):
        return backward, -1.0
    return forward, 1.0


def hold_heading(psi: float) -> float:
    """Up (0) or down (pi), whichever is nearer to psi, unwrapped near psi: sideways the robot
    creeps downhill (a wheel's lateral friction needs slip), facing up or down it can stand."""
    return psi + wrap((0.0 if math.cos(psi) >= 0 else math.pi) - psi)


def plan(waypoints, start, psi: float, tolerance: float = 0.002):
    """The tasks that take the robot from ``start`` (X, Y) at heading ``psi`` through the
    waypoints: per leg a drive (which also makes the leg's turn, see WaypointGuide), and at a
    waypoint with a hold time, and at the last one, a turn to face up or down (along the next
    leg, or the last one) and the hold."""
    tasks, a = [], tuple(start)
    points = [tuple(start)] + [(X, Y) for X, Y, _ in waypoints]
    for i, (X, Y, hold) in enumerate(waypoints):
        b = (X, Y)
        length = math.hypot(X - a[0], Y - a[1])
        if length > tolerance:
            before = tasks[-1] if tasks and tasks[-1].kind == DRIVE else None
            # a leg that goes up is turned onto on the end of the leg before: turning at its
            # foot, the downhill creep would take the robot below the leg's start
            pre_turn = before is not None and X - a[0] > 0.7 * length
            creep = (a[0] - before.origin[0], a[1] - before.origin[1]) if pre_turn else None
            heading, direction = leg_heading(a, b, psi, creep)
            tasks.append(Task(DRIVE, b, heading, i, a, direction, pre_turn=pre_turn))
            psi = heading
        if hold > 0 or i + 1 == len(waypoints):
            # the line to keep to while turning and holding: the next leg, else the last one
            j = i + 1 if i + 1 < len(waypoints) else i
            line = (points[j], points[j + 1])
            if math.hypot(line[1][0] - line[0][0], line[1][1] - line[0][1]) <= tolerance:
                line = (a, b)
            # face along that line (forwards if it is a tie), up or down
            heading = hold_heading(leg_heading(line[0], line[1], psi)[0])
            tasks.append(Task(HOLD, b, heading, i, line[0] if line[1] == b else line[1], hold=hold))
            psi = heading
        a = b
    return tasks


@dataclass
class WaypointGuide:
    """Speed and heading commands that take the robot along the polyline from its start through
    the waypoints, as a plan of tasks (see :func:`plan`). Each task keeps the robot on a line
    (a leg, or the line through a holding point) and moves it along the line:

    * heading: the command moves at most at ``turn_rate`` towards the task's heading (the
      friction a turn uses grows with its yaw rate, whatever the thrust); while driving, that
      heading is the leg's, forwards or backwards, whichever is nearer (the robot never turns
      round), plus a cross-track correction atan(e / lookahead) and the crab angle, the
      direction of the robot's measured velocity in its own frame (filtered over ``crab_tau``):
      sideways to gravity the robot creeps downhill (7.3 mm/s at psi = pi/2, F_a = 51.5 N), and
      heading that much uphill cancels it;
    * speed: the wanted velocity on the wall is the speed along the line (ramped at ``accel`` up
      to ``v_max`` and down to stop at the leg's end (v = min(v_max, sqrt(accel d), k_station d)
      at a distance d from it: half the ramp's deceleration, so that it keeps up), or ``k_station`` times the distance to a
      holding point) plus ``k_cross`` times the distance back to the line; the robot moves only
      along its heading and creeps across it, so the speed command is the least-squares fit of
      its heading's velocity plus the measured creep to that wanted velocity, the cross-line
      part weighted ``w_cross``. So a corner is turned while driving on: while the heading is
      still across the new leg, the speed command holds the robot on the leg against its creep,
      and as the heading comes round it drives along it;
    * hold: at a waypoint with a hold time (and at the last one) the robot turns to face up or
      down (sideways it creeps: a wheel's lateral friction needs slip), keeping to the line of
      the next leg, and is held on the point.

    ``manoeuvre`` (0..1) announces a turn ahead (over the last ``anticipation`` metres of a leg)
    or under way, for the adhesion controller to raise the thrust before the turn needs it.
    """
    waypoints: list
    v_max: float = 0.15         # m/s
    accel: float = 0.1          # m/s2, speed command ramp
    turn_rate: float = 0.08     # rad/s, heading command ramp
    lookahead: float = 0.1      # m, least look-ahead of the cross-track correction
    lookahead_time: float = 2.5  # s, look-ahead per m/s of speed
    k_station: float = 0.7      # 1/s, along-line speed per metre to a stop
    v_station: float = 0.03     # m/s, largest speed towards a holding point
    k_cross: float = 1.0        # 1/s, cross-line speed per metre off the line
    w_cross: float = 100.0       # weight of the cross-line velocity error
    tolerance: float = 0.002    # m, distance from a leg's end at which it counts as driven
    heading_tolerance: float = 0.02  # rad, heading error at which a hold may start
    anticipation: float = 0.15  # m
    crab_tau: float = 0.5       # s
    pre_turn_distance: float = 0.15  # m before a corner at which a turn onto a leg up begins
    tasks: list = None          # the plan, made at the first step from the measured pose
    pose0: tuple = None         # (X, Y, psi) the plan was made from
    task: int = 0               # index of the current task
    held: float = 0.0           # s held at the current point
    done: bool = False
    psi_ref: float = 0.0        # rad, the (ramped) heading command
    v_ref: float = 0.0          # m/s, the (ramped) speed command
    crab: float = 0.0           # rad, filtered crab angle

    @property
    def current(self) -> Task:
        return self.tasks[self.task]

    @property
    def index(self) -> int:
        """0-based waypoint being approached or held."""
        return self.current.waypoint

    @property
    def holding(self) -> bool:
        """Holding the point: facing up or down, within ``tolerance`` of it (after the turn)."""
        return self.current.kind == HOLD and self.held > 0

    def start(self, X: float, Y: float, psi: float):
        """Plan from the pose (m, m, rad) the robot has at the first step."""
        self.pose0 = (X, Y, psi)
        self.tasks = plan(self.waypoints, (X, Y), psi, self.tolerance)
        self.task, self.held, self.done = 0, 0.0, False
        self.psi_ref, self.v_ref, self.crab = psi, 0.0, 0.0

    def step(self, h: float, X: float, Y: float, psi: float, v_x: float = 0.0, v_y: float = 0.0):
        """(v_cmd, psi_cmd, manoeuvre) for the next h seconds from the measured pose (m, m, rad)
        and body velocity (m/s)."""
        if self.tasks is None:
            self.start(X, Y, psi)
        t = self.current
        a, b = t.origin, t.point
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        tX, tY = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        remaining = (b[0] - X) * tX + (b[1] - Y) * tY       # m along the line to its end
        cross = (Y - a[1]) * tX - (X - a[0]) * tY          # m, > 0 left of the line (+90 deg)
        if math.hypot(v_x, v_y) > 0.02:
            measured = clamp(math.atan2(v_y, abs(v_x)) * (1.0 if v_x >= 0 else -1.0), -0.3, 0.3)
            self.crab += (measured - self.crab) * (1 - math.exp(-h / self.crab_tau))
        if t.kind == DRIVE:
            d = max(remaining, 0.0)
            # planned with half the ramp's deceleration, so that the ramp keeps up with it
            along = min(self.v_max, math.sqrt(self.accel * d), self.k_station * d)
            heading = t.heading + self.crab
        else:
            along = clamp(self.k_station * remaining, -self.v_station, self.v_station)
            heading = t.heading
        # psi grows clockwise: a robot left of the line and moving along it turns right (+),
        # forwards or backwards; it corrects only while it moves along the line
        moving = clamp(along / 0.02, -1.0, 1.0)
        # the look-ahead grows with the speed (damping ratio about 0.8 with the heading loop)
        lookahead = max(self.lookahead, abs(self.v_ref) * self.lookahead_time)
        heading += moving * math.atan(cross / lookahead)
        nxt = self.tasks[self.task + 1] if self.task + 1 < len(self.tasks) else None
        pre_turning = (t.kind == DRIVE and nxt is not None and nxt.pre_turn
                       and remaining < self.pre_turn_distance)
        self.psi_ref = toward(self.psi_ref, nxt.heading if pre_turning else heading, self.turn_rate * h)
        aligned = max(0.0, math.cos(psi - heading)) ** 8      # drive on only once turned
        v = self._speed(psi, v_y, (tX, tY), along * aligned, -self.k_cross * cross)
        self.v_ref = toward(self.v_ref, v, self.accel * h)
        turning = abs(wrap(heading - psi)) > 0.1
        if t.kind == DRIVE:
            turn_ahead = self.task + 1 < len(self.tasks) and self.tasks[self.task + 1].kind == HOLD and \
                abs(wrap(self.tasks[self.task + 1].heading - t.heading)) > 0.1
            manoeuvre = 1.0 - clamp((remaining - 0.02) / self.anticipation, 0.0, 1.0) if turn_ahead else 0.0
            if self.task + 1 < len(self.tasks) and self.tasks[self.task + 1].kind == DRIVE and \
                    abs(wrap(self.tasks[self.task + 1].heading - t.heading)) > 0.1:
                manoeuvre = 1.0 - clamp((remaining - 0.02) / self.anticipation, 0.0, 1.0)
            if turning:
                manoeuvre = 1.0
            if remaining <= self.tolerance or (pre_turning and self.psi_ref == nxt.heading):
                self._next()
            return self.v_ref, self.psi_ref, manoeuvre
        if self.held > 0 or (self.psi_ref == heading and abs(wrap(heading - psi)) < self.heading_tolerance
                             and abs(remaining) <= self.tolerance):
            self.held += h
        if self.held >= t.hold and self.held > 0:
            if self.task + 1 < len(self.tasks):
                self._next()
            else:
                self.done = True
        return self.v_ref, self.psi_ref, 1.0 if turning else 0.0

    def _next(self):
        self.task += 1
        self.held = 0.0

    def get_state(self):
        """Everything that determines the continuation, as plain numbers."""
        return (self.pose0, self.task, self.held, self.done, self.psi_ref, self.v_ref, self.crab)

    def set_state(self, state):
        pose0, task, held, done, psi_ref, v_ref, crab = state
        self.tasks = None
        if pose0 is not None:
            self.start(*pose0)
        self.task, self.held, self.done = task, held, done
        self.psi_ref, self.v_ref, self.crab = psi_ref, v_ref, crab

    def _speed(self, psi, v_y, tangent, v_along, v_cross):
        """The speed along the heading whose velocity on the wall, plus the measured creep v_y
        across the heading, comes closest to v_along t + v_cross n (least squares, the cross
        part weighted w_cross)."""
        tX, tY = tangent
        nX, nY = -tY, tX
        xX, xY = math.cos(psi), -math.sin(psi)             # body x on the wall
        yX, yY = math.sin(psi), math.cos(psi)              # body y on the wall
        a_t, a_n = xX * tX + xY * tY, xX * nX + xY * nY
        c_t, c_n = v_y * (yX * tX + yY * tY), v_y * (yX * nX + yY * nY)
        w = self.w_cross
        den = a_t * a_t + w * a_n * a_n
        if den < 1e-9:
            return 0.0
        v = (a_t * (v_along - c_t) + w * a_n * (v_cross - c_n)) / den
        return clamp(v, -self.v_max, self.v_max)

    def unreachable(self) -> str | None:
        """Why the guide's state cannot come from this law (speed command beyond v_max, a crab
        angle beyond 0.3 rad, a negative hold time), or None. For restored states."""
        if not (abs(self.v_ref) <= self.v_max and abs(self.crab) <= 0.3 and self.held >= 0):
            return f"v_ref = {self.v_ref:g} m/s (|v_ref| <= v_max = {self.v_max:g}), crab = {self.crab:g} rad (<= 0.3), held = {self.held:g} s (>= 0)"
        return None


@dataclass
class AdhesionController:
    """Sets the thrust F_a from the wheels' friction use S_f1..4, the normal forces and the
    guide's ``manoeuvre`` announcement.

    * friction: the friction force a wheel needs does not depend on F_a, so its use scales as
      1/F_a; the thrust that brings the largest use to ``S_ref`` is F_a max(S_f) / S_ref;
    * normal forces: the smallest one stays above ``margin`` (the thrust is four times margin
      plus the load transfer);
    * manoeuvre: a turn ahead raises the thrust towards ``F_a_max`` before it starts;
    the largest of these, within [F_a_min, F_a_max], through a first-order lag ``tau`` and a
    rate limit ``rate`` (N/s) of the thrust actuator; lowered with the slower ``tau_down``.
    """
    S_ref: float = 0.45        # friction use to aim at while driving and holding
    margin: float = 10.0       # N
    F_a_min: float = 30.0      # N
    F_a_max: float = 120.0     # N
    tau: float = 0.3           # s, thrust time constant when raising it
    tau_down: float = 2.0      # s, when lowering it (raise quickly, lower slowly: no wobble)
    rate: float = 100.0        # N/s, thrust rate limit
    F_a: float = 51.5          # N, current thrust

    def command(self, F_N, S_f, manoeuvre: float = 0.0) -> float:
        friction = self.F_a * max(S_f) / self.S_ref
        transfer = self.F_a / 4 - min(F_N)
        normal = 4 * (self.margin + transfer)
        anticipated = self.F_a_min + clamp(manoeuvre, 0.0, 1.0) * (self.F_a_max - self.F_a_min)
        return clamp(max(friction, normal, anticipated), self.F_a_min, self.F_a_max)

    def step(self, h: float, F_N, S_f=(0.0, 0.0, 0.0, 0.0), manoeuvre: float = 0.0) -> float:
        target = self.command(F_N, S_f, manoeuvre)
        tau = self.tau if target > self.F_a else self.tau_down
        change = (target - self.F_a) * (1 - math.exp(-h / tau))
        self.F_a = clamp(self.F_a + clamp(change, -self.rate * h, self.rate * h), self.F_a_min, self.F_a_max)
        return self.F_a

    def unreachable(self) -> str | None:
        """Why the thrust cannot come from this law (outside [F_a_min, F_a_max]), or None."""
        if not self.F_a_min <= self.F_a <= self.F_a_max:
            return f"F_a = {self.F_a:g} N outside [F_a_min, F_a_max] = [{self.F_a_min:g}, {self.F_a_max:g}] N"
        return None
