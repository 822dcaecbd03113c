"""The closed-loop mission: robot, motion controller, waypoint guide and adhesion controller.

This module is the one description of the loop: ``wcr build`` (and build_fmu.py) writes it as an
SSP archive next to the FMUs (build/closed_loop.ssp, or DIR/closed_loop.ssp with ``--out DIR``),
which both the project's master (wcr.cosim) and OSP libcosim run; ``wcr cosim`` with no SSP file
writes it first.
"""
from __future__ import annotations

import math
from pathlib import Path

from ..fmi.build import BUILD_DIR
from .ssp import ComponentSpec, write_ssp

SSP_NAME = "closed_loop.ssp"
SSP_PATH = BUILD_DIR / SSP_NAME
WAYPOINTS = "1.0,0.0,0; 1.0,-1.0,5; 0.2,-1.0,1"
FINAL = (0.2, -1.0)
STOP_TIME = 90.0
STEP = 0.01

ROBOT_TO_MOTION = ("v_x", "psi", "omega")
CONNECTIONS = (
    [("robot", n, "motion", n) for n in ROBOT_TO_MOTION]
    + [("robot", n, "guide", n) for n in ("X", "Y", "psi")]
    + [("guide", "v_cmd", "motion", "v_cmd"), ("guide", "psi_cmd", "motion", "psi_cmd")]
    + [("motion", f"u_r{i}", "robot", f"u_r{i}") for i in range(1, 5)]
    + [("robot", f"F_N{i}", "adhesion", f"F_N{i}") for i in range(1, 5)]
    + [("adhesion", "F_a", "robot", "F_a")]
)
ADHESION = {"margin": 10.0, "F_a_min": 30.0, "F_a_max": 120.0, "tau": 0.2, "F_a_start": 51.5}
RECORD = (["robot.X", "robot.Y", "robot.psi", "robot.v_x", "robot.v_y", "robot.omega"]
          + [f"robot.F_N{i}" for i in range(1, 5)] + [f"motion.u_r{i}" for i in range(1, 5)]
          + ["adhesion.F_a", "guide.v_cmd", "guide.psi_cmd", "guide.waypoint", "guide.done"])


def components(build_dir: Path = BUILD_DIR):
    return [ComponentSpec("guide", build_dir / "WaypointGuide.fmu", {"waypoints": WAYPOINTS}),
            ComponentSpec("motion", build_dir / "MotionController.fmu", {"u_max": 2.0}),
            ComponentSpec("adhesion", build_dir / "AdhesionController.fmu", dict(ADHESION)),
            ComponentSpec("robot", build_dir / "WallClimbingRobot.fmu", {"rtol": 1e-6})]


def write(path: Path | None = None, build_dir: Path = BUILD_DIR) -> Path:
    """Write the SSP archive (default: ``build_dir/closed_loop.ssp``), building the FMUs in
    ``build_dir`` first where they are missing or stale."""
    from ..fmi.build import ensure_all
    build_dir = Path(build_dir)
    path = build_dir / SSP_NAME if path is None else Path(path)
    ensure_all(build_dir)
    return write_ssp(path, "closed_loop", components(build_dir), CONNECTIONS, STOP_TIME)


def check(result) -> list:
    """The mission's acceptance rules; the list of what failed (empty: passed)."""
    problems = []
    X, Y = result["robot.X"][-1], result["robot.Y"][-1]
    miss = math.hypot(X - FINAL[0], Y - FINAL[1])
    if miss > 0.02:
        problems.append(f"final position ({X:.4f}, {Y:.4f}) m is {100 * miss:.1f} cm from {FINAL} (limit 2 cm)")
    smallest = min(result[f"robot.F_N{i}"].min() for i in range(1, 5))
    if smallest < ADHESION["margin"] - 0.5:
        problems.append(f"smallest normal force {smallest:.2f} N fell below margin - 0.5 = {ADHESION['margin'] - 0.5} N")
    F_a = result["adhesion.F_a"]
    if F_a.min() < ADHESION["F_a_min"] - 1e-9 or F_a.max() > ADHESION["F_a_max"] + 1e-9:
        problems.append(f"F_a left [{ADHESION['F_a_min']}, {ADHESION['F_a_max']}] N: {F_a.min():.2f}..{F_a.max():.2f}")
    if result["guide.done"][-1] < 0.5:
        problems.append("the mission did not complete within the stop time")
    return problems
