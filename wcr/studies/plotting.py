"""Figures in the spirit of the paper's Figures 4-6: the path on the wall and the time histories."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..physics.parameters import Parameters, WHEELS


def _robot_outline(X, Y, psi, p: Parameters):
    """Corners of the robot's wheel rectangle in plot coordinates (horizontal Y, vertical X)."""
    ex = np.array([math.cos(psi), -math.sin(psi)])      # body x in (X, Y)
    ey = np.array([math.sin(psi), math.cos(psi)])       # body y (left) in (X, Y)
    corners = [(p.l_f, p.b / 2), (p.l_f, -p.b / 2), (-p.l_r, -p.b / 2), (-p.l_r, p.b / 2), (p.l_f, p.b / 2)]
    pts = np.array([np.array([X, Y]) + cx * ex + cy * ey for cx, cy in corners])
    nose = np.array([X, Y]) + (p.l_f + 0.05) * ex
    return pts[:, 1], pts[:, 0], (nose[1], nose[0])


def case_figure(result, title: str, path: Path, parameters: Parameters | None = None,
                failure: str | None = None, dpi: int = 80) -> Path:
    """Write a six-panel figure of one run (an fmpy result or any mapping of columns)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = parameters or Parameters()
    t = np.asarray(result["time"])
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    fig.suptitle(title + (f"\nENDED EARLY: {failure}" if failure else ""), fontsize=11,
                 color="darkred" if failure else "black")

    ax = axes[0, 0]
    X, Y, psi = (np.asarray(result[n]) for n in ("X", "Y", "psi"))
    ax.plot(Y, X, color="tab:blue", lw=1.5, label="centre of mass")
    for k in np.linspace(0, len(t) - 1, 6).astype(int):
        hy, hx, (ny, nx) = _robot_outline(X[k], Y[k], psi[k], p)
        ax.plot(hy, hx, color="0.35", lw=1)
        ax.plot([Y[k], ny], [X[k], nx], color="tab:red", lw=1)
        ax.annotate(f"{t[k]:.1f} s", (Y[k], X[k]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_xaxis()                 # seen from outside the wall, +Y is to the viewer's left
    ax.set_xlabel("Y [m] (+ to the left)")
    ax.set_ylabel("X [m] (up the wall)")
    ax.set_title("Path on the wall (red: heading)")
    ax.grid(True, alpha=0.3)

    ax = axes[0, 1]
    ax.plot(t, X, label="X")
    ax.plot(t, Y, label="Y")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position [m]")
    ax.set_title("Position")
    ax.legend()
    ax.grid(True, alpha=0.3)

    ax = axes[0, 2]
    ax.plot(t, psi, color="tab:purple")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("psi [rad] (clockwise)")
    ax.set_title("Heading")
    ax.grid(True, alpha=0.3)

    for ax, prefix, what, unit in ((axes[1, 0], "s_x", "Longitudinal slip", "m/s"),
                                   (axes[1, 1], "s_y", "Lateral slip", "m/s"),
                                   (axes[1, 2], "F_N", "Normal force", "N")):
        for i, wheel in enumerate(WHEELS, start=1):
            ax.plot(t, result[f"{prefix}{i}"], lw=1, label=f"{i} {wheel}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{prefix}i [{unit}]")
        ax.set_title(what)
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
