"""The closed-loop mission: robot, motion controller, waypoint guide and adhesion controller.

This module is the one description of the loops: ``wcr build`` (and build_fmu.py) writes them as
SSP archives, examples/closed_loop.ssp and examples/inspection_sweep.ssp in a source tree (next
to the FMUs, DIR/closed_loop.ssp, with ``--out DIR`` or for an installed wcr), which both the
project's master (wcr.cosim.master) and OSP libcosim run; ``wcr cosim`` writes a missing one first.
"""
from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from ..control.controllers import parse_waypoints
from ..control.holding import adhesion_settings, friction_thrust, turn_slide
from ..control.waypoint_arrays import COUNT, WP_ARRAY_MAX, arrays_to_drop, as_arrays
from ..physics.parameters import PARAMETERS, Parameters

from ..fmi.build import BUILD_DIR, PROJECT_DIR, in_source_tree
from .ssp import ComponentSpec, write_ssp

SSP_NAME = "closed_loop.ssp"
WAYPOINTS = "1.0,0.0,0; 1.0,-1.0,5; 0.2,-1.0,1"
STOP_TIME = 90.0
STEP = 0.01

SWEEP_NAME = "inspection_sweep.ssp"
#: The second mission, with the same controller FMUs: an inspection sweep of three vertical
#: lanes of 1 m, 0.3 m apart (up, across, down, across, up), holding at the end.
SWEEP_WAYPOINTS = "1.0,0.0,0; 1.0,-0.3,0; 0.0,-0.3,0; 0.0,-0.6,0; 1.0,-0.6,1"
SWEEP_STOP_TIME = 180.0    # s: done at 156 s (50 ms, Jacobi) with the holding criterion's thrust

#: Where the missions' SSP archives go unless told otherwise: examples/ of a source tree, else
#: next to the FMUs.
SSP_DIR = PROJECT_DIR / "examples" if in_source_tree() else BUILD_DIR


def default_path(sweep: bool = False) -> Path:
    """The mission's (or with ``sweep`` the inspection sweep's) SSP archive in SSP_DIR."""
    return SSP_DIR / (SWEEP_NAME if sweep else SSP_NAME)


SSP_PATH = default_path()

CONNECTIONS = (
    [("robot", n, "motion", n) for n in ("v_x", "psi", "omega")]
    + [("robot", n, "guide", n) for n in ("X", "Y", "psi", "v_x", "v_y")]
    + [("guide", "v_cmd", "motion", "v_cmd"), ("guide", "psi_cmd", "motion", "psi_cmd")]
    + [("motion", f"u_r{i}", "robot", f"u_r{i}") for i in range(1, 5)]
    + [("robot", f"F_N{i}", "adhesion", f"F_N{i}") for i in range(1, 5)]
    + [("robot", f"S_f{i}", "adhesion", f"S_f{i}") for i in range(1, 5)]
    + [("guide", "manoeuvre", "adhesion", "manoeuvre")]
    + [("adhesion", "F_a", "robot", "F_a")]
)
#: The plant constants the controllers use, each written from the robot's value of the same
#: parameter (one value, written to both: controller variable -> robot parameter).
PLANT_CONSTANTS = {"motion.mass": "robot.m", "motion.r": "robot.r", "motion.c_r": "robot.c_r", "motion.g": "robot.g"}
#: The robot's parameters the SSP binds explicitly: those a controller value follows from (the
#: plant constants above and the holding criterion's, wcr.control.holding).
ROBOT_PLANT = ("m", "r", "c_r", "g", "mu_r", "mu_s", "H", "l_f", "l_r", "b")
#: The adhesion controller's settings for the paper robot: the holding criterion's thrust
#: settings (F_a_start, F_a_min, F_a_max, rate, S_ref, margin) and its lags.
ADHESION = {**adhesion_settings(Parameters()), "tau": 0.3, "tau_down": 2.0}
#: What ``wcr cosim`` records by default: the pose, the robot's inputs as it receives them, its
#: normal forces and friction use, and the guide's commands.
RECORD = (["robot.X", "robot.Y", "robot.psi", "robot.v_x", "robot.v_y", "robot.omega"]
          + [f"robot.u_r{i}" for i in range(1, 5)] + ["robot.F_a"]
          + [f"robot.F_N{i}" for i in range(1, 5)] + [f"robot.S_f{i}" for i in range(1, 5)]
          + ["guide.v_cmd", "guide.psi_cmd", "guide.manoeuvre", "guide.waypoint", "guide.holding", "guide.done",
             "guide.stalled"])

#: The acceptance numbers of the missions (issue 15).
PATH_BAND = 0.03          # m, largest distance from the waypoint polyline
HOLD_RADIUS = 0.005       # m, at a holding waypoint during its hold, and at the end
TORQUE_VARIATION = 30.0   # N m, largest total variation of a wheel torque


def robot_of(parameters: dict | None = None) -> Parameters:
    """The robot's parameters: the paper's, with the ``robot.<name>`` values of ``parameters``
    (hierarchical names -> values) applied (ParameterError names a value the robot refuses)."""
    names = {p.name for p in PARAMETERS}
    changes = {k.split(".", 1)[1]: float(v) for k, v in (parameters or {}).items()
               if k.startswith("robot.") and k.split(".", 1)[1] in names}
    return Parameters().replace(**changes)


class NotHeld(ValueError):
    """A robot (a valid one) that no finite thrust holds as the adhesion controller must: its
    thrust settings (wcr.control.holding) would be infinite."""


def not_held_reason(p: Parameters) -> str:
    """Why no finite thrust holds the robot ``p`` on the wall with a normal force on every wheel,
    in the terms of its parameters (SI units)."""
    if min(p.mu_r, p.mu_s) * 1e300 < p.m * p.g:       # friction_thrust: m g / (S min(mu_r, mu_s))
        return (f"robot.mu_r = {p.mu_r:g}, robot.mu_s = {p.mu_s:g}: with a friction coefficient of (about) 0 no "
                f"thrust lets the wheels' friction hold the weight m g = {p.m * p.g:.4g} N in every heading, so "
                "the adhesion controller has no thrust settings")
    if min(p.l_f, p.l_r) * 1e300 < p.l_f + p.l_r:     # normal_thrust: 2 L / min(l_f, l_r) (...)
        return (f"robot.l_f = {p.l_f:g} m, robot.l_r = {p.l_r:g} m: with the centre of mass (about) over an "
                "axle no thrust keeps a normal force on every wheel, so the adhesion controller has no thrust "
                "settings")
    return "no finite thrust holds this robot on the wall, so the adhesion controller has no thrust settings"


