"""The holding criterion: the thrust F_a with which the wheels' friction holds a robot's weight on
the wall, and the adhesion controller's start value and limits that follow from it.

Plain functions of the robot's parameters (SI units); docs/controllers.md derives them. In short,
with the weight m g pulling along -X and the robot at rest at heading psi:

* friction (Eq. 7, the friction ellipse): the four wheels hold m g cos(psi) along the body x axis
  and m g sin(psi) across it; with one friction use S on every wheel, sum F_N = F_a (Eqs. 1-4),
  ((m g cos psi) / (mu_r F_a))^2 + ((m g sin psi) / (mu_s F_a))^2 = S^2, so

      F_a = (m g / S) sqrt((cos psi / mu_r)^2 + (sin psi / mu_s)^2)  <=  m g / (S min(mu_r, mu_s));

* normal forces (Eqs. 1-4 as solved in docs/model.md): the friction resultants (S_x, S_y) that
  hold the weight are at most m g each, so the least loaded wheel keeps at least
  F_a min(l_f, l_r) / (2 L) - m g H (1 / (2 L) + max(l_f, l_r) / (b L)) with L = l_f + l_r.

The adhesion controller is then given, for a heading it does not know (the worst one):
F_a_min, the thrust at which friction can just hold the weight (S = 1); F_a_start, the thrust
that holds it at the controller's aim S_ref from the first step; F_a_max, the thrust that holds
it at S_manoeuvre, the share of the friction gravity may take while a turn's scrub uses the rest
(the downhill creep during a turn is proportional to m g / (mu F_a), see docs/controllers.md)
and at which the weight takes at most S_TURN of the lateral friction mu_s F_a (that creep runs
across the heading, so its lateral friction bounds it whatever mu_r is); each at least the thrust that keeps a margin of half the weight on every wheel.
"""
from __future__ import annotations

import math

#: Share of the friction the weight may use while the robot turns (F_a_max): the creep of a
#: turn scales with it; 0.25 is that of the paper robot at 137 N, below the 0.29 of its former
#: fixed 120 N limit.
S_MANOEUVRE = 0.25
#: Share of the LATERAL friction mu_s F_a the weight may take while the robot turns (F_a_max):
#: a turn scrubs the wheels sideways and the robot creeps downhill across its heading by about
#: SLIDE_COEFFICIENT m g / (mu_s F_a) per radian (see turn_slide), so this bounds the slide of a
#: turn whatever mu_r is; 0.14 keeps the paper robot's 137.34 N (it gives 136.3 N there).
S_TURN = 0.14
#: The slide of a turn made at the guide's turn rate (0.08 rad/s) facing sideways, per unit of
#: m g / (mu_s F_a) and per radian: measured turning a quarter in place from sideways to up
#: (m 1-3 kg, mu_r 0.3-0.9, F_a 60-392 N: 0.47-0.67, more at low mu_r, where the turn's
#: lengthways slip takes more of the friction): SLIDE_BASE + SLIDE_PER_MU / mu_r.
SLIDE_BASE = 0.40
SLIDE_PER_MU = 0.07
#: Friction use the adhesion controller aims at (its S_ref), and so holds with from the start.
S_REF = 0.45
#: The smallest normal force the adhesion controller keeps on every wheel (its margin), as a share
#: of the weight m g: the load a disturbance shifts between the wheels grows with the mass.
MARGIN_SHARE = 0.5
#: s, the time in which the thrust may cross its whole range [F_a_min, F_a_max] (its rate limit).
SPAN_TIME = 0.9
#: N, the loss of thrust a hold must survive (issue 23: a 1 s dip of 50 N), and the friction use
#: the wheels may reach after it: a dip acts faster than the thrust's lag, so the thrust must
#: already hold the weight at S_AFTER with RESERVE less.
RESERVE = 50.0
S_AFTER = 0.8


def friction_thrust(m: float, g: float, mu_r: float, mu_s: float, S: float, psi: float | None = None) -> float:
    """The thrust F_a (N) at which the friction of the four wheels holds the weight of a robot of
    mass ``m`` (kg) under gravity ``g`` (m/s2) at rest with the friction use ``S`` (1, 0 < S <= 1)
    on every wheel, with the longitudinal and lateral friction coefficients ``mu_r``, ``mu_s`` (1),
    facing ``psi`` (rad, clockwise, 0 = up), or in the least favourable heading if ``psi`` is None.
    Infinite if a friction coefficient the heading needs is 0."""
    if not 0 < S <= 1:
        raise ValueError(f"S = {S!r}: a friction use must lie within (0, 1]")
    weight = m * g
    if psi is None:
        low = min(mu_r, mu_s)
        return weight / (S * low) if low > 0 else (0.0 if weight == 0 else math.inf)
    c, s = math.cos(psi), math.sin(psi)
    terms = []
    for component, mu in ((c, mu_r), (s, mu_s)):
        if abs(component) * weight > 0:
            if mu == 0:
                return math.inf
            terms.append(component / mu)
    return weight / S * math.hypot(*terms) if terms else 0.0


