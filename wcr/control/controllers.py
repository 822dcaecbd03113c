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
  a leg against that creep (which turns it into a drift along the leg: the plan puts each turn
  on the leg where that drift runs forwards), and a heading reversal is avoided by driving
  backwards.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace

from ..physics.parameters import STATE_RANGES, Parameters
from .holding import adhesion_settings, turn_slide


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
    limited to ``rate_max``, followed by a PI on the yaw-rate error whose proportional gain grows
    with the commanded speed (``k_r_speed``, ``v_full``). Both integrators stop while their torque
    is at its limit (anti-windup).
    """
    k_v: float = 0.5          # N m per (m/s), speed proportional gain (per wheel)
    k_i: float = 6.0          # N m per m, speed integral gain (per wheel)
    T_psi: float = 0.7        # s, heading time constant
    rate_max: float = 0.1     # rad/s, largest yaw rate the heading loop asks for
    k_r: float = 0.5          # N m per (rad/s), yaw-rate proportional gain
    k_ri: float = 4.0         # N m per rad, yaw-rate integral gain
    # the yaw-rate gain grows with the speed commanded, by k_r_speed at v_full and beyond: driving,
    # the heading lags the guide's cross-track correction, and a robot whose thrust makes its
    # wheels scrub hard turns slowly enough for the heading to weave (a 2.3 kg robot at 270 N on a
    # 9 m leg down at 0.15 m/s: +-0.04 rad, 7 s period, 35 N m of torque variation per wheel;
    # 22 N m with it); at a hold (v_cmd -> 0) the gain is k_r, as the holds were tuned with
    k_r_speed: float = 1.0    # 1, share by which k_r grows at v_full
    v_full: float = 0.15      # m/s, commanded speed at which that growth is whole
    u_max: float = 2.0        # N m, torque limit per wheel
    turn_max: float = 1.0     # N m, limit of the differential (turning) torque
    # the plant constants of the feed-forward: the robot's own values, bound from the same SSP
    # value as the robot's parameters (wcr.cosim.mission.PLANT_CONSTANTS); the paper robot's here
    mass: float = Parameters().m  # kg, the robot's m
    r: float = Parameters().r     # m, wheel radius
    c_r: float = Parameters().c_r  # N m s/rad, rotational damping of one wheel
    g: float = Parameters().g     # m/s2, gravitational acceleration
    integral: float = 0.0     # N m, integral part of the common torque
    turn_integral: float = 0.0  # N m, integral part of the differential torque

    def feed_forward(self, v_cmd: float, psi: float) -> float:
        """Torque per wheel (N m) holding m g cos(psi) against gravity plus the wheel damping at
        v_cmd (m/s): r m g cos(psi) / 4 + c_r v_cmd / r."""
        return self.r * self.mass * self.g * math.cos(psi) / 4 + self.c_r * v_cmd / self.r

    def holding_torque(self) -> float:
        """Torque per wheel (N m) that holds the robot facing straight up or down: r m g / 4."""
        return self.r * self.mass * self.g / 4

    def step(self, h: float, v_cmd: float, psi_cmd: float, v_x: float, psi: float, omega: float):
        """Advance the integrators by h (s) and return (u_r1, u_r2, u_r3, u_r4) in N m."""
        rate_ref = clamp(wrap(psi_cmd - psi) / self.T_psi, -self.rate_max, self.rate_max)
        rate_error = rate_ref + omega                 # psi_dot = -omega
        k_r = self.k_r * (1 + self.k_r_speed * min(1.0, abs(v_cmd) / self.v_full))
        turn = k_r * rate_error + self.turn_integral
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
#: A number as a user writes it: ASCII digits, a point, an exponent (one source: the waypoints,
#: number() and wcr.fmi.runner's input tables). One way to match each digit: '[0-9]+\.?[0-9]*'
#: split a run of digits between its two parts in every way before failing, and 30,000 digits and
#: an 'x' took 26 s to be refused.
NUMBER_PATTERN = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
#: The words of what is not finite (matched ignoring case), refused by name where a number must be.
NOT_FINITE_PATTERN = r"[+-]?(?:nan|inf|infinity)"
_NUMBER = re.compile(NUMBER_PATTERN)
_NOT_FINITE = re.compile(NOT_FINITE_PATTERN, re.IGNORECASE)
_UNEXPECTED = re.compile(r"[^\x20-\x7e\t\r\n]")
_INTEGER = re.compile(r"[+-]?[0-9]+")


def number(text) -> float:
    """The number a user wrote, as float(): ASCII digits, a point, an exponent, or inf / nan (the
    caller refuses what is not finite by name), spaces around it; ValueError for what float()
    alone would also take: '1_000', digits of other scripts ('２', '٣'), hexadecimal."""
    word = str(text).strip()
    if not (_NUMBER.fullmatch(word) or _NOT_FINITE.fullmatch(word)):
        raise ValueError(f"not a number: {text!r}")
    return float(word)


def integer(text) -> int:
    """The integer a user wrote, as int(): ASCII digits only (no '1_000', no other scripts)."""
    word = str(text).strip()
    if not _INTEGER.fullmatch(word):
        raise ValueError(f"not an integer: {text!r}")
    return int(word)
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


DRIVE, HOLD = "drive", "hold"
#: m/s: a hold starts only once the robot is this slow on the point (it comes onto it at
#: k_station x tolerance = 1.4 mm/s; the shipped missions at 1.2-1.45 mm/s): a robot passing
#: through the point at 4.4 mm/s started its hold, overshot and ended 5.2 mm off (the red team's
#: leg straight back to the start with a hold there, 2.53 kg, 50 ms, Gauss-Seidel).
HOLD_SPEED = 0.0025
#: A hold ends once its held time is within this fraction of a step of the hold time (the held
#: time sums the steps h; masters that round the time make h differ from step to step).
HOLD_SLACK = 0.25


@dataclass(frozen=True)
class Task:
    """One piece of the guide's plan: drive a leg, or hold a point."""
    kind: str                 # DRIVE or HOLD
    point: tuple              # (X, Y): the leg's end, or where to hold, m
    heading: float            # rad, heading to drive at, or to hold (unwrapped)
    waypoint: int             # 0-based waypoint the task leads to or is at
    origin: tuple = None      # (X, Y) where a leg starts (HOLD: a point on the line it keeps to), m
    direction: float = 1.0    # +1 forwards, -1 backwards (DRIVE)
    hold: float = 0.0         # s (HOLD)
    profile: tuple = None     # DRIVE: the turn onto the next heading made on the end of this leg,
    #                           ((drift still to come m, heading rad), ...) from the leg's end back