def follow_robot(parameters: dict | None = None) -> dict:
    """``parameters`` (hierarchical names -> values, e.g. {'robot.m': 2.5}) completed with what
    follows from the robot's values and is not given itself: the controllers' copies of the plant
    constants (PLANT_CONSTANTS), the adhesion controller's thrust settings (the holding
    criterion, wcr.control.holding) and the guide's slide of a turn at the largest of them.
    What is given explicitly is kept as given."""
    given = dict(parameters or {})
    p = robot_of(given)
    follows = {copy: getattr(p, source.split(".", 1)[1]) for copy, source in PLANT_CONSTANTS.items()}
    try:
        thrust = adhesion_settings(p)
    except OverflowError:                 # an infinite thrust setting (math.ceil of inf)
        raise NotHeld(not_held_reason(p)) from None
    follows.update({f"adhesion.{k}": v for k, v in thrust.items()})
    # the guide's slide of a turn, at the largest thrust (wcr.control.holding.turn_slide)
    follows["guide.slide"] = round(turn_slide(p.m, p.g, p.mu_r, p.mu_s, given.get("adhesion.F_a_max", thrust["F_a_max"])), 4)
    return {**follows, **given}


def follow_robot_in(ssp_path, parameters: dict) -> dict:
    """``parameters`` (overrides 'component.variable' -> value for the SSP ``ssp_path``, as
    ``wcr cosim --set`` gives them) completed with what follows from a changed robot value in
    that SSP: every controller value of :func:`follow_robot` that the SSP has and that follows
    the SSP's own robot values (it equals what follows from them) follows the new ones; a value
    the SSP sets otherwise, or the overrides set, is kept. So ``--set robot.m=2.5`` on a mission
    written here changes the motion controller's mass and the thrust settings with it."""
    values = parameter_values(ssp_path)
    names = {p.name for p in PARAMETERS}
    robot_now = {k: v for k, v in values.items() if k.startswith("robot.") and k.split(".", 1)[1] in names}
    given = {k: v for k, v in parameters.items()}
    changed = {**robot_now, **{k: v for k, v in given.items() if k in robot_now or
                               (k.startswith("robot.") and k.split(".", 1)[1] in names)}}
    try:
        after = follow_robot(changed)
        before = follow_robot(robot_now)
    except NotHeld:
        if changed != robot_now and _holds(robot_now):
            raise                   # the values given make the robot one no thrust holds: say so
        return given                # the SSP's own robot: the SSP's settings are kept
    except (TypeError, ValueError):
        return given        # a robot value the robot refuses: the run says so, in its words
    out = dict(given)
    for name, value in after.items():
        if name in given or name not in values or name not in before:
            continue
        current = values[name]
        if isinstance(current, (int, float)) and math.isclose(current, before[name], rel_tol=1e-12, abs_tol=1e-12):
            if not math.isclose(value, current, rel_tol=1e-12, abs_tol=1e-12):
                out[name] = value
    if changed != robot_now:
        _reachable(changed, {k: v for k, v in given.items() if k in changed}, {**values, **out}, set(out) - set(given))
    return out


def _reachable(robot: dict, told: dict, values: dict, followed: set) -> None:
    """NotHeld, in the terms of the robot's values the user gave (``told``), where a controller value that
    follows from them (``followed``) lies outside the controller's range, or the motion
    controller's torque cannot hold the robot: the controller would refuse a number the user
    never wrote (red team 12: mu_r = 0.01 was refused as 'F_a_max = 6867 N: upper thrust limit
    must lie within [0.01, 5000] N')."""
    from ..fmi.variables import ADHESION_VARIABLES
    said = ", ".join(f"{k} = {v}" for k, v in told.items()) or "the robot's values"
    for v in ADHESION_VARIABLES:
        name = f"adhesion.{v.name}"
        value = values.get(name)
        if name in followed and isinstance(value, (int, float)) and not v.range[0] <= value <= v.range[1]:
            raise NotHeld(f"{said}: holding this robot takes the adhesion controller's {v.name} = {value:.4g} {v.unit}, "
                          f"beyond its range [{v.range[0]:g}, {v.range[1]:g}] {v.unit} (more friction, less mass, or "
                          f"--set {name}=... within the range)")
    p = robot_of(robot)
    hold = p.r * p.m * p.g / 4
    u_max, turn_max = values.get("motion.u_max"), values.get("motion.turn_max")
    if isinstance(u_max, (int, float)) and isinstance(turn_max, (int, float)) and not u_max - turn_max > hold:
        raise NotHeld(f"{said}: holding this robot against gravity takes r m g / 4 = {hold:.3g} N.m per wheel, more "
                      f"than the motion controller's u_max - turn_max = {u_max - turn_max:g} N.m leaves (a lighter "
                      "robot, or --set motion.u_max=... and motion.turn_max=...)")


def _holds(robot: dict) -> bool:
    """Whether the robot values ``robot`` ('robot.name' -> value) are a robot that finite thrust
    settings hold (not :class:`NotHeld`); a robot the robot refuses counts as holding (the run
    refuses it by itself)."""
    try:
        follow_robot(robot)
    except NotHeld:
        return False
    except (TypeError, ValueError):
        pass
    return True


def _waypoint_arrays(values: dict, given: dict) -> dict:
    """The guide's waypoints also in the array form (wp_count, wp_X[k], ...) for masters that cannot
    set Strings, from the String the mission writes, unless ``given`` sets the array form itself;
    more waypoints than the arrays hold: wp_count = 0 (the String alone)."""
    if any(k == f"guide.{COUNT}" or k.startswith("guide.wp_") for k in given):
        return {}
    points = parse_waypoints(values["guide.waypoints"])
    if len(points) > WP_ARRAY_MAX:
        return {f"guide.{COUNT}": 0}
    return {f"guide.{k}": v for k, v in as_arrays(points).items()}


