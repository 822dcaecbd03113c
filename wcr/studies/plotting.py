"""Figures in the spirit of the paper's Figures 4-6: the path on the wall, the inputs and the time
histories."""
from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from ..physics.parameters import Parameters, WHEELS

#: Wheel i's line: mirror-image wheels (1-2, 3-4) share a colour family and differ in style, drawn
#: left wheel wide and solid under its right twin's dashes, so both stay visible when they coincide.
WHEEL_STYLES = {1: dict(color="tab:blue", ls="-", lw=2.6, alpha=0.55),
                2: dict(color="navy", ls=(0, (4, 3)), lw=1.2),
                3: dict(color="tab:orange", ls="-", lw=2.6, alpha=0.55),
                4: dict(color="darkred", ls=(0, (4, 3)), lw=1.2)}
#: Robot outlines drawn on the path, s apart (from the start; the end is always drawn).
SNAPSHOT_EVERY = 4.0


def _robot_outline(X, Y, psi, p: Parameters):
    """Corners of the robot's wheel rectangle in plot coordinates (horizontal Y, vertical X)."""
    ex = np.array([math.cos(psi), -math.sin(psi)])      # body x in (X, Y)
    ey = np.array([math.sin(psi), math.cos(psi)])       # body y (left) in (X, Y)
    corners = [(p.l_f, p.b / 2), (p.l_f, -p.b / 2), (-p.l_r, -p.b / 2), (-p.l_r, p.b / 2), (p.l_f, p.b / 2)]
    pts = np.array([np.array([X, Y]) + cx * ex + cy * ey for cx, cy in corners])
    nose = np.array([X, Y]) + (p.l_f + 0.05) * ex
    return pts[:, 1], pts[:, 0], (nose[1], nose[0])


def snapshots(t, X, Y, psi, p: Parameters) -> list:
    """Poses to mark on the path: every SNAPSHOT_EVERY seconds and the last. A pose within a tenth
    of the robot's length (and 0.1 rad) of one already kept joins it (one label for both times);
    a pose gets the robot's outline only if it is a robot length from every outline drawn, so
    outlines do not cover each other. [(index, [times], outline?)]."""
    size = p.l_f + p.l_r
    wanted = sorted({int(np.argmin(np.abs(t - s))) for s in np.arange(t[0], t[-1], SNAPSHOT_EVERY)}
                    | {len(t) - 1})
    kept = []
    for k in wanted:
        for j, times, _ in kept:
            if (math.hypot(X[k] - X[j], Y[k] - Y[j]) < 0.1 * size
                    and abs(math.remainder(psi[k] - psi[j], 2 * math.pi)) < 0.1):
                times.append(t[k])
                break
        else:
            outline = all(math.hypot(X[k] - X[j], Y[k] - Y[j]) >= size for j, _, o in kept if o)
            kept.append((k, [t[k]], outline))
    return kept


def _time_label(times) -> str:
    return ", ".join(f"{s:g}" for s in times) + " s"


