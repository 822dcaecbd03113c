"""The guide's waypoints as Real parameters in FMI 2's array style, for masters that cannot set a
String parameter (OMSimulator drops ssv:String values): ``wp_count`` (Integer) and
``wp_X[k]``, ``wp_Y[k]``, ``wp_hold[k]`` for k = 1 .. WP_ARRAY_MAX (m, m, s).

The one rule for which wins: **``wp_count`` >= 1 selects the arrays** (their first ``wp_count``
entries; the ``waypoints`` String is then ignored); ``wp_count`` = 0, the default, selects the
``waypoints`` String. A mission that writes both writes the same waypoints in both. A
``waypoints`` String given over an SSP's bindings (``wcr cosim --waypoints`` or ``--set``, the
``parameters`` of the Python API) replaces the arrays the SSP binds: ``wp_count`` becomes 0
unless it is given too (:func:`arrays_to_drop`), so the waypoints given are the ones driven.
"""
from __future__ import annotations

import math

from .controllers import WAYPOINT_RANGES, parse_waypoints

#: How many waypoints the array form holds (the String form holds up to MAX_WAYPOINTS).
WP_ARRAY_MAX = 32
COUNT = "wp_count"
FIELDS = ("X", "Y", "hold")


def array_name(field: str, k: int) -> str:
    """FMI 2's array-style name of waypoint k's (1-based) ``field`` ('X', 'Y' or 'hold')."""
    return f"wp_{field}[{k}]"


def array_names() -> list:
    """Every array element's name, waypoint by waypoint."""
    return [array_name(f, k) for k in range(1, WP_ARRAY_MAX + 1) for f in FIELDS]


def from_arrays(count: int, value) -> list:
    """The first ``count`` waypoints of the arrays as (X, Y, hold) tuples; ``value(name)`` gives an
    element's value. A ValueError names what is wrong in the words of the parameters."""
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= WP_ARRAY_MAX:
        raise ValueError(f"{COUNT} = {count!r}: the number of waypoints in the arrays wp_X, wp_Y, wp_hold "
                         f"must be an integer from 1 to {WP_ARRAY_MAX} (0: use the String 'waypoints')")
    points = []
    for k in range(1, count + 1):
        point = []
        for f in FIELDS:
            (low, high), unit, what = WAYPOINT_RANGES[f]
            name, v = array_name(f, k), value(array_name(f, k))
            if not (isinstance(v, (int, float)) and math.isfinite(v) and low <= v <= high):
                raise ValueError(f"{name} = {v!r} {unit}: the {what} of waypoint {k} must lie within "
                                 f"[{low:g}, {high:g}] {unit}")
            point.append(float(v))
        points.append(tuple(point))
    return points


def waypoints_of(text: str, count: int, value) -> list:
    """The guide's waypoints by the one rule: the arrays if ``count`` >= 1, else the String
    ``text`` (parse_waypoints); ``value(name)`` gives an array element's value."""
    if count == 0:
        return parse_waypoints(text)
    return from_arrays(count, value)


def as_arrays(points) -> dict:
    """The parameter values (name -> value) that give ``points`` ((X, Y, hold) tuples) in the
    array form; ValueError if there are more than WP_ARRAY_MAX."""
    points = list(points)
    if len(points) > WP_ARRAY_MAX:
        raise ValueError(f"{len(points)} waypoints: the array form holds at most {WP_ARRAY_MAX} "
                         "(the String 'waypoints' holds more)")
    values = {COUNT: len(points)}
    for k, point in enumerate(points, start=1):
        values.update({array_name(f, k): float(v) for f, v in zip(FIELDS, point)})
    return values


def arrays_to_drop(given, variables, bound) -> dict:
    """What to bind after a component's values ``given`` (the names set over the SSP's bindings)
    so that a ``waypoints`` String given wins over arrays the SSP selected: {COUNT: 0} where the
    String is given, the count is not, and the bindings (``bound``: name -> value) select the
    arrays; else {}. ``variables``: the component's variable names."""
    if "waypoints" in given and COUNT not in given and COUNT in variables and bound.get(COUNT, 0):
        return {COUNT: 0}
    return {}