class PlanError(ValueError):
    """A mission the guide refuses before the run: what the robot cannot do there, and why."""


#: |sin| of the angle between the heading and a line below which the robot counts as driving
#: along it: its speed moves it along at will and the crab angle takes up the creep.
ALONG = 0.15
#: The drift still to come of a turn made on the end of a leg is planned this much longer than
#: the slide predicts, so that its heading profile starts turning early: a robot that drifts
#: slower than planned is further round and only takes longer, one that drifts faster would
#: reach the corner before its turn is done and make the rest of it on the next leg, where it
#: slides backwards (or, at a hold, facing up or down cannot move across to the point).
#: Measured, the drift of a turn while the speed holds the robot on a traverse runs up to about
#: twice what the in-place slide (holding.turn_slide) predicts (the speed that cancels the
#: creep across the line scrubs the wheels too).
PROFILE_SAFETY = 2.2
#: The speed drives on towards the corner while the distance left exceeds this share of the
#: profile's drift still to come at the present heading (the drift a robot on the plan's slide
#: would have): the heading command follows the profile by the distance left, so driving on
#: turns the robot on, and the heading's lag behind the command holds the speed back. With
#: the whole planned drift (share 1) the robot would wait for a drift it does not have, which
#: near the end of the turn, facing nearly up or down, is nearly none.
DRIVE_SHARE = 1.0 / PROFILE_SAFETY
#: rad: a turn made on the end of a leg hands over to the next leg within slide_margin of the
#: corner once this near the next leg's heading (facing near up or down, what is left of the
#: turn slides the robot a few millimetres).
HANDOVER = 0.35
#: m: backward slides up to this count as equal when the plan chooses where to turn (a 1 mm
#: saving is no reason for a turn the long way round).
TIE = 0.005
#: Samples of a turn in the plan's drift integrals.
TURN_SAMPLES = 48


def creep(psi: float):
    """Direction and relative size of the creep across the heading on the wall (X, Y): downhill
    along body y, as large as the sideways part sin(psi) of gravity (the robot facing up or down
    stands; sideways it creeps fastest)."""
    s = math.sin(psi)
    return -s * s, -s * math.cos(psi)


def drift(psi: float, tangent, stopping: bool = False) -> float | None:
    """How fast the robot moves along a line (unit ``tangent``), per unit of creep, at heading
    psi while its speed holds it on the line: the speed along the heading cancels the creep's
    part across the line and adds its own part along it. Where the heading runs along the line
    (|sin| of the angle below ALONG) None: there the speed drives along the line at will; but
    for a robot that is to stop on the line (``stopping``) the drift at |sin| = ALONG: to hold
    the line it still moves along it, at the creep over the sine of its crab angle."""
    tX, tY = tangent
    nX, nY = -tY, tX
    hX, hY = math.cos(psi), -math.sin(psi)
    hn = hX * nX + hY * nY
    if abs(hn) < ALONG:
        if not stopping:
            return None
        hn = math.copysign(ALONG, hn) if hn else ALONG
    cX, cY = creep(psi)
    return cX * tX + cY * tY - (cX * nX + cY * nY) * (hX * tX + hY * tY) / hn


def turn_on_line(psi_a: float, psi_b: float, tangent, slide: float, safety: float = 1.0, stopping: bool = False):
    """A turn from psi_a to psi_b made while the speed holds the robot on a line (unit
    ``tangent``): (how far it slides backwards along the line, m; the table of (drift still to
    come, heading) from psi_b back to psi_a). ``slide``: the robot's creep per radian of a turn
    (m/rad) facing sideways, at the thrust of a turn; ``safety`` scales the drift ahead;
    ``stopping``: the robot is to stop on the line (see :func:`drift`)."""
    back = ahead = 0.0
    table = [(0.0, psi_b)]
    step = (psi_b - psi_a) / TURN_SAMPLES
    for k in range(TURN_SAMPLES):
        d = drift(psi_b - (k + 0.5) * step, tangent, stopping)
        move = slide * abs(step) * (d or 0.0)
        if move >= 0:
            ahead += safety * move
        else:
            back -= move
        table.append((ahead, psi_b - (k + 1) * step))
    return back, tuple(table)


#: The creep of a turn the guide makes with its speed at 0 is predicted this much larger than
#: holding.turn_slide's: where holding the robot on the leg would drive it backwards along the
#: leg, WaypointGuide.step stops the speed, so the robot turns in place and slides with the
#: creep. Measured, the guide's turns at the start onto a leg up slid 1.00-1.13 times the model
#: (the 9 such starts the old plan refused in benchmarks/missions.py's sample of 100);
#: benchmarks/start_turns.py finds the largest distance from the polyline 0.81-1.29 times the
#: plan's path with it (with the path counted to the turn's end; above 1.15 only where the path stays within 1 cm, and the drive onto
#: the line after the turn sets the distance). Quarter turns in place that start facing up
#: or down slide more than the model (up to 2.08, benchmarks/turn_slide.py: the scrub, not the
#: weight, moves the robot sideways there): near those headings the path is an underestimate.
FREE_SAFETY = 1.2