def case_figure(result, title: str, path: Path, parameters: Parameters | None = None,
                failure: str | None = None, dpi: int = 80, inputs=None) -> Path:
    """Write a figure of one run (an fmpy result or any mapping of columns): path, position,
    heading, inputs (``inputs``: a table with time and the input columns, e.g. runner.case_input;
    held until the next row), friction use, slips and normal forces."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = parameters or Parameters()
    t = np.asarray(result["time"])
    fig = plt.figure(figsize=(15, 12.5), layout="constrained")
    grid = fig.add_gridspec(3, 3)
    heading = title if not failure else f"{title}\nENDED EARLY: {failure}"
    fig.suptitle("\n".join(textwrap.fill(line, 150) for line in heading.splitlines()), fontsize=11,
                 color="darkred" if failure else "black")

    ax = fig.add_subplot(grid[0, 0])
    X, Y, psi = (np.asarray(result[n]) for n in ("X", "Y", "psi"))
    ax.plot(Y, X, color="tab:blue", lw=1.5, label="centre of mass")
    for k, times, outline in snapshots(t, X, Y, psi, p):
        hy, hx, (ny, nx) = _robot_outline(X[k], Y[k], psi[k], p)
        if outline:
            ax.plot(hy, hx, color="0.35", lw=1)
            ax.plot([Y[k], ny], [X[k], nx], color="tab:red", lw=1)
        ax.plot(Y[k], X[k], "o", color="tab:blue", ms=3)
        ax.annotate(_time_label(times), (Y[k], X[k]), fontsize=8, xytext=(6, 0), textcoords="offset points", va="center",
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_xaxis()                 # seen from outside the wall, +Y is to the viewer's left
    ax.set_xlabel("Y [m] (+ to the left)")
    ax.set_ylabel("X [m] (up the wall)")
    ax.set_title("Path on the wall, every 4 s (robot where clear; red: heading)")
    ax.grid(True, alpha=0.3)

    time_axes = []
    ax = fig.add_subplot(grid[0, 1])
    time_axes.append(ax)
    ax.plot(t, X, label="X")
    ax.plot(t, Y, label="Y", ls="--")
    ax.set_ylabel("position [m]")
    ax.set_title("Position")
    ax.legend()

    ax = fig.add_subplot(grid[1, 0])
    time_axes.append(ax)
    ax.plot(t, result["v_x"], label="v_x forward")
    ax.plot(t, result["v_y"], label="v_y leftward", ls="--")
    ax.set_ylabel("velocity [m/s] (body frame)")
    ax.set_title("Velocity of the centre of mass")
    ax.legend()

    ax = fig.add_subplot(grid[0, 2])
    time_axes.append(ax)
    ax.plot(t, psi, color="tab:purple")
    ax.ticklabel_format(axis="y", useOffset=False)      # the heading itself, not an offset from it
    ax.set_ylabel("psi [rad] (clockwise)")
    ax.set_title("Heading")

    ax = fig.add_subplot(grid[1, 1])
    time_axes.append(ax)
    if inputs is not None:
        ti = np.append(np.asarray(inputs["time"]), t[-1])
        for i in range(1, 5):
            u = np.asarray(inputs[f"u_r{i}"])
            ax.step(ti, np.append(u, u[-1]), where="post", label=f"u_r{i} {WHEELS[i - 1]}",
                    **WHEEL_STYLES[i])
        F_a = np.asarray(inputs["F_a"])
        twin = ax.twinx()
        twin.step(ti, np.append(F_a, F_a[-1]), where="post", color="k", lw=1, ls=":", label="F_a")
        twin.set_ylabel("F_a [N] (dotted)")
        high = float(F_a.max())
        twin.set_ylim(0, 1.25 * high if high > 0 else 1.0)
        lines = ax.get_legend_handles_labels()
        extra = twin.get_legend_handles_labels()
        ax.legend(lines[0] + extra[0], lines[1] + extra[1], fontsize=7)
    else:
        ax.text(0.5, 0.5, "inputs not given", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("u_ri [N m]")
    ax.set_title("Inputs: drive torques and adhesion force")
    ax.set_xlim(t[0], t[-1])

    panels = [(grid[1, 2], "S_f", "Friction use (1: the wheel slides)", "1"),
              (grid[2, 0], "s_x", "Longitudinal slip", "m/s"),
              (grid[2, 1], "s_y", "Lateral slip", "m/s"),
              (grid[2, 2], "F_N", "Normal force", "N")]
    for cell, prefix, what, unit in panels:
        if f"{prefix}1" not in result.dtype.names:
            continue
        ax = fig.add_subplot(cell)
        time_axes.append(ax)
        for i, wheel in enumerate(WHEELS, start=1):
            ax.plot(t, result[f"{prefix}{i}"], label=f"{i} {wheel}", **WHEEL_STYLES[i])
        ax.set_ylabel(f"{prefix}i [{unit}]")
        ax.set_title(what)
        ax.legend(fontsize=7)
    for ax in time_axes:
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path