def components(build_dir: Path = BUILD_DIR, waypoints: str = WAYPOINTS, parameters: dict | None = None):
    """The mission's four components with their parameter values: the defaults, ``parameters``
    (hierarchical names -> values) over them, and the values that follow from the robot's
    (:func:`follow_robot`): each plant constant is written once from the robot's value to the
    robot and to the controller that uses it."""
    p = robot_of(parameters)
    values = {"guide.waypoints": waypoints, "motion.u_max": 2.0, "robot.rtol": 1e-6,
              "adhesion.tau": ADHESION["tau"], "adhesion.tau_down": ADHESION["tau_down"],
              **{f"robot.{name}": getattr(p, name) for name in ROBOT_PLANT}}
    values.update(follow_robot(parameters))
    values.update(_waypoint_arrays(values, parameters or {}))
    fmus = FMU_FILES
    unknown = sorted(k for k in values if k.split(".", 1)[0] not in fmus or "." not in k)
    if unknown:
        raise ValueError(f"parameter {unknown[0]!r}: expected 'component.variable' of a component of the mission "
                         f"({', '.join(fmus)})")
    return [ComponentSpec(name, build_dir / fmu, {k.split(".", 1)[1]: v for k, v in values.items()
                                                  if k.split(".", 1)[0] == name})
            for name, fmu in fmus.items()]


#: The mission's components and the files of their FMUs in a build folder.
FMU_FILES = {"guide": "WaypointGuide.fmu", "motion": "MotionController.fmu", "adhesion": "AdhesionController.fmu",
             "robot": "WallClimbingRobot.fmu"}


def users_fmus(build_dir: Path = BUILD_DIR) -> dict:
    """component -> FMU of the mission's FMUs in ``build_dir`` that are the user's own: a file
    there that this wcr did not build (not the bytes the folder's manifest records): a guide of
    one's own copied over WaypointGuide.fmu, or one of ours the user edited (its start values in
    modelDescription.xml, say). Those are never rebuilt over: the mission runs them in place of
    ours (docs/controllers.md). Only a file whose bytes the manifest records as built there is
    ours to rebuild when its code is stale (red team 12: an edited FMU of ours was rebuilt
    silently, and the run reported a mission met with FMUs the user had not given)."""
    from ..fmi.build import built_here, trusted_build_dir
    build_dir = Path(build_dir)
    if trusted_build_dir(build_dir)[1] is not None:
        return {}               # the build refuses such a folder, saying why
    out = {}
    for component, name in FMU_FILES.items():
        fmu = build_dir / name
        if fmu.is_file() and not built_here(build_dir, name, fmu):
            out[component] = fmu
    return out


def _ensure_fmus(build_dir: Path) -> dict:
    """Build the mission's FMUs in ``build_dir`` where missing or stale, but none the user put
    there (:func:`users_fmus`, returned)."""
    from ..fmi.build import FMUS, build, build_lock, ensure_all, is_current
    users = users_fmus(build_dir)
    if not users:
        ensure_all(build_dir)
        return users
    with build_lock(build_dir):
        for spec in FMUS:
            fmu = Path(build_dir) / f"{spec.model_name}.fmu"
            if fmu not in users.values() and not is_current(fmu):
                build(spec, Path(build_dir))
    return users


def _fit_users_fmus(specs: list, users: dict):
    """The components ``specs`` and the mission's connections, fitted to the user's own FMUs
    ``users`` (component -> FMU): of such a component only the parameters its FMU has are bound
    and only the connections to inputs it has are made; an output the mission connects that its
    FMU lacks, or a guide without the mission's waypoints (``waypoints`` or ``wp_count``), is a
    ValueError naming it (the contract, docs/controllers.md)."""
    if not users:
        return specs, CONNECTIONS
    from fmpy import read_model_description

    from ..fmi.runner import check_fmu
    variables = {}
    for component, fmu in users.items():
        try:            # before fmpy's parser (lxml's defaults: an internal DTD's entities resolved)
            check_fmu(Path(fmu))
        except ValueError as exc:       # "<fmu>: why"
            why = str(exc).split(": ", 1)[-1]
            raise ValueError(f"{fmu} (your own {component}): {why}") from None
        try:
            md = read_model_description(str(fmu), validate=False)   # the master checks what it runs
        except Exception as exc:           # fmpy's errors have no common base: say what it said
            raise ValueError(f"{fmu} (your own {component}) is not an FMI 2.0 FMU fmpy can read: "
                             f"{' '.join(str(exc).split()) or type(exc).__name__}") from None
        variables[component] = {v.name: v.causality for v in md.modelVariables}
    connections = []
    for a, a_c, b, b_c in CONNECTIONS:
        if a in variables and variables[a].get(a_c) != "output":
            raise ValueError(f"{users[a]} (your own {a}) has no output {a_c!r}, which the mission connects to "
                             f"{b}.{b_c} (what a replacement must provide: docs/controllers.md)")
        if b in variables and variables[b].get(b_c) != "input":
            continue                       # an input it does not read: not connected
        connections.append((a, a_c, b, b_c))
    if "guide" in variables and not {"waypoints", COUNT} & set(variables["guide"]):
        raise ValueError(f"{users['guide']} (your own guide) has no parameter 'waypoints' (nor wp_count, "
                         "wp_X[k], ...): the mission's waypoints can be given to it, and judged, only so")
    fitted = [ComponentSpec(c.name, c.fmu, {k: v for k, v in c.parameters.items()
                                            if k in variables[c.name] and variables[c.name][k] in ("parameter", "input")})
              if c.name in variables else c for c in specs]
    return fitted, connections