#: The creep of a turn made in place at a holding point is predicted this much larger than
#: holding.turn_slide's (turns in place that start facing up or down slide up to 2.08 times
#: the model, benchmarks/turn_slide.py), and what it leaves across the vertical through the point
#: may be at most HOLD_ACROSS (m): facing up or down the robot cannot move across, and the hold
#: is judged within 5 mm (wcr.cosim.mission.HOLD_RADIUS).
IN_PLACE_SAFETY = 2.1
HOLD_ACROSS = 0.0025
#: rad: how much further round than the leg's heading a robot may arrive at a holding point
#: (the cross-track correction and the crab angle of a short leg; measured 0.09 rad)
ARRIVAL = 0.1


def slide_path(psi_a: float, psi_b: float, tangent, slide: float, origin, safety: float = FREE_SAFETY):
    """The points (X, Y) (m) the robot passes in a turn from psi_a to psi_b (rad) made on a leg
    (unit ``tangent``) from ``origin`` as the guide drives it: at headings where holding it on
    the line drifts it forwards (:func:`drift`), along the line by that drift; where holding it
    would drift it backwards the speed is 0 and it slides in place with the creep
    (:func:`creep`, ``safety`` times ``slide`` m/rad). Headings along the line count as well,
    with the drift of a robot that is to stop there (``stopping``): standing at the start, the
    robot must first move along its heading to hold the line against the creep, and where that
    is backwards it does not (found by the red team: from psi = 1.99 onto a traverse, 2.38 kg,
    mu_r 0.34, the last 0.15 rad of the turn slid it another 1.1 cm; the path without them
    predicted 1.8 cm, measured 2.8 cm at the turn's end, 2.8 cm predicted with them)."""
    X, Y = origin
    points = [(X, Y)]
    step = (psi_b - psi_a) / TURN_SAMPLES
    tX, tY = tangent
    for k in range(TURN_SAMPLES):
        psi = psi_a + (k + 0.5) * step
        d = drift(psi, tangent, stopping=True)
        if d >= 0:
            X, Y = X + slide * abs(step) * d * tX, Y + slide * abs(step) * d * tY
        else:
            cX, cY = creep(psi)
            X, Y = X + safety * slide * abs(step) * cX, Y + safety * slide * abs(step) * cY
        points.append((X, Y))
    return points


def off_polyline(path, polyline) -> float:
    """The largest distance (m) of the points ``path`` from the polyline through ``polyline``'s
    points (as the mission's check measures the path, wcr.cosim.mission.measure)."""
    worst = 0.0
    for X, Y in path:
        best = math.inf
        for (aX, aY), (bX, bY) in zip(polyline, polyline[1:]):
            dX, dY = bX - aX, bY - aY
            length2 = dX * dX + dY * dY
            u = 0.0 if length2 == 0 else clamp(((X - aX) * dX + (Y - aY) * dY) / length2, 0.0, 1.0)
            best = min(best, math.hypot(X - aX - u * dX, Y - aY - u * dY))
        worst = max(worst, best)
    return worst


def _unit(a, b):
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    return (b[0] - a[0]) / length, (b[1] - a[1]) / length


def leg_headings(a, b, psi: float):
    """(heading, direction) for driving from a to b forwards and backwards, each unwrapped near
    psi (the robot never turns round: it drives backwards), the nearer first."""
    forward = psi + wrap(bearing(b[0] - a[0], b[1] - a[1]) - psi)
    backward = psi + wrap(forward + math.pi - psi)
    both = [(forward, 1.0), (backward, -1.0)]
    return sorted(both, key=lambda o: abs(o[0] - psi) - (1e-9 if o[1] > 0 else 0.0))


def leg_heading(a, b, psi: float):
    """The nearer of the leg's headings forwards and backwards (leg_headings)."""
    return leg_headings(a, b, psi)[0]


def hold_heading(psi: float) -> float:
    """Up (0) or down (pi), whichever is nearer to psi, unwrapped near psi: sideways the robot
    creeps downhill (a wheel's lateral friction needs slip), facing up or down it can stand."""
    return psi + wrap((0.0 if math.cos(psi) >= 0 else math.pi) - psi)


def hold_headings(psi: float):
    """Up (0) and down (pi), each unwrapped near psi (the shorter turn onto it), the nearer first
    (up on a tie): the two headings a hold may face."""
    both = [psi + wrap(0.0 - psi), psi + wrap(math.pi - psi)]
    return sorted(both, key=lambda h: abs(h - psi))


def _where(point):
    return f"({point[0]:g}, {point[1]:g})"


