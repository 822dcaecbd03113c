"""The closed-loop mission: robot, motion controller, waypoint guide and adhesion controller.

This module is the one description of the loops: ``wcr build`` (and build_fmu.py) writes them as
SSP archives, examples/closed_loop.ssp and examples/inspection_sweep.ssp in a source tree (next
to the FMUs, DIR/closed_loop.ssp, with ``--out DIR`` or for an installed wcr), which both the
project's master (wcr.cosim.master) and OSP libcosim run; ``wcr cosim`` writes a missing one first.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..control.controllers import parse_waypoints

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
SWEEP_STOP_TIME = 150.0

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
ADHESION = {"S_ref": 0.45, "margin": 10.0, "F_a_min": 30.0, "F_a_max": 120.0, "tau": 0.3, "tau_down": 2.0, "rate": 100.0,
            "F_a_start": 51.5}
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


def components(build_dir: Path = BUILD_DIR, waypoints: str = WAYPOINTS):
    return [ComponentSpec("guide", build_dir / "WaypointGuide.fmu", {"waypoints": waypoints}),
            ComponentSpec("motion", build_dir / "MotionController.fmu", {"u_max": 2.0}),
            ComponentSpec("adhesion", build_dir / "AdhesionController.fmu", dict(ADHESION)),
            ComponentSpec("robot", build_dir / "WallClimbingRobot.fmu", {"rtol": 1e-6})]


def write(path: Path | None = None, build_dir: Path = BUILD_DIR, sweep: bool = False) -> Path:
    """Write the mission's SSP archive (with ``sweep`` the inspection sweep's) to ``path``,
    by default :func:`default_path` for the default ``build_dir`` and ``build_dir/<name>.ssp``
    for another one, building the FMUs in ``build_dir`` first where they are missing or stale."""
    from ..fmi.build import ensure_all
    build_dir = Path(build_dir)
    name, waypoints, stop = (SWEEP_NAME, SWEEP_WAYPOINTS, SWEEP_STOP_TIME) if sweep else (SSP_NAME, WAYPOINTS, STOP_TIME)
    if path is None:
        path = default_path(sweep) if build_dir == Path(BUILD_DIR) else build_dir / name
    ensure_all(build_dir)
    return write_ssp(path, name[:-4], components(build_dir, waypoints), CONNECTIONS, stop, STEP)


def write_mission(path: Path, waypoints, start=(0.0, 0.0, 0.0), stop_time: float = STOP_TIME, step: float = STEP,
                  robot: dict | None = None, guide: dict | None = None, motion: dict | None = None,
                  adhesion: dict | None = None, build_dir: Path = BUILD_DIR) -> Path:
    """Write a mission of one's own as an SSP archive at ``path``: the shipped controllers and
    robot, the ``waypoints`` (text 'X,Y,hold; ...' or (X, Y, hold) tuples, read by the guide's
    parser), the robot's start pose ``start`` (X, Y, psi in m, m, rad: its X_start, Y_start,
    psi_start) and parameter values per component (``robot``: e.g. {"m": 2.5, "mu_r": 0.35};
    ``guide``, ``motion``, ``adhesion``: the controllers' parameters), bound in the SSD over the
    missions' defaults. The motion controller's feed-forward mass follows the robot's m unless
    ``motion`` binds it. Builds the FMUs in ``build_dir`` where they are missing or stale."""
    from ..fmi.build import ensure_all
    text = waypoints if isinstance(waypoints, str) else "; ".join(f"{X!r},{Y!r},{h!r}" for X, Y, h in waypoints)
    parse_waypoints(text)                   # refused here, in the parser's words, if malformed
    build_dir = Path(build_dir)
    ensure_all(build_dir)
    robot = {"rtol": 1e-6, "X_start": float(start[0]), "Y_start": float(start[1]), "psi_start": float(start[2]),
             **(robot or {})}
    specs = [ComponentSpec("guide", build_dir / "WaypointGuide.fmu", {"waypoints": text, **(guide or {})}),
             ComponentSpec("motion", build_dir / "MotionController.fmu",
                           {"u_max": 2.0, **({"mass": robot["m"]} if "m" in robot else {}), **(motion or {})}),
             ComponentSpec("adhesion", build_dir / "AdhesionController.fmu", {**ADHESION, **(adhesion or {})}),
             ComponentSpec("robot", build_dir / "WallClimbingRobot.fmu", robot)]
    path = Path(path)
    return write_ssp(path, path.stem, specs, CONNECTIONS, stop_time, step)


def _segment_distance(X, Y, a, b):
    dX, dY = b[0] - a[0], b[1] - a[1]
    t = np.clip(((X - a[0]) * dX + (Y - a[1]) * dY) / (dX * dX + dY * dY), 0.0, 1.0)
    return np.hypot(X - (a[0] + t * dX), Y - (a[1] + t * dY))


def measure(result, waypoints: str = WAYPOINTS, start=(0.0, 0.0)) -> dict:
    """The mission's numbers from a recorded run (columns of RECORD): distance from the
    waypoint polyline, distance from each holding waypoint during its hold, end distance, total
    variation of each wheel torque, smallest normal force, thrust range, largest friction use,
    the time the mission completed (None: it did not)."""
    points = [tuple(start)] + [(X, Y) for X, Y, _ in parse_waypoints(waypoints)]
    X, Y = np.asarray(result["robot.X"]), np.asarray(result["robot.Y"])
    path = np.min([_segment_distance(X, Y, points[i], points[i + 1]) for i in range(len(points) - 1)], axis=0)
    holds = {}
    holding, index = np.asarray(result["guide.holding"]) > 0.5, np.asarray(result["guide.waypoint"])
    for i, (wX, wY, hold) in enumerate(parse_waypoints(waypoints), start=1):
        mask = holding & (np.round(index) == i)
        if hold > 0 and mask.any():
            holds[i] = float(np.hypot(X[mask] - wX, Y[mask] - wY).max())
    done = np.asarray(result["guide.done"]) > 0.5
    return {"path": float(path.max()), "path_time": float(result["time"][path.argmax()]),
            "holds": holds, "end": float(math.hypot(X[-1] - points[-1][0], Y[-1] - points[-1][1])),
            "end_position": (float(X[-1]), float(Y[-1])),
            "torque_variation": [float(np.abs(np.diff(result[f"robot.u_r{i}"])).sum()) for i in range(1, 5)],
            "F_N_min": float(min(np.min(result[f"robot.F_N{i}"]) for i in range(1, 5))),
            "F_a": (float(np.min(result["robot.F_a"])), float(np.max(result["robot.F_a"]))),
            "S_f_max": float(max(np.max(result[f"robot.S_f{i}"]) for i in range(1, 5))),
            "done": float(result["time"][done.argmax()]) if done.any() else None}


def check(numbers: dict, waypoints: str = WAYPOINTS) -> list:
    """The acceptance rules over :func:`measure`'s numbers; the list of what failed."""
    problems = []
    if numbers["path"] > PATH_BAND:
        problems.append(f"the robot is {100 * numbers['path']:.1f} cm from the waypoint polyline at "
                        f"t = {numbers['path_time']:.2f} s (limit {100 * PATH_BAND:.0f} cm)")
    for i, (wX, wY, hold) in enumerate(parse_waypoints(waypoints), start=1):
        if hold > 0 and i not in numbers["holds"]:
            problems.append(f"waypoint {i} ({wX}, {wY}) was never held")
        elif hold > 0 and numbers["holds"][i] > HOLD_RADIUS:
            problems.append(f"holding waypoint {i} ({wX}, {wY}) the robot is up to {1000 * numbers['holds'][i]:.1f} mm "
                            f"from it (limit {1000 * HOLD_RADIUS:.0f} mm)")
    if numbers["end"] > HOLD_RADIUS:
        X, Y = numbers["end_position"]
        problems.append(f"the robot ends at ({X:.4f}, {Y:.4f}) m, {1000 * numbers['end']:.1f} mm from the last "
                        f"waypoint (limit {1000 * HOLD_RADIUS:.0f} mm)")
    worst = max(numbers["torque_variation"])
    if worst > TORQUE_VARIATION:
        problems.append(f"a wheel torque's total variation is {worst:.1f} N m (limit {TORQUE_VARIATION:.0f} N m)")
    if not numbers["F_N_min"] > 0:
        problems.append(f"a wheel lifted off (smallest normal force {numbers['F_N_min']:.2f} N)")
    low, high = numbers["F_a"]
    if low < ADHESION["F_a_min"] - 1e-9 or high > ADHESION["F_a_max"] + 1e-9:
        problems.append(f"F_a left [{ADHESION['F_a_min']}, {ADHESION['F_a_max']}] N: {low:.2f}..{high:.2f} N")
    if numbers["done"] is None:
        problems.append("the mission did not complete within the stop time")
    return problems