def write(path: Path | None = None, build_dir: Path = BUILD_DIR, sweep: bool = False,
          parameters: dict | None = None) -> Path:
    """Write the mission's SSP archive (with ``sweep`` the inspection sweep's) to ``path``,
    by default :func:`default_path` for the default ``build_dir`` and ``build_dir/<name>.ssp``
    for another one, building the FMUs in ``build_dir` first where they are missing or stale
    (an FMU of the user's own there is run in place of ours, never built over: :func:`users_fmus`).
    ``parameters`` ('component.variable' -> value) change the mission's values; what follows
    from a changed robot parameter follows it (:func:`follow_robot`)."""
    build_dir = Path(build_dir)
    name, waypoints, stop = (SWEEP_NAME, SWEEP_WAYPOINTS, SWEEP_STOP_TIME) if sweep else (SSP_NAME, WAYPOINTS, STOP_TIME)
    if path is None:
        path = default_path(sweep) if build_dir == Path(BUILD_DIR) else build_dir / name
    users = _ensure_fmus(build_dir)
    specs, connections = _fit_users_fmus(components(build_dir, waypoints, parameters), users)
    written = write_ssp(path, name[:-4], specs, connections, stop, STEP)
    if Path(written).parent.resolve() == build_dir.resolve():
        from ..fmi.build import _record_built, build_lock
        with build_lock(build_dir):       # wcr wrote it: wcr cosim DIR may write it anew (stale_in)
            _record_built(build_dir, Path(written).name, Path(written))
    return written


def stale_in(ssp: Path, folder: Path) -> list:
    """The mission's FMU files of ``folder`` that the SSP ``ssp`` (written from them) carries in
    other bytes than the folder has now, e.g. a guide of one's own copied over the folder's
    WaypointGuide.fmu after the SSP was written: the SSP would run the old one."""
    import zipfile
    out = []
    try:
        with zipfile.ZipFile(ssp) as z:
            names = set(z.namelist())
            for name in FMU_FILES.values():
                fmu = Path(folder) / name
                member = f"resources/{name}"
                if fmu.is_file() and member in names and z.read(member) != fmu.read_bytes():
                    out.append(name)
    except (OSError, zipfile.BadZipFile):
        return []                 # not an archive: the master says so when it opens it
    return out




# --- judging a run ------------------------------------------------------------------------
#
# The checks read the robot alone: its pose, its inputs as it receives them and its normal
# forces, so that they judge any controller FMUs (docs/controllers.md). The mission they judge
# (waypoints, start pose, thrust bounds) is read from the SSP's parameter bindings.

#: The signals the mission's checks need, all of the robot: its pose, its inputs as it receives
#: them (wheel torques and thrust) and its normal forces.
REQUIRED_SIGNALS = (("robot.X", "robot.Y", "robot.psi") + tuple(f"robot.u_r{i}" for i in range(1, 5))
                    + ("robot.F_a",) + tuple(f"robot.F_N{i}" for i in range(1, 5)))


def write_mission(path: Path, waypoints, start=(0.0, 0.0, 0.0), stop_time: float = STOP_TIME, step: float = STEP,
                  robot: dict | None = None, guide: dict | None = None, motion: dict | None = None,
                  adhesion: dict | None = None, build_dir: Path = BUILD_DIR) -> Path:
    """Write a mission of one's own as an SSP archive at ``path``: the shipped controllers and
    robot, the ``waypoints`` (text 'X,Y,hold; ...' or (X, Y, hold) tuples, read by the guide's
    parser), the robot's start pose ``start`` (X, Y, psi in m, m, rad: its X_start, Y_start,
    psi_start) and parameter values per component (``robot``: e.g. {"m": 2.5, "mu_r": 0.35};
    ``guide``, ``motion``, ``adhesion``: the controllers' parameters), bound in the SSD over the
    missions' defaults (:func:`components`: the controllers' plant constants and thrust settings
    follow the robot's values unless bound). Builds the FMUs in ``build_dir`` where missing or stale;
    an FMU of one's own there (copied over ours: :func:`users_fmus`) is run in place of ours,
    with the parameters and connections it has (ValueError if it lacks what the contract needs)."""
    text = waypoints if isinstance(waypoints, str) else "; ".join(f"{X!r},{Y!r},{h!r}" for X, Y, h in waypoints)
    parse_waypoints(text)                   # refused here, in the parser's words, if malformed
    build_dir = Path(build_dir)
    users = _ensure_fmus(build_dir)
    parameters = {"robot.X_start": float(start[0]), "robot.Y_start": float(start[1]),
                  "robot.psi_start": float(start[2])}
    for name, values in (("robot", robot), ("guide", guide), ("motion", motion), ("adhesion", adhesion)):
        parameters.update({f"{name}.{k}": v for k, v in (values or {}).items()})
    # through components(): each plant constant written once from the robot's value, the thrust
    # settings of the holding criterion, the waypoints also as arrays
    specs, connections = _fit_users_fmus(components(build_dir, text, parameters), users)
    path = Path(path)
    return write_ssp(path, path.stem, specs, connections, stop_time, step)


def _segment_distance(X, Y, a, b):
    dX, dY = b[0] - a[0], b[1] - a[1]
    t = np.clip(((X - a[0]) * dX + (Y - a[1]) * dY) / (dX * dX + dY * dY), 0.0, 1.0)
    return np.hypot(X - (a[0] + t * dX), Y - (a[1] + t * dY))