def plan(waypoints, start, psi: float, tolerance: float = 0.002, slide: float | None = None, margin: float = 0.02):
    """The tasks that take the robot from ``start`` (X, Y) at heading ``psi`` through the
    waypoints: a drive per leg, and at a waypoint with a hold time, and at the last one, a hold
    facing up or down. Raises PlanError where the robot cannot follow.

    Every change of heading is a turn, and turning the robot creeps downhill across its heading
    (``slide`` m per radian facing sideways). While the speed holds the robot on a line the
    creep moves it along the line (:func:`drift`), forwards or backwards depending on the
    heading. So each turn is made where that drift runs forwards: on the end of the leg before
    it (the drive then turns as the drift carries it into the corner: the task's profile) or on
    the leg after it (turning at its start; for a hold, only onto a vertical leg that then
    takes up the slide). Where both would slide the robot more than ``margin`` backwards, off
    the polyline, the mission is refused; except that the turn at the start is judged by the
    largest distance from the polyline of the path the guide drives it on (:func:`slide_path`),
    and a leg shorter than the drift of the turn on its end that the robot enters still facing
    between that turn's end and the profile's first command by the swing out and back it makes
    there (see :func:`choose`: a plan the backward slide accepts stays as it is). A turn made
    at a leg's start whose drift is longer than the leg is not done at its end: the turn at the next corner starts from the heading
    the robot has there (HEADING_LAG behind the command), and a turn on the end of a leg whose
    profile begins at once starts from the heading the robot enters the leg with. The hold
    faces up or down, whichever slides less (each the short way round, :func:`hold_headings`).
    ``slide`` None: the paper robot's (PAPER_SLIDE)."""
    slide = PAPER_SLIDE if slide is None else slide
    tasks, a = [], tuple(start)
    points = [tuple(start)] + [(X, Y) for X, Y, _ in waypoints]
    before = None           # index of the drive just before (no hold since), for a turn on its end
    entries = {}            # index of a drive whose turn onto it is made at its start: the heading before

    def on_leg_before(psi_a, psi_b, rest, safety=1.0):
        """(backward slide, profile, off the polyline: the backward slide, or for a swing over a
        short leg a function that computes its path's) of the turn made on the end of the drive
        before, or None. Where the turn's drift is longer than that leg, the
        robot reaches the corner before the turn is done: ``rest(psi)``, the backward slide of
        the rest of the turn from psi made there, is added."""
        if before is None:
            return None
        t = tasks[before]
        tangent, length = _unit(t.origin, t.point), math.dist(t.origin, t.point)
        back, table = turn_on_line(psi_a, psi_b, tangent, slide, safety, stopping=True)
        _, plain = turn_on_line(psi_a, psi_b, tangent, slide, 1.0, stopping=True)
        entry = entries.get(before, psi_a)
        first = _profile_heading(table, table[-1][0] - length)
        if table[-1][0] > length and (psi_b - entry) * (psi_b - first) > 0 and \
                abs(psi_b - entry) > abs(psi_b - first) + 1e-9:
            # the profile's heading command starts at the leg's start, and the robot comes onto
            # the leg short of it (its turn onto the leg not done): it turns from where it is,
            # and the drift of all of that turn runs along this leg
            back = turn_on_line(entry, psi_b, tangent, slide, safety, stopping=True)[0]
            _, ahead = turn_on_line(entry, psi_b, tangent, slide, 1.0, stopping=True)
            if ahead[-1][0] > length:
                back += rest(_profile_heading(ahead, ahead[-1][0] - length))
        elif plain[-1][0] > length:
            # (the profile then starts turning as the leg starts)
            begin = _profile_heading(plain, plain[-1][0] - length)
            if (psi_b - entry) * (psi_b - begin) > 0 and abs(entry - begin) > 1e-9:
                # the robot came onto the leg with a heading other than the profile's at its
                # start (its turn onto the leg, or the one before it, not yet done): the heading
                # command is the profile's from the start, so it turns on from there, and the
                # drift of all of that turn runs along this leg
                _, ahead = turn_on_line(entry, psi_b, tangent, slide, 1.0, stopping=True)
                back = turn_on_line(entry, psi_b, tangent, slide, safety, stopping=True)[0]
                if ahead[-1][0] > length:
                    back += rest(_profile_heading(ahead, ahead[-1][0] - length))
            else:
                back += rest(begin)
        command = _profile_heading(table, length)           # the heading command as the leg starts
        if table[-1][0] > length and abs(entry - psi_a) > 1e-9 and (
                abs(entry - psi_b) < 1e-9 or (entry - command) * (psi_b - command) > 0):
            # a leg shorter than the drift of the turn on its end, entered still facing that
            # turn's end, or short of the profile's command at the leg's start on its side (its
            # own turn at its start not begun: a short leg between two holds facing up or down):
            # the heading command is the profile's from the start, so the robot swings out to
            # it and back, the creep carrying it along the leg, and never makes the turn onto
            # the leg; where holding the line would drift it backwards the speed stops and it
            # creeps in place: judged by the path the guide drives (slide_path), when needed
            def swing():
                out = slide_path(entry, command, tangent, slide, t.origin)
                return off_polyline(out + slide_path(command, psi_b, tangent, slide, out[-1]), near(t.waypoint))
            return back, table, swing
        return back, table, back

    def near(i):
        """The polyline's points around the leg to waypoint i (0-based): the legs within two of
        it, which a turn's slide of centimetres can reach (a leg further along the polyline that
        passes near is not counted: the distance is then overestimated, never under), so the
        plan's work per waypoint stays bounded."""
        return points[max(0, i - 2):i + 4]

    def in_place(psi_b):
        """The slide (m, either way along the vertical) of a turn made at a point onto psi_b."""
        def rest(psi_a):
            back, table = turn_on_line(psi_a, psi_b, (1.0, 0.0), slide)
            return back + table[-1][0]
        return rest

    lagging = None          # the heading a drive just before ends with, its turn onto it not done
    for i, (X, Y, hold) in enumerate(waypoints):
        b = (X, Y)
        if math.hypot(X - a[0], Y - a[1]) > tolerance:
            tangent = _unit(a, b)
            # (backward slide, rank, heading, direction, profile, off the polyline)
            options = []
            # still turning onto the leg before, the robot makes the rest of that turn and this
            # one from the heading it has on reaching the corner: at the corner, or on the end of
            # that leg (both options below start from it)
            entering = psi if lagging is None else lagging
            for rank, (heading, direction) in enumerate(leg_headings(a, b, psi)):
                # at the start the robot stands, its heading known: the turn onto the first leg is
                # judged by the path the guide drives it on (slide_path); elsewhere the robot comes
                # into the turn moving, its heading off the plan's by the cross-track correction
                # and creeping as it slows: judged by the backward slide alone
                held = turn_on_line(entering, heading, tangent, slide)[0]
                off = held if tasks else \
                    (lambda h=heading, t=tangent, a=a, i=i: off_polyline(slide_path(entering, h, t, slide, a), near(i)))
                options.append((held, rank, heading, direction, None, off))
                # (from the heading the robot has on the end of the leg before, still turning onto
                # it where it lags: from that leg's planned heading, a turn onto a reversed leg
                # after a 3.2 cm leg looked like no turn at all and slid 5.9 cm when driven)
                earlier = on_leg_before(entering, heading, lambda p, h=heading, t=tangent: turn_on_line(p, h, t, slide)[0],
                                        PROFILE_SAFETY)
                if earlier is not None:
                    options.append((earlier[0], rank + 2, heading, direction, earlier[1], earlier[2]))
            back, _, heading, direction, profile, _ = choose(options, margin)
            if back > margin:
                raise PlanError(f"waypoint {i + 1} {_where(b)}: turning from heading {entering:.2f} rad onto the leg "
                                f"from {_where(a)} slides the robot about {100 * back:.0f} cm off the "
                                f"polyline (the downhill creep of a turn, {slide:g} m/rad; limit {100 * margin:g} cm), "
                                + ("still turning onto the leg before, which is shorter than that turn's drift"
                                   if lagging is not None else
                                   "whether it turns on the leg before or at the corner" if before is not None else
                                   "and there is no leg before it to make the turn on"))
            if lagging is not None:
                psi = entering      # the heading the turn onto this leg starts from
            if profile is not None:
                tasks[before] = replace(tasks[before], profile=profile)
            tasks.append(Task(DRIVE, b, heading, i, a, direction))
            lagging = None
            if profile is None:
                entries[len(tasks) - 1] = psi
                # a turn made at the leg's start whose drift along the leg is longer than the leg
                # is not done at its end: the robot reaches the next leg still turning onto this
                # one, HEADING_LAG behind the heading command, whose drift has carried it there
                _, table = turn_on_line(psi, heading, tangent, slide, stopping=True)
                if table[-1][0] > math.dist(a, b):
                    command = _profile_heading(table, table[-1][0] - math.dist(a, b))
                    lagging = command - math.copysign(min(HEADING_LAG, abs(command - psi)), heading - psi)
            before, psi = len(tasks) - 1, heading
        if hold > 0 or i + 1 == len(waypoints):
            nxt = (points[i + 1], points[i + 2]) if i + 2 < len(points) else None
            if nxt is not None and math.hypot(nxt[1][0] - nxt[0][0], nxt[1][1] - nxt[0][1]) <= tolerance:
                nxt = None
            options = []    # (backward slide, rank, heading, origin of the line held, profile, off the polyline)
            pinned_of = {}  # rank of an option turned by the hold itself -> its slide pinned on the vertical
            for rank, heading in enumerate(hold_headings(psi)):
                earlier = on_leg_before(psi, heading, in_place(heading), PROFILE_SAFETY)
                if earlier is not None and earlier[1][-1][0] <= tolerance:
                    # no drift to carry the robot along the leg before: the turn is made at b, by
                    # the hold, which holds the robot on the vertical through b (the drift is -1
                    # per radian there), from the heading it arrives with, the cross-track
                    # correction and the crab angle up to ARRIVAL further round (the red team's
                    # hold at the end of a 14 cm leg nearly down: planned from 0.25 rad, 1.5 cm;
                    # it arrived at 0.34 rad and slid 2.5 cm). A veto on this option once
                    # chosen, not a rank among the others (as a rank it moved a plan onto a
                    # worse option)
                    pinned_of[rank + 2] = slide * (abs(psi - heading) + ARRIVAL)
                if earlier is not None:     # turned on the approach: held on the vertical through b
                    options.append((earlier[0], rank + 2, heading, (b[0] - 1.0, b[1]), earlier[1], earlier[2]))
                if nxt is not None and abs(_unit(*nxt)[1]) < 0.02:
                    # turned at b onto a vertical next leg, which takes up the slide
                    t = _unit(*nxt)
                    back, table = turn_on_line(psi, heading, t, slide)
                    # what slides past the next leg's end is off the polyline too
                    back += max(0.0, table[-1][0] - math.dist(*nxt))
                    options.append((back, rank, heading, (b[0] - t[0], b[1] - t[1]), None, back))
                if abs(heading - psi) < 1e-9:
                    options.append((0.0, rank, heading, (b[0] - 1.0, b[1]), None, 0.0))
            if not options or min(o[0] for o in options) > margin:
                # turned in place at b (no leg to make the turn on, or none within margin): the
                # creep moves the robot off the point; along the vertical the hold drives it back,
                # across it the robot facing up or down cannot move, so what the turn leaves
                # across must stay within HOLD_ACROSS (a start a few hundredths of a radian off
                # facing up, with a hold where it stands)
                for rank, heading in enumerate(hold_headings(psi)):
                    path = slide_path(psi, heading, (1.0, 0.0), slide, b, IN_PLACE_SAFETY)
                    if abs(path[-1][1] - b[1]) <= HOLD_ACROSS:
                        off = off_polyline(path, near(i) if math.dist(points[max(0, i - 2)], b) > 0 else [b, b])
                        options.append((off, rank + 4, heading, (b[0] - 1.0, b[1]), None, off))
            if not options:
                turn = abs(hold_heading(psi) - psi)
                back, table = turn_on_line(psi, hold_heading(psi), (1.0, 0.0), slide)
                s = back + table[-1][0]         # the slide along the vertical, either way
                across = abs(slide_path(psi, hold_heading(psi), (1.0, 0.0), slide, b, IN_PLACE_SAFETY)[-1][1] - b[1])
                raise PlanError(f"waypoint {i + 1} {_where(b)}: holding needs the robot to face up or down, a turn of "
                                f"{turn:.2f} rad there that slides it about {100 * s:.0f} cm downhill and leaves it "
                                f"about {1000 * across:.1f} mm across the vertical through the point (at most "
                                f"{1000 * HOLD_ACROSS:g} mm: facing up or down it cannot move across; the creep of "
                                f"a turn, {slide:g} m/rad), and there is no leg before it to make the turn on "
                                "(nor a vertical leg after it to take up the slide)")
            back, chosen, heading, origin, profile, _ = choose(options, margin)
            if back <= margin < pinned_of.get(chosen, 0.0):
                back = pinned_of[chosen]
            if back > margin:
                raise PlanError(f"waypoint {i + 1} {_where(b)}: turning to face up or down for the hold slides the "
                                f"robot about {100 * back:.0f} cm off the polyline (the downhill creep of a "
                                f"turn, {slide:g} m/rad; limit {100 * margin:g} cm)")
            if profile is not None:
                tasks[before] = replace(tasks[before], profile=profile)
            tasks.append(Task(HOLD, b, heading, i, origin, hold=hold))
            before, psi, lagging = None, heading, None
        a = b
    return tasks