def normal_thrust(m: float, g: float, H: float, l_f: float, l_r: float, b: float, margin: float) -> float:
    """The thrust F_a (N) at which every wheel's normal force stays at least ``margin`` (N) while
    friction holds the weight m g (kg, m/s2) in any heading: the centre of mass ``H`` (m) above
    the wall, ``l_f``, ``l_r`` (m) from the axles, the wheels ``b`` (m) apart (Eqs. 1-4). Infinite
    if an axle is under the centre of mass (the other one then carries none of the thrust)."""
    L = l_f + l_r
    if min(l_f, l_r) <= 0:
        return math.inf
    transfer = m * g * H * (1 / (2 * L) + max(l_f, l_r) / (b * L))
    return 2 * L / min(l_f, l_r) * (margin + transfer)


def thrust_limits(m: float, g: float, mu_r: float, mu_s: float, H: float, l_f: float, l_r: float, b: float,
                  S_ref: float = S_REF, S_manoeuvre: float = S_MANOEUVRE, margin: float | None = None,
                  span_time: float = SPAN_TIME, reserve: float = RESERVE, S_after: float = S_AFTER) -> dict:
    """The adhesion controller's thrust settings (N, N/s) for a robot with these parameters (SI
    units, as :class:`wcr.physics.parameters.Parameters` names them): ``F_a_min`` (friction just
    holds the weight, S = 1), ``F_a_start`` (it holds it at S_ref), ``F_a_max`` (at S_manoeuvre),
    each in the least favourable heading and at least :func:`normal_thrust` for ``margin`` (N; by
    default MARGIN_SHARE m g), ``rate``, the rate limit that crosses [F_a_min, F_a_max] in
    ``span_time`` (s), and the ``S_ref`` and ``margin`` used."""
    if not 0 < S_manoeuvre < S_ref < S_after < 1:
        raise ValueError(f"S_manoeuvre = {S_manoeuvre!r}, S_ref = {S_ref!r}, S_after = {S_after!r}: the friction "
                         "uses must satisfy 0 < S_manoeuvre < S_ref < S_after < 1")
    if margin is None:
        margin = MARGIN_SHARE * m * g
    floor = normal_thrust(m, g, H, l_f, l_r, b, margin)
    low = max(friction_thrust(m, g, mu_r, mu_s, 1.0), floor)
    held = friction_thrust(m, g, mu_r, mu_s, S_after) + reserve        # survives a loss of the reserve
    start = max(friction_thrust(m, g, mu_r, mu_s, S_ref), held, floor)
    high = max(friction_thrust(m, g, mu_r, mu_s, S_manoeuvre), held, floor,
               m * g / (S_TURN * mu_s) if mu_s > 0 else 0.0)
    if high <= low:          # no weight to hold: the margin decides; keep a range to regulate in
        high = 2 * low
    return {"F_a_min": low, "F_a_start": start, "F_a_max": high, "rate": (high - low) / span_time,
            "S_ref": S_ref, "margin": margin, "reserve": reserve, "S_after": S_after}


def turn_slide(m: float, g: float, mu_r: float, mu_s: float, F_a: float) -> float:
    """How far (m) a robot of mass ``m`` (kg) under gravity ``g`` (m/s2), with the friction
    coefficients ``mu_r``, ``mu_s`` (1), creeps downhill per radian of a turn facing sideways at
    the thrust ``F_a`` (N): the scrub of the turn softens the lateral friction that holds the
    weight's part across the heading, so the creep grows as m g / (mu_s F_a) (measured,
    SLIDE_BASE + SLIDE_PER_MU / mu_r per unit); a heading psi creeps |sin psi| times that."""
    if F_a <= 0 or mu_s <= 0 or mu_r <= 0:
        return math.inf
    return (SLIDE_BASE + SLIDE_PER_MU / mu_r) * m * g / (mu_s * F_a)


def thrust_limits_of(p, **settings) -> dict:
    """:func:`thrust_limits` of a :class:`wcr.physics.parameters.Parameters` (or anything with
    its attribute names)."""
    return thrust_limits(p.m, p.g, p.mu_r, p.mu_s, p.H, p.l_f, p.l_r, p.b, **settings)


def adhesion_settings(p, **settings) -> dict:
    """The AdhesionController's parameters ``F_a_min``, ``F_a_start``, ``F_a_max`` (N), ``rate``
    (N/s), ``S_ref`` (1) and ``margin`` (N) for the robot ``p`` (:func:`thrust_limits_of`), the
    forces rounded up to 0.01 N, as missions write them and the FMU takes them as defaults."""
    limits = thrust_limits_of(p, **settings)
    return {name: (math.ceil(value * 100 - 1e-6) / 100 if name not in ("S_ref", "S_after") else value)
            for name, value in limits.items()}