def _polyline_distance(X, Y, points):
    """Distance (m) of each (X, Y) from the polyline through ``points`` (a single point: from it)."""
    # a leg whose squared length underflows to 0 (points 1e-170 m apart) is a point: its distance
    # would be 0/0 = NaN, and a NaN hid every miss of the path band from max()
    legs = [(a, b) for a, b in zip(points, points[1:]) if (b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 > 0]
    if not legs:
        return np.hypot(X - points[0][0], Y - points[0][1])
    return np.min([_segment_distance(X, Y, a, b) for a, b in legs], axis=0)


def _window_max(values, first, last):
    """max(values[first[j] : last[j] + 1]) for each j (index arrays, first <= last): a sparse
    table, O(n log n)."""
    levels = [np.asarray(values, dtype=float)]
    while (1 << len(levels)) <= len(values):
        half = 1 << (len(levels) - 1)
        previous = levels[-1]
        levels.append(np.maximum(previous[:-half], previous[half:]))
    length = last - first + 1
    level = np.floor(np.log2(length)).astype(int)
    out = np.empty(len(first))
    for k in np.unique(level):
        sel = level == k
        table = levels[k]
        out[sel] = np.maximum(table[first[sel]], table[last[sel] - (1 << k) + 1])
    return out


def _tightest_hold(t, distance, hold, after):
    """(d, start) of the holds of ``hold`` seconds beginning at or after ``after`` (s): d of the
    tightest (the least distance within which the robot stays for ``hold`` seconds), start of the
    first within HOLD_RADIUS if there is one, else of the tightest; (inf, None) if the run after
    ``after`` is shorter than ``hold``."""
    first = np.arange(np.searchsorted(t, after - 1e-12), len(t))
    last = np.searchsorted(t, t[first] + hold - 1e-9 * max(1.0, hold))
    fits = last < len(t)
    first, last = first[fits], last[fits]
    if not len(first):
        return math.inf, None
    widest = _window_max(distance, first, last)
    within = np.nonzero(widest <= HOLD_RADIUS)[0]
    tightest = int(np.argmin(widest))
    return float(widest[tightest]), float(t[first[int(within[0]) if len(within) else tightest]])


def _points(waypoints):
    return parse_waypoints(waypoints) if isinstance(waypoints, str) else [tuple(map(float, w)) for w in waypoints]


def measure(result, waypoints=WAYPOINTS, start=(0.0, 0.0)) -> dict:
    """The mission's numbers from a recorded run, from the robot's signals alone (columns of
    REQUIRED_SIGNALS): largest distance from the waypoint polyline from ``start`` (X, Y) through
    ``waypoints`` (text or (X, Y, hold) tuples) and when; per waypoint with a hold time its
    tightest hold (the least distance within which the robot stayed that long, after the
    waypoints before it, in order) and when the first hold within HOLD_RADIUS began (else the
    tightest); when each waypoint without one was first within
    PATH_BAND; end distance; total variation of each wheel torque; smallest normal force; range
    of the thrust the robot received over its steps; largest friction use (if recorded); the
    time the mission completed (the last hold ended, or the robot stayed within HOLD_RADIUS of
    the last waypoint to the end), None if it did not."""
    points = _points(waypoints)
    start = (float(start[0]), float(start[1]))
    t = np.asarray(result["time"], dtype=float)
    X, Y = np.asarray(result["robot.X"], dtype=float), np.asarray(result["robot.Y"], dtype=float)
    path = _polyline_distance(X, Y, [start] + [(wX, wY) for wX, wY, _ in points])
    holds, hold_starts, reached, after = {}, {}, {}, float(t[0])
    for i, (wX, wY, hold) in enumerate(points, start=1):
        distance = np.hypot(X - wX, Y - wY)
        if hold > 0:
            d, begin = _tightest_hold(t, distance, hold, after)
            holds[i], hold_starts[i] = d, begin
            if begin is not None:
                after = begin + hold
        else:
            near = np.nonzero((t >= after - 1e-12) & (distance <= PATH_BAND))[0]
            reached[i] = float(t[near[0]]) if len(near) else None
            if len(near):
                after = float(t[near[0]])
    wX, wY, last_hold = points[-1]
    end = float(math.hypot(X[-1] - wX, Y[-1] - wY))
    if last_hold > 0:
        n = len(points)
        done = hold_starts[n] + last_hold if holds[n] <= HOLD_RADIUS and hold_starts[n] is not None else None
    else:
        outside = np.nonzero(np.hypot(X - wX, Y - wY) > HOLD_RADIUS)[0]
        done = None if end > HOLD_RADIUS else float(t[outside[-1] + 1] if len(outside) else t[0])
    steps = slice(1, None) if len(t) > 1 else slice(None)   # row 0: before the first step
    F_a = np.asarray(result["robot.F_a"], dtype=float)[steps]
    names = set(result.dtype.names) if hasattr(result, "dtype") else set(result)
    normal = np.column_stack([np.asarray(result[f"robot.F_N{i}"], dtype=float) for i in range(1, 5)])
    return {"path": float(path.max()), "path_time": float(t[int(path.argmax())]),
            "holds": holds, "hold_starts": hold_starts, "reached": reached,
            "end": end, "end_position": (float(X[-1]), float(Y[-1])),
            "end_heading": float(result["robot.psi"][-1]) if "robot.psi" in names else None,
            "torque_variation": [float(np.abs(np.diff(result[f"robot.u_r{i}"])).sum()) for i in range(1, 5)],
            "F_N_min": float(normal.min()),
            "F_N_min_at": (int(normal.argmin()) % 4 + 1, float(t[int(normal.argmin()) // 4])),   # wheel, time
            "F_a": (float(F_a.min()), float(F_a.max())),
            "S_f_max": (float(max(np.max(result[f"robot.S_f{i}"]) for i in range(1, 5)))
                        if all(f"robot.S_f{i}" in names for i in range(1, 5)) else None),
            "stop_time": float(t[-1]), "done": done}


def check(numbers: dict, waypoints=WAYPOINTS, F_a_bounds=None) -> list:
    """The acceptance rules over :func:`measure`'s numbers, with the thrust bounds ``F_a_bounds``
    (low, high) in N (default the mission's adhesion controller's); the list of what failed, one
    line each in the user's terms (empty: the mission was met)."""
    low, high = F_a_bounds if F_a_bounds is not None else (ADHESION["F_a_min"], ADHESION["F_a_max"])
    problems = []
    if numbers["path"] > PATH_BAND:
        problems.append(f"the robot is {100 * numbers['path']:.1f} cm from the waypoint polyline at "
                        f"t = {numbers['path_time']:.2f} s (limit {100 * PATH_BAND:.0f} cm)")
    for i, (wX, wY, hold) in enumerate(_points(waypoints), start=1):
        where = f"waypoint {i} ({wX:g}, {wY:g})"
        if hold > 0 and numbers["hold_starts"].get(i) is None:
            problems.append(f"{where} was never held {hold:g} s: the run ended at t = {numbers['stop_time']:g} s, "
                            "before such a hold after the waypoints before it")
        elif hold > 0 and numbers["holds"][i] > HOLD_RADIUS:
            problems.append(f"{where} was not held {hold:g} s within {1000 * HOLD_RADIUS:.0f} mm: the tightest "
                            f"{hold:g} s the robot stayed within {1000 * numbers['holds'][i]:.1f} mm of it "
                            f"(from t = {numbers['hold_starts'][i]:.2f} s)")
        elif hold == 0 and i in numbers["reached"] and numbers["reached"][i] is None:
            problems.append(f"{where} was never reached in order: the robot did not come within "
                            f"{100 * PATH_BAND:.0f} cm of it after the waypoints before it")
    if numbers["end"] > HOLD_RADIUS:
        X, Y = numbers["end_position"]
        problems.append(f"the robot ends at ({X:.4f}, {Y:.4f}) m, {1000 * numbers['end']:.1f} mm from the last "
                        f"waypoint (limit {1000 * HOLD_RADIUS:.0f} mm)")
    worst = max(numbers["torque_variation"])
    if worst > TORQUE_VARIATION:
        wheel = numbers["torque_variation"].index(worst) + 1
        problems.append(f"the torque of wheel {wheel} varies by {worst:.1f} N m in total (limit "
                        f"{TORQUE_VARIATION:.0f} N m)")
    if not numbers["F_N_min"] > 0:
        wheel, when = numbers.get("F_N_min_at", (None, None))
        at = f", wheel {wheel} at t = {when:g} s" if wheel is not None else ""
        problems.append(f"a wheel lifted off (smallest normal force {numbers['F_N_min']:.2f} N{at})")
    F_low, F_high = numbers["F_a"]
    if F_low < low - 1e-9 or F_high > high + 1e-9 or not F_low > 0:
        problems.append(f"the thrust F_a the robot received left [{low:g}, {high:g}] N: {F_low:.2f}..{F_high:.2f} N")
    return problems


def _typed(kind, value):
    """A parameter value (a number, bool or text as an SSV or ``--set`` gives it) as its FMI type."""
    if kind == "Real":
        return float(value)
    if kind == "Integer":
        number = float(value)
        if number != int(number):
            raise ValueError(f"{value!r} is not a whole number")
        return int(number)
    if kind == "Boolean":
        if isinstance(value, str):
            if value.strip().lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"{value!r} is not true or false")
            return value.strip().lower() in ("true", "1")
        return bool(value)
    return str(value)


def parameter_values(ssp_path, parameters: dict | None = None) -> dict:
    """Every component parameter's value in the SSP (hierarchical names 'component.variable'):
    the FMU's start value, under the component's bindings, under the system's (SSP 1.0), under
    ``parameters`` (the same names; text or numbers, as ``wcr cosim --set`` gives them).
    Also returns the SSP's connections, as ``values['<connections>']``: (start element, start
    connector, end element, end connector) tuples. ValueError names what cannot be read."""
    import os
    st = os.stat(ssp_path)
    types, bound, connections = _read_bindings(str(ssp_path), st.st_mtime_ns, st.st_size)
    values = dict(bound)
    for name, value in (parameters or {}).items():
        values[name] = (None, value)
    given = {}
    for name in parameters or {}:
        comp, _, var = name.rpartition(".")
        given.setdefault(comp, set()).add(var)
    for comp, names in given.items():      # as the master binds them (waypoint_arrays' rule)
        own = {k.split(".", 1)[1] for k in values if k.startswith(comp + ".")}
        count = values.get(f"{comp}.{COUNT}")
        count = count[1] if isinstance(count, tuple) else count
        try:
            count = int(float(count)) if count is not None else 0
        except (TypeError, ValueError):
            count = 1                        # a text the typed check below refuses
        for var, value in arrays_to_drop(names, own, {COUNT: count}).items():
            values[f"{comp}.{var}"] = value
    for name, value in list(values.items()):
        if isinstance(value, tuple):
            kind = types.get(name, value[0] or "String")
            try:
                values[name] = _typed(kind, value[1])
            except (TypeError, ValueError) as exc:
                raise ValueError(f"parameter {name} = {value[1]!r}: not a value of its type {kind} ({exc})") from None
    values["<connections>"] = list(connections)
    return values


@functools.lru_cache(maxsize=16)
def _read_bindings(ssp_path: str, mtime_ns: int, size: int):
    """(types, values, connections) of an SSP archive: each parameter's FMI type and its start
    value as (type, text), or its bound value as the master reads it (wcr.cosim.master.load: the
    components' bindings under the system's); kept per file version (the judge reads it once)."""
    from .errors import CosimError
    from .master import load

    try:
        plan = load(Path(ssp_path))
    except CosimError as exc:
        raise ValueError(str(exc)) from None
    types, values = {}, {}
    for c in plan.system.components:
        for v in plan.model(c.name).md.modelVariables:
            if v.causality == "parameter":
                name = f"{c.name}.{v.name}"
                types[name] = v.type
                if v.start is not None:
                    values[name] = (v.type, v.start)
        for variable, value in plan.parameters[c.name].items():
            values[f"{c.name}.{variable}"] = value
    connections = tuple((k.start, k.start_connector, k.end, k.end_connector) for k in plan.system.connections)
    return types, values, connections


def mission_of(ssp_path, parameters: dict | None = None) -> dict:
    """The mission an SSP gives (with ``parameters`` over its bindings): 'waypoints' ((X, Y, hold)
    tuples), 'start' (X, Y, psi) of the robot, 'F_a_bounds' (low, high) in N and 'guide' (the
    component whose waypoints they are). The waypoints are a component's ``waypoints`` String or
    its arrays ``wp_count``, ``wp_X[k]``, ... (the one rule of wcr.control.waypoint_arrays); the
    thrust bounds are ``F_a_min``, ``F_a_max`` of the component that feeds robot.F_a, else the
    robot's accepted range. ValueError says what the SSP lacks, in one line."""
    from ..control.waypoint_arrays import waypoints_of
    values = parameter_values(ssp_path, parameters)
    components = list(dict.fromkeys(k.split(".", 1)[0] for k in values if "." in k))
    if "robot" not in components:
        raise ValueError(f"the SSP has no component 'robot' (components: {', '.join(components)}): the mission's "
                         "checks judge the robot's signals robot.X, robot.Y, ...")
    guides = [c for c in components if f"{c}.waypoints" in values or f"{c}.{COUNT}" in values]
    if not guides:
        raise ValueError("no component of the SSP has the parameter 'waypoints' (or wp_count, wp_X[k], wp_Y[k], "
                         "wp_hold[k]): the checks need the mission's waypoints")
    guide = "guide" if "guide" in guides else guides[0]

    def value(name):
        return values.get(f"{guide}.{name}", 0.0)
    try:
        points = waypoints_of(values.get(f"{guide}.waypoints", ""), int(values.get(f"{guide}.{COUNT}", 0)), value)
    except ValueError as exc:
        raise ValueError(f"{guide}'s waypoints: {exc}") from None
    start = tuple(float(values.get(f"robot.{n}_start", 0.0)) for n in ("X", "Y", "psi"))
    feeds = [a for a, a_c, b, b_c in values["<connections>"] if (b, b_c) == ("robot", "F_a")]
    source = feeds[0] if feeds else None
    if source is not None and f"{source}.F_a_min" in values and f"{source}.F_a_max" in values:
        bounds = (float(values[f"{source}.F_a_min"]), float(values[f"{source}.F_a_max"]))
    else:
        from ..physics.parameters import INPUT_RANGES
        bounds = INPUT_RANGES["F_a"]
    return {"waypoints": points, "start": start, "F_a_bounds": bounds, "guide": guide}


def _fed_robot_inputs(values: dict) -> set:
    """The robot's connectors that a connection feeds, in the ``values`` of parameter_values."""
    return {b_c for _, _, b, b_c in values["<connections>"] if b == "robot"}


def _robot_in(values: dict) -> Parameters:
    """robot_of the robot's values among ``values`` (parameter_values)."""
    return robot_of({k: v for k, v in values.items() if k.startswith("robot.")})


def _is_projects(md, model_name: str) -> bool:
    """True if ``md`` (a component's model description) is the project's controller FMU
    ``model_name``: its model name and the description its slave class gives it."""
    from ..fmi.controller_slaves import AdhesionSlave, GuideSlave, MotionSlave
    slave = {"MotionController": MotionSlave, "WaypointGuide": GuideSlave,
             "AdhesionController": AdhesionSlave}[model_name]
    return md.modelName == model_name and md.description == slave.description


def held_against_external_force(ssp_path, parameters: dict | None = None) -> str | None:
    """Why the robot of the SSP's mission (with ``parameters`` over its bindings) cannot hold on
    the wall at all against its constant external force (robot.F_dX, robot.F_dY: world frame, N,
    as bound or set and fed by no connection), or None where it can or nothing is known of it.

    Holding at rest takes the wheels' lengthways friction, facing along the load (the weight
    m g down the wall, -X, plus the force): the load |(F_dX - m g, F_dY)| must not exceed
    mu_r F_a_max, the friction at the largest thrust the component feeding robot.F_a gives
    (friction use S = 1: holding.friction_thrust facing along the load). Beyond it the robot
    slides whatever the controllers do, so a mission is refused before the run rather than
    driven into a fall. A force fed by a connection (a gust from an FMU) varies and is not judged."""
    try:
        values = parameter_values(ssp_path, parameters)
        bounds = mission_of(ssp_path, parameters)["F_a_bounds"]
    except (OSError, ValueError):
        return None                          # no mission (or an SSP the run refuses by itself)
    if {"F_dX", "F_dY"} & _fed_robot_inputs(values):
        return None
    try:
        p = _robot_in(values)
    except (TypeError, ValueError):
        return None                          # a robot the run refuses by itself, in its own words
    F_dX, F_dY = (float(values.get(f"robot.{n}", 0.0)) for n in ("F_dX", "F_dY"))
    load = math.hypot(F_dX - p.m * p.g, F_dY)
    F_a_max = float(bounds[1])
    needed = friction_thrust(load / p.g, p.g, p.mu_r, p.mu_s, 1.0, 0.0) if p.g > 0 else load / p.mu_r
    if not (math.isfinite(F_a_max) and needed > F_a_max):
        return None
    return (f"robot.F_dX = {F_dX:g} N, robot.F_dY = {F_dY:g} N: with the weight m g = {p.m * p.g:.4g} N the "
            f"wheels would have to hold {load:.4g} N, more than their friction at the largest thrust "
            f"(mu_r F_a_max = {p.mu_r:g} x {F_a_max:g} N = {p.mu_r * F_a_max:.4g} N): the robot cannot "
            "hold anywhere on the wall, whatever its controllers do")


def creeps_at_holds(ssp_path, parameters: dict | None = None, plan=None) -> str | None:
    """Why the project's guide cannot keep the robot of the SSP's mission (with ``parameters``
    over its bindings) at a holding waypoint against its constant sideways external force
    (robot.F_dY, as bound or set and fed by no connection), or None where it can, where the
    guide is not the project's (``plan``, the checked system: its FMU's model name and
    description; None: not known, not judged), or where nothing is known of it.

    The guide holds facing up or down (psi = 0 or pi), so a force across the wall, F_dY, lies
    across the robot and only the wheels' sideways friction can carry it. Sideways friction
    pushes back only while the contacts slide: the friction of a wheel is at most
    mu_s F_N s_f(|s|) s_y / |s| <= mu_s F_N (2/pi) atan(k_s s_y), so carrying |F_dY| with the
    largest thrust (sum F_N = F_a_max) takes a sideways creep of at least
    s_y = tan(pi |F_dY| / (2 mu_s F_a_max)) / k_s. A hold of T seconds then drifts at least
    s_y T; beyond 2 HOLD_RADIUS it misses the hold whatever the controllers do (red team 13: a
    20 N pull across the wall, under half the friction, ran 34 s and ended in "no progress")."""
    if plan is None:
        return None
    try:
        m = mission_of(ssp_path, parameters)
        values = parameter_values(ssp_path, parameters)
        md = plan.model(m["guide"]).md
    except (OSError, ValueError, KeyError, StopIteration):
        return None
    if not _is_projects(md, "WaypointGuide"):
        return None                          # a guide of one's own: its way of holding is not known
    if "F_dY" in _fed_robot_inputs(values):
        return None
    try:
        p = _robot_in(values)
        F_dY = float(values.get("robot.F_dY", 0.0))
    except (TypeError, ValueError):
        return None
    F_a_max = float(m["F_a_bounds"][1])
    holds = [(k, w) for k, w in enumerate(m["waypoints"], 1) if w[2] > 0]
    if F_dY == 0 or not holds or not (math.isfinite(F_a_max) and F_a_max > 0 and p.k_s > 0):
        return None
    use = abs(F_dY) / (p.mu_s * F_a_max)
    said = (f"robot.F_dY = {F_dY:g} N across the wall: the guide holds facing up or down, so only the wheels' "
            "sideways friction carries it")
    if use >= 1.0:
        return (f"{said}, and that is at most mu_s F_a_max = {p.mu_s:g} x {F_a_max:g} N = {p.mu_s * F_a_max:.4g} N "
                "with the largest thrust: the robot slides off every hold")
    creep = math.tan(0.5 * math.pi * use) / p.k_s
    k, (X, Y, hold) = max(holds, key=lambda item: item[1][2])
    if creep * hold <= 2 * HOLD_RADIUS:
        return None
    return (f"{said}, which pushes back only while the wheels slide sideways: at least {creep * 1e3:.2g} mm/s with "
            f"the largest thrust (F_a_max = {F_a_max:g} N, mu_s = {p.mu_s:g}, k_s = {p.k_s:g} s/m), so "
            f"{creep * hold * 1e3:.2g} mm over the {hold:g} s hold at waypoint {k} ({X:g}, {Y:g}) m, more than "
            f"the {2 * HOLD_RADIUS * 1e3:g} mm a hold within {HOLD_RADIUS * 1e3:g} mm of its waypoint allows")


def slides_at_the_start(ssp_path, parameters: dict | None = None, plan=None) -> str | None:
    """Why the project's adhesion controller lets the robot of the SSP's mission slide down the
    wall at its start against its constant external force along the wall (robot.F_dX, as bound or
    set and fed by no connection), or None where it does not, where the component feeding
    robot.F_a is not the project's AdhesionController (``plan``: its FMU's model name and
    description; None: not judged), or where nothing is known of it.

    Before the first step the robot gets the controller's F_a_start (docs/controllers.md), which
    then rises through a first-order lag: the wheels' lengthways friction at that thrust,
    mu_r F_a_start, must carry the load along the wall |F_dX - m g| from the first step, else the
    robot slides until the thrust has risen (red team 13: F_dX = -30 N, within the friction at
    F_a_max, ran off the path by 5.7 cm; -45 N slid 2.15 m down the wall)."""
    if plan is None:
        return None
    try:
        values = parameter_values(ssp_path, parameters)
        feeds = [a for a, _, b, b_c in values["<connections>"] if (b, b_c) == ("robot", "F_a")]
        if not feeds or "F_dX" in _fed_robot_inputs(values):
            return None
        if not _is_projects(plan.model(feeds[0]).md, "AdhesionController"):
            return None                      # a thrust law of one's own: its start is not known
        p = _robot_in(values)
        F_dX = float(values.get("robot.F_dX", 0.0))
        F_a_start = float(values[f"{feeds[0]}.F_a_start"])
    except (OSError, ValueError, KeyError, TypeError, StopIteration):
        return None
    load = abs(F_dX - p.m * p.g)
    if F_dX == 0 or not math.isfinite(F_a_start) or p.mu_r * F_a_start >= load:
        return None
    return (f"robot.F_dX = {F_dX:g} N: with the weight m g = {p.m * p.g:.4g} N the wheels must hold {load:.4g} N "
            f"along the wall from the first step, but the thrust starts at {feeds[0]}.F_a_start = {F_a_start:g} N, "
            f"whose friction is mu_r F_a_start = {p.mu_r * F_a_start:.4g} N: the robot slides until the thrust has "
            f"risen (set {feeds[0]}.F_a_start to at least {load / p.mu_r:.4g} N)")


#: The longest communication step the project's controllers are checked at (the mission met
#: every number at 100 ms, missed the path at 200 ms and fell at 500 ms in red team 13's and
#: this session's runs): their gains are tuned for 1-50 ms (docs/cosimulation.md).
CHECKED_STEP = 0.1


def step_beyond_the_controllers(plan, step: float) -> str | None:
    """A warning for a communication step longer than CHECKED_STEP where the component driving the
    robot's wheels is the project's MotionController (``plan``: the checked system), or None."""
    if not step > CHECKED_STEP:
        return None
    try:
        feeds = [c for c in plan.system.connections if (c.end, c.end_connector) == ("robot", "u_r1")]
        md = plan.model(feeds[0].start).md if feeds else None
    except (AttributeError, KeyError, StopIteration):
        return None
    if md is None or not _is_projects(md, "MotionController"):
        return None
    return (f"--step {step:g} s is longer than the {CHECKED_STEP * 1e3:g} ms the project's controllers are checked "
            "at (tuned for 1-50 ms: their one-step-delayed loops lose the robot at long steps): a miss or a "
            "stall of this run may be the step's")


def judge(result, ssp_path, parameters: dict | None = None) -> list:
    """What a run of the SSP ``ssp_path`` (with ``parameters``, 'component.variable' -> value,
    over its bindings) missed of its mission, one line each in the user's terms; empty: the
    mission was met. ``result`` is the recorded run (a structured array or a mapping of
    columns with 'time' and REQUIRED_SIGNALS); the mission (waypoints, start pose, thrust
    bounds) is :func:`mission_of` the SSP. The checks read the robot's signals alone, so they
    judge any controller FMUs: within PATH_BAND of the polyline from the start through the
    waypoints, each hold within HOLD_RADIUS for its time (in order), the end within HOLD_RADIUS
    of the last waypoint, each wheel torque's total variation within TORQUE_VARIATION, every
    normal force > 0, the thrust the robot received within the bounds."""
    try:
        names = set(result.dtype.names) if hasattr(result, "dtype") else set(result)
    except TypeError:
        return ["the run's result is not a table of recorded signals"]
    missing = [s for s in ("time",) + REQUIRED_SIGNALS if s not in names]
    if missing:
        return [f"the run did not record {', '.join(missing)}: the mission's checks need "
                f"{', '.join(REQUIRED_SIGNALS)}"]
    if len(result["time"]) < 2:
        return ["the run recorded fewer than two communication points: nothing to judge"]
    try:
        m = mission_of(ssp_path, parameters)
    except ValueError as exc:
        return [f"cannot judge the mission: {exc}"]
    numbers = measure(result, m["waypoints"], m["start"][:2])
    return check(numbers, m["waypoints"], m["F_a_bounds"])