def choose(options, margin: float):
    """The option a turn is planned with, from (backward slide, rank, ..., off the polyline)
    tuples (the last a number, or a function that computes it): the least backward slide (ties within TIE by rank) if it is within ``margin``;
    else, of those whose path stays within ``margin`` of the polyline (the slide runs back
    along legs of the polyline, or the speed stops and the robot turns in place:
    :func:`slide_path`), the one nearest it, with that distance as its slide; else the least
    of those distances (beyond ``margin``: the plan refuses)."""
    best = min(options, key=lambda o: (max(round(o[0], 3), TIE), o[1]))
    if best[0] <= margin:
        return best
    # the distances off the polyline, computed only now (a path costs a few hundred distances)
    options = [o[:-1] + (o[-1]() if callable(o[-1]) else o[-1],) for o in options]
    nearest = min(options, key=lambda o: (max(round(o[-1], 3), TIE), o[1]))
    return (nearest[-1],) + nearest[1:]


def _profile_heading(profile, remaining: float) -> float:
    """The heading of a turn's profile ((drift still to come, heading) from its end back) at
    which the drift still to come is ``remaining`` (m), interpolated."""
    for (d0, h0), (d1, h1) in zip(profile, profile[1:]):
        if d1 >= remaining:
            return h0 if d1 <= d0 else h0 + (h1 - h0) * (remaining - d0) / (d1 - d0)
    return profile[-1][1]


def _profile_drift(profile, psi: float) -> float:
    """The drift still to come (m) of a turn's profile at heading psi (all of it before the
    turn, none after it)."""
    (_, end), (total, begin) = profile[0], profile[-1]
    if end == begin:
        return 0.0
    u = (psi - begin) / (end - begin)            # 0 at the turn's start, 1 at its end
    if u <= 0.0:
        return total
    if u >= 1.0:
        return 0.0
    k = (1.0 - u) * (len(profile) - 1)           # the samples are even in heading
    i = min(int(k), len(profile) - 2)
    return profile[i][0] + (profile[i + 1][0] - profile[i][0]) * (k - i)


#: rad: on the end of a leg with a profile, the speed drives the robot no nearer the corner than
#: where the profile's heading is this far round from the heading it has: the heading command
#: (a function of the distance left, ramped at turn_rate) can then lead the heading by about
#: twice the heading loop's lag (HEADING_LAG), no more; driven nearer at speed, the robot
#: outran the command and reached the corner with half its turn to make (a 1.15 m traverse into
#: a hold with a leg up after it, 2.9 kg: 0.87 rad left at the corner, 4.5 cm below it).
PROFILE_LEAD = 0.12


def _profile_hold_back(profile, psi: float) -> float:
    """How near the corner (m along the leg) the speed may drive the robot on the end of a leg
    with ``profile`` at heading psi: the larger of DRIVE_SHARE of the drift still to come there
    and the drift still to come PROFILE_LEAD further round."""
    (_, end), (_, begin) = profile[0], profile[-1]
    ahead = psi + math.copysign(PROFILE_LEAD, end - begin)
    return max(DRIVE_SHARE * _profile_drift(profile, psi), _profile_drift(profile, ahead))


def _paper_slide() -> float:
    """The slide of a turn (m/rad, holding.turn_slide) of the paper robot at its largest thrust."""
    p = Parameters()
    return round(turn_slide(p.m, p.g, p.mu_r, p.mu_s, adhesion_settings(p)["F_a_max"]), 4)


#: The guide's default slide (m/rad): the paper robot's (a mission binds its robot's).
PAPER_SLIDE = _paper_slide()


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
    * where each turn is made (at the start of the next leg, or on the end of the leg before
      with the heading a function of the distance left, a profile the creep's drift follows
      into the corner) is planned by :func:`plan` from the drift of the creep along the line
      (:func:`drift`; at the start the path the guide drives, :func:`slide_path`); what would
      slide the robot off the polyline is refused
      (PlanError) at the first step;
    * hold: at a waypoint with a hold time (and at the last one) the robot faces up or down
      (sideways it creeps: a wheel's lateral friction needs slip) and is held on the point along
      the vertical; the hold ends within a quarter step of its time;
    * progress: ``stalled`` while the distance to the task's point has not fallen by
      ``stall_distance`` for ``stall_time`` seconds (``stall_reason`` says why).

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
    slide: float = PAPER_SLIDE  # m/rad, the robot's downhill creep per radian of a turn facing sideways
    slide_margin: float = 0.02  # m, the most a turn may slide the robot off the polyline
    tasks: list = None          # the plan, made at the first step from the measured pose
    pose0: tuple = None         # (X, Y, psi) the plan was made from
    task: int = 0               # index of the current task
    held: float = 0.0           # s held at the current point
    done: bool = False
    psi_ref: float = 0.0        # rad, the (ramped) heading command
    v_ref: float = 0.0          # m/s, the (ramped) speed command
    crab: float = 0.0           # rad, filtered crab angle
    stall_time: float = 30.0    # s without progress after which the guide reports stalled
    stall_distance: float = 0.001  # m, the approach that counts as progress
    stall_turn: float = 0.1     # m per rad of heading still to turn at a hold, in the progress
    best: float = -1.0          # m, least error of the current task so far (< 0: not yet seen)
    since: float = 0.0          # s since the error last fell by stall_distance
    stalled: bool = False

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
        self.tasks = plan(self.waypoints, (X, Y), psi, self.tolerance, self.slide, self.slide_margin)
        self.task, self.held, self.done = 0, 0.0, False
        self.psi_ref, self.v_ref, self.crab = psi, 0.0, 0.0
        self.best, self.since, self.stalled = -1.0, 0.0, False

    def step(self, h: float, X: float, Y: float, psi: float, v_x: float = 0.0, v_y: float = 0.0):
        """(v_cmd, psi_cmd, manoeuvre) for the next h seconds from the measured pose (m, m, rad)
        and body velocity (m/s)."""
        if self.tasks is None:
            self.start(X, Y, psi)
        t = self.current
        a, b = t.origin, t.point
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        tX, tY = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        self._watch(h, t, math.hypot(b[0] - X, b[1] - Y)
                    + (self.stall_turn * abs(wrap(t.heading - psi)) if t.kind == HOLD else 0.0))
        remaining = (b[0] - X) * tX + (b[1] - Y) * tY       # m along the line to its end
        cross = (Y - a[1]) * tX - (X - a[0]) * tY          # m, > 0 left of the line (+90 deg)
        if math.hypot(v_x, v_y) > 0.02:
            measured = clamp(math.atan2(v_y, abs(v_x)) * (1.0 if v_x >= 0 else -1.0), -0.3, 0.3)
            self.crab += (measured - self.crab) * (1 - math.exp(-h / self.crab_tau))
        else:
            # too slow to measure it: it fades (a crab angle kept from a faster pace could point
            # the robot away from the line, with no speed to show it)
            self.crab -= self.crab * (1 - math.exp(-h / self.crab_tau))
        profiled = t.kind == DRIVE and t.profile is not None and remaining < t.profile[-1][0]
        if t.kind == DRIVE:
            # the speed stops the robot at the leg's end, or where the drift of the turn on its
            # end still to come at the present heading would carry it to the end
            d = max(remaining - (_profile_hold_back(t.profile, psi) if t.profile is not None else 0.0), 0.0)
            if t.profile is not None:
                # within HANDOVER of the turn's end the rest of it slides the robot a few
                # millimetres at most: it drives on into the corner (the heading command, a
                # function of the distance left, turns it on), not waiting for the last drift
                d = max(d, remaining * clamp(1.0 - abs(psi - t.profile[0][1]) / HANDOVER, 0.0, 1.0))
            # planned with half the ramp's deceleration, so that the ramp keeps up with it
            along = min(self.v_max, math.sqrt(self.accel * d), self.k_station * d)
            heading = t.heading + self.crab
        else:
            along = clamp(self.k_station * remaining, -self.v_station, self.v_station)
            heading = t.heading
        if profiled:
            # the turn onto the next heading, made on the end of this leg: the heading whose
            # drift still to come (the creep the speed turns into motion along the leg) is the
            # distance left, so the drift carries the robot into the corner as the turn ends
            heading = _profile_heading(t.profile, max(remaining, 0.0))
        else:
            # psi grows clockwise: a robot left of the line and moving along it turns right (+),
            # forwards or backwards; it corrects only while it moves along the line
            moving = clamp(along / 0.02, -1.0, 1.0)
            # the look-ahead grows with the speed (damping ratio about 0.8 with the heading loop)
            lookahead = max(self.lookahead, abs(self.v_ref) * self.lookahead_time)
            heading += moving * math.atan(cross / lookahead)
        self.psi_ref = toward(self.psi_ref, heading, self.turn_rate * h)
        aligned = max(0.0, math.cos(psi - heading)) ** 8      # drive on only once turned
        v = self._speed(psi, v_y, (tX, tY), along * aligned, -self.k_cross * cross)
        if t.kind == DRIVE and v * (math.cos(psi) * tX - math.sin(psi) * tY) < 0:
            v = 0.0             # never backwards along the leg: the plan's turns drift forwards
        self.v_ref = toward(self.v_ref, v, self.accel * h)
        turning = abs(wrap(heading - psi)) > 0.1
        nxt = self.tasks[self.task + 1] if self.task + 1 < len(self.tasks) else None
        if t.kind == DRIVE:
            turn_ahead = self.task + 1 < len(self.tasks) and self.tasks[self.task + 1].kind == HOLD and \
                abs(wrap(self.tasks[self.task + 1].heading - t.heading)) > 0.1
            manoeuvre = 1.0 - clamp((remaining - 0.02) / self.anticipation, 0.0, 1.0) if turn_ahead else 0.0
            if self.task + 1 < len(self.tasks) and self.tasks[self.task + 1].kind == DRIVE and \
                    abs(wrap(self.tasks[self.task + 1].heading - t.heading)) > 0.1:
                manoeuvre = 1.0 - clamp((remaining - 0.02) / self.anticipation, 0.0, 1.0)
            if t.profile is not None:
                manoeuvre = 1.0 - clamp((remaining - t.profile[-1][0]) / self.anticipation, 0.0, 1.0)
            if turning:
                manoeuvre = 1.0
            # a turn made on the end of the leg hands over to the next leg once nearly done: the
            # last millimetres of its drift come slowly, and the next leg takes up what is left
            # (at most slide_margin across it)
            if remaining <= self.tolerance or (
                    profiled and nxt is not None and nxt.kind == DRIVE and remaining < self.slide_margin
                    and abs(psi - t.profile[0][1]) < HANDOVER):
                self._next()
            return self.v_ref, self.psi_ref, manoeuvre
        if self.held > 0 or (self.psi_ref == heading and abs(wrap(heading - psi)) < self.heading_tolerance
                             and abs(remaining) <= self.tolerance and math.hypot(v_x, v_y) <= HOLD_SPEED):
            self.held += h
        # the hold ends at the end of the step nearest to its time: held time is the sum of the
        # steps, which a master's rounding of time can leave a hair short of or past the hold
        if self.held > 0 and self.held >= t.hold - HOLD_SLACK * h:
            if self.task + 1 < len(self.tasks):
                self._next()
            else:
                self.done = True
        return self.v_ref, self.psi_ref, 1.0 if turning else 0.0

    def _next(self):
        self.task += 1
        self.held = 0.0
        self.best, self.since = -1.0, 0.0

    def _watch(self, h: float, task: Task, error: float):
        """Progress: the task's error (m: the distance to its point, for a hold plus
        ``stall_turn`` per radian of heading still to turn) falls ``stall_distance`` below the
        least it had; a hold counts while it holds. ``stalled`` while there was none for
        ``stall_time`` seconds (false again once there is)."""
        if self.best < 0 or error < self.best - self.stall_distance or self.held > 0:
            self.best, self.since = error if self.best < 0 else min(error, self.best), 0.0
        else:
            self.since += h
        # (a step without progress first: a step of more than stall_time / HOLD_SLACK made the
        # bound negative, and the guide stalled at its first step "for 0.0 s"; red team 13)
        self.stalled = self.since > 0.0 and self.since >= self.stall_time - HOLD_SLACK * h

    @property
    def stall_reason(self) -> str:
        """Why the guide reports ``stalled`` (empty while it makes progress)."""
        if not self.stalled:
            return ""
        t = self.current
        what = "holding point" if t.kind == HOLD else "end of the leg to"
        return (f"no progress for {self.since:.1f} s towards the {what} waypoint {t.waypoint + 1} "
                f"({t.point[0]:g}, {t.point[1]:g}) m: within {self.stall_distance:g} m of the least distance "
                f"{self.best:.4f} m it had (stall_time = {self.stall_time:g} s)")

    def get_state(self):
        """Everything that determines the continuation, as plain numbers."""
        return (self.pose0, self.task, self.held, self.done, self.psi_ref, self.v_ref, self.crab,
                self.best, self.since)

    def set_state(self, state):
        pose0, task, held, done, psi_ref, v_ref, crab, best, since = state
        self.tasks = None
        if pose0 is not None:
            self.start(*pose0)
        self.task, self.held, self.done = task, held, done
        self.psi_ref, self.v_ref, self.crab = psi_ref, v_ref, crab
        self.best, self.since = best, since
        self.stalled = self.since >= self.stall_time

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


#: The adhesion controller's thrust settings for the paper robot (the FMU's defaults).
_PAPER_LIMITS = adhesion_settings(Parameters())


#: rad: how far the robot's heading trails the guide's heading command while the command turns
#: at its rate: the heading loop is first order (MotionController.T_psi), so at the ramp's
#: turn_rate the heading follows it T_psi behind (0.08 rad/s x 0.7 s = 0.056 rad; measured 0.056).
HEADING_LAG = WaypointGuide.turn_rate * MotionController.T_psi


@dataclass
class AdhesionController:
    """Sets the thrust F_a from the wheels' friction use S_f1..4, the normal forces and the
    guide's ``manoeuvre`` announcement.

    * friction: the friction force a wheel needs does not depend on F_a, so its use scales as
      1/F_a; the thrust that brings the largest use to ``S_ref`` is F_a max(S_f) / S_ref;
    * normal forces: the smallest one stays above ``margin`` (the thrust is four times margin
      plus the load transfer);
    * manoeuvre: a turn ahead raises the thrust towards ``F_a_max`` before it starts;
    * reserve: a loss of ``reserve`` N of thrust (a dip of the thrust unit, a gust pulling the
      robot off the wall) leaves the largest use at most ``S_after``: the friction the wheels use
      is F_a max(S_f) in thrust's worth, so the thrust is at least F_a max(S_f) / S_after +
      reserve. A dip acts faster than any lag can follow (at S_f = 1 the robot slides 5 mm in
      about 0.1 s), so a hold survives it only on thrust it already has;
    the largest of these, within [F_a_min, F_a_max], through a first-order lag ``tau`` and a
    rate limit ``rate`` (N/s) of the thrust actuator; lowered with the slower ``tau_down``.
    """
    # the defaults are the holding criterion's (wcr.control.holding) for the paper robot; a
    # mission writes those of its robot (wcr.cosim.mission)
    S_ref: float = _PAPER_LIMITS["S_ref"]        # friction use to aim at while driving and holding
    margin: float = _PAPER_LIMITS["margin"]      # N
    F_a_min: float = _PAPER_LIMITS["F_a_min"]    # N
    F_a_max: float = _PAPER_LIMITS["F_a_max"]    # N
    tau: float = 0.3           # s, thrust time constant when raising it
    tau_down: float = 2.0      # s, when lowering it (raise quickly, lower slowly: no wobble)
    rate: float = _PAPER_LIMITS["rate"]          # N/s, thrust rate limit
    F_a: float = _PAPER_LIMITS["F_a_start"]      # N, current thrust
    reserve: float = _PAPER_LIMITS["reserve"]    # N, loss of thrust a hold must survive
    S_after: float = _PAPER_LIMITS["S_after"]    # friction use to keep after losing the reserve

    def command(self, F_N, S_f, manoeuvre: float = 0.0) -> float:
        used = self.F_a * max(S_f)                   # N of thrust's worth of friction in use
        friction = used / self.S_ref
        reserve = used / self.S_after + self.reserve
        transfer = self.F_a / 4 - min(F_N)
        normal = 4 * (self.margin + transfer)
        anticipated = self.F_a_min + clamp(manoeuvre, 0.0, 1.0) * (self.F_a_max - self.F_a_min)
        return clamp(max(friction, reserve, normal, anticipated), self.F_a_min, self.F_a_max)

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

def plan_refusal(waypoints, start, **settings) -> str | None:
    """Why the guide (with ``settings``, WaypointGuide's) refuses to drive ``waypoints`` from
    ``start`` (X, Y, psi), or None."""
    g = WaypointGuide(list(waypoints), **settings)
    try:
        plan(g.waypoints, start[:2], start[2], g.tolerance, g.slide, g.slide_margin)
    except PlanError as exc:
        return str(exc)
    return None
