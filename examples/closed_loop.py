"""The closed loop: robot + motion controller + waypoint guide + adhesion controller, in two
missions described once in wcr/cosim/mission.py and written as SSP archives next to the FMUs
(examples/closed_loop.ssp: the waypoint mission; examples/inspection_sweep.ssp: the inspection sweep).

    python examples/closed_loop.py --out DIR [--step H] [--algorithm jacobi|gauss-seidel]
                                   [--no-libcosim] [--all] [--write-docs]
    python examples/closed_loop.py --fmpy [--write-docs]

Runs each mission with the project's fmpy-driven master and with OSP libcosim, writes
DIR/<mission>.csv and DIR/<mission>.png, prints the numbers (distance from the waypoint
polyline, distance from each holding waypoint during its hold, end distance, total variation
of each wheel torque, normal forces, thrust range, friction use) and the difference between
the masters' end positions, and exits 0 only if every number meets its limit. ``--all`` runs
every communication step (1, 10, 50 ms) with both algorithms; ``--write-docs`` writes the
table of numbers into docs/cosimulation.md. ``--fmpy`` runs each mission at 10 ms with fmpy's
own simulate_ssp (wcr.cosim.fmpy_ssp) and with the project's master (both algorithms), and
prints (with ``--write-docs`` writes) the table of their differences.
"""
import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wcr import cli  # noqa: E402
from wcr.cosim import master as cosim, mission  # noqa: E402

DOC = ROOT / "docs" / "cosimulation.md"
BEGIN, END = "<!-- numbers:begin -->\n", "\n<!-- numbers:end -->"
FMPY_BEGIN, FMPY_END = "<!-- fmpy:begin -->\n", "\n<!-- fmpy:end -->"
MISSIONS = {"closed_loop": (mission.WAYPOINTS, mission.STOP_TIME, False),
            "inspection_sweep": (mission.SWEEP_WAYPOINTS, mission.SWEEP_STOP_TIME, True)}
LIBCOSIM_AGREEMENT = 0.005   # m, end positions of the two masters


def run_libcosim(ssp, stop_time, step):
    """End position (X, Y) of the robot in OSP libcosim."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    observer = CosimObserver.create_last_value()
    ex.add_observer(observer)
    robot = ex.slave_index_from_instance_name("robot")
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(robot)}
    if not ex.simulate_until(int(round(stop_time * 1e9))):
        raise RuntimeError("libcosim stopped early (see its log)")
    return tuple(observer.last_real_values(robot, [refs["X"], refs["Y"]]))


def _band(ax, points, width):
    """The band of half-width ``width`` around the polyline, in (Y, X) axes."""
    from matplotlib.patches import Circle, Polygon
    style = dict(color="tab:green", alpha=0.18, lw=0)
    for (X0, Y0), (X1, Y1) in zip(points, points[1:]):
        length = math.hypot(X1 - X0, Y1 - Y0)
        nX, nY = -(Y1 - Y0) / length * width, (X1 - X0) / length * width
        ax.add_patch(Polygon([(Y0 + nY, X0 + nX), (Y1 + nY, X1 + nX), (Y1 - nY, X1 - nX), (Y0 - nY, X0 - nX)], **style))
    for X, Y in points:
        ax.add_patch(Circle((Y, X), width, **style))


def numbers_text(n):
    holds = ", ".join(f"{1000 * v:.1f} mm (waypoint {k})" for k, v in n["holds"].items()) or "none"
    done = f"{n['done']:.1f} s" if n["done"] is not None else "not completed"
    return (f"largest distance from the polyline {100 * n['path']:.2f} cm (limit {100 * mission.PATH_BAND:.0f} cm)\n"
            f"largest distance from a holding waypoint {holds} (limit {1000 * mission.HOLD_RADIUS:.0f} mm)\n"
            f"end {1000 * n['end']:.2f} mm from the last waypoint (limit {1000 * mission.HOLD_RADIUS:.0f} mm); done at {done}\n"
            f"torque total variation {max(n['torque_variation']):.1f} N m (limit {mission.TORQUE_VARIATION:.0f} N m); "
            f"smallest F_N {n['F_N_min']:.1f} N; F_a {n['F_a'][0]:.1f}..{n['F_a'][1]:.1f} N; largest S_f {n['S_f_max']:.2f}")


def _legend_above_the_curves(ax, ncol, room=0.32, ylim=None):
    """The legend in a band added above the data (the y range grown by ``room``), so that it
    covers no curve; the ticks stay those of the data."""
    lo, hi = ylim if ylim is not None else ax.get_ylim()
    ticks = [t for t in ax.get_yticks() if lo - 1e-12 <= t <= hi + 1e-12]
    ax.set_ylim(lo, hi + room * (hi - lo))
    ax.set_yticks(ticks)
    ax.legend(loc="upper center", ncol=ncol, fontsize=8, frameon=False, borderaxespad=0.2,
              columnspacing=1.2, handlelength=2.2)


def figure(result, n, waypoints, title, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    t = result["time"]
    points = [(0.0, 0.0)] + [(X, Y) for X, Y, _ in mission.parse_waypoints(waypoints)]
    fig = plt.figure(figsize=(15, 9.5))
    grid = fig.add_gridspec(3, 3, height_ratios=[1, 1, 1])
    ax = fig.add_subplot(grid[:, 0])
    _band(ax, points, mission.PATH_BAND)
    ax.plot([p[1] for p in points], [p[0] for p in points], "k--", lw=1, label="waypoint polyline")
    ax.plot(result["robot.Y"], result["robot.X"], color="tab:blue", lw=1.5, label="robot (centre of mass)")
    ax.plot([p[1] for p in points[1:]], [p[0] for p in points[1:]], "rs", ms=5, label="waypoints")
    ax.plot([], [], color="tab:green", alpha=0.3, lw=8, label=f"{100 * mission.PATH_BAND:.0f} cm band")
    ax.invert_xaxis()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("Y [m] (to the left)")
    ax.set_ylabel("X [m] (up the wall)")
    ax.set_title("Path on the wall")
    # below the panel, where it covers no path
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2, fontsize=8, frameon=False)
    # the left wheels (1, 3) and the right ones (2, 4) get the same torques: 1 and 2 wide and
    # pale, 3 and 4 thin and dark on top of them, so that all four stay visible
    styles = [dict(ls="-", lw=4, alpha=0.45, color="tab:blue"), dict(ls="-", lw=4, alpha=0.45, color="tab:orange"),
              dict(ls="--", lw=1.2, color="navy"), dict(ls=":", lw=1.5, color="darkred")]
    a = fig.add_subplot(grid[0, 1])
    for i in range(1, 5):
        a.plot(t, result[f"robot.u_r{i}"], label=f"u_r{i}", **styles[i - 1])
    a.set_ylabel("wheel torque [N m]")
    a.set_title("Wheel torques (1, 3 left; 2, 4 right)")
    _legend_above_the_curves(a, ncol=4)
    a = fig.add_subplot(grid[1, 1])
    a.plot(t, result["robot.F_a"], color="k", label="F_a (thrust)")
    a.plot(t, np.min([result[f"robot.F_N{i}"] for i in range(1, 5)], axis=0), color="tab:purple", ls="--",
           label="smallest F_N")
    a.axhline(mission.ADHESION["F_a_max"], color="grey", ls=":", lw=1, label="F_a limits")
    a.axhline(mission.ADHESION["F_a_min"], color="grey", ls=":", lw=1)
    a.set_ylabel("force [N]")
    a.set_title("Adhesion force and smallest normal force")
    _legend_above_the_curves(a, ncol=3)
    a = fig.add_subplot(grid[2, 1])
    for i in range(1, 5):
        a.plot(t, result[f"robot.S_f{i}"], label=f"S_f{i}", **styles[i - 1])
    a.axhline(mission.ADHESION["S_ref"], color="grey", ls=":", lw=1, label="S_ref")
    a.set_ylim(0, 1)
    a.set_ylabel("friction use S_f [1]")
    a.set_title("Friction use per wheel")
    _legend_above_the_curves(a, ncol=5, ylim=(0, 1))
    for row, (measured, command, unit, name) in enumerate(
            [("v_x", "v_cmd", "speed [m/s]", "Forward speed and its command"),
             ("psi", "psi_cmd", "heading [rad]", "Heading (clockwise, 0 = up) and its command")]):
        a = fig.add_subplot(grid[row, 2])
        a.plot(t, result[f"robot.{measured}"], color="tab:blue", label=measured)
        a.plot(t, result[f"guide.{command}"], color="tab:orange", ls="--", label=command)
        a.set_ylabel(unit)
        a.set_title(name)
        _legend_above_the_curves(a, ncol=2)
    a = fig.add_subplot(grid[2, 2])
    distance = np.min([mission._segment_distance(result["robot.X"], result["robot.Y"], points[i], points[i + 1])
                       for i in range(len(points) - 1)], axis=0)
    a.plot(t, 1000 * distance, color="tab:blue", label="distance from the polyline")
    a.axhline(1000 * mission.PATH_BAND, color="r", ls=":", label="limit")
    a.set_ylabel("distance [mm]")
    a.set_title("Distance from the waypoint polyline")
    _legend_above_the_curves(a, ncol=2)
    for a in fig.axes[1:]:
        a.set_xlabel("t [s]")
        a.grid(True, alpha=0.3)
    fig.suptitle(title, fontsize=13)
    fig.text(0.01, 0.005, numbers_text(n), fontsize=8.5, family="monospace", va="bottom")
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    fig.savefig(path, dpi=80)
    plt.close(fig)


def run(name, step, algorithm, out=None, libcosim=True):
    """Run one mission; return (numbers, problems, libcosim end position or None)."""
    waypoints, stop_time, sweep = MISSIONS[name]
    ssp = mission.write(sweep=sweep)          # builds the FMUs first where missing or stale
    try:
        result = cosim.simulate(ssp, stop_time, step, algorithm, record=list(mission.RECORD))
    except cosim.CosimError as exc:
        return None, [str(exc)], None
    n = mission.measure(result, waypoints)
    problems = mission.check(n, waypoints)
    if out is not None:
        import numpy as np
        out.mkdir(parents=True, exist_ok=True)
        np.savetxt(out / f"{name}.csv", np.column_stack([result[c] for c in result.dtype.names]),
                   delimiter=",", header=",".join(result.dtype.names), comments="")
        label = "waypoint mission" if not sweep else "inspection sweep"
        figure(result, n, waypoints, f"Wall-climbing robot in closed loop: {label}, wcr master ({algorithm}), "
               f"communication step {1000 * step:g} ms", out / f"{name}.png")
    end = None
    if libcosim:
        end = run_libcosim(ssp, stop_time, step)
        gap = math.hypot(end[0] - n["end_position"][0], end[1] - n["end_position"][1])
        if gap > LIBCOSIM_AGREEMENT:
            problems.append(f"libcosim ends {1000 * gap:.2f} mm from the wcr master (limit "
                            f"{1000 * LIBCOSIM_AGREEMENT:.0f} mm)")
    return n, problems, end


def table_row(name, master, algorithm, step, n, end=None):
    if n is None:
        return f"| {name} | {master} | {algorithm} | {1000 * step:g} | failed | | | | | |"
    holds = ", ".join(f"{1000 * v:.1f}" for v in n["holds"].values()) or "-"
    X, Y = end if end is not None else n["end_position"]
    return (f"| {name} | {master} | {algorithm} | {1000 * step:g} | {100 * n['path']:.2f} | {holds} | "
            f"{1000 * n['end']:.2f} | ({X:.4f}, {Y:.4f}) | {max(n['torque_variation']):.1f} | "
            f"{n['F_a'][0]:.1f}..{n['F_a'][1]:.1f} | {n['S_f_max']:.2f} |")


HEADER = ("| mission | master | algorithm | step [ms] | polyline max [cm] | hold max [mm] | end [mm] | "
          "end position (X, Y) [m] | torque TV max [N m] | F_a [N] | S_f max |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")


FMPY_HEADER = ("| mission | step [ms] | fmpy vs wcr jacobi, max [m] | fmpy vs wcr gauss-seidel, max [m] | "
               "fmpy's end position (X, Y) [m] | acceptance numbers |\n|---|---|---|---|---|---|")


def fmpy_distance(fmpy_result, master_result):
    """Largest distance [m] between the robot's positions of an fmpy run and a master run at the
    same times (fmpy's rows start one step after the start)."""
    import numpy as np
    if not (fmpy_result["time"] == master_result["time"][1:]).all():
        raise ValueError("the runs are not on the same time grid")
    return float(np.hypot(fmpy_result["robot.X"] - master_result["robot.X"][1:],
                          fmpy_result["robot.Y"] - master_result["robot.Y"][1:]).max())


def fmpy_row(name, step, fmpy_result, jacobi, gauss_seidel):
    waypoints = MISSIONS[name][0]
    n = mission.measure(fmpy_result, waypoints)
    problems = mission.check(n, waypoints)
    X, Y = n["end_position"]
    return (f"| {name} | {1000 * step:g} | {fmpy_distance(fmpy_result, jacobi):.1e} | "
            f"{fmpy_distance(fmpy_result, gauss_seidel):.1e} | ({X:.6f}, {Y:.6f}) | "
            f"{'all met' if not problems else '; '.join(problems)} |")


def fmpy_table(step=mission.STEP):
    from wcr.cosim import fmpy_ssp
    rows = []
    for name, (waypoints, stop_time, sweep) in MISSIONS.items():
        ssp = mission.write(sweep=sweep)
        result = fmpy_ssp.simulate(ssp, stop_time, step, record=list(mission.RECORD))
        masters = [cosim.simulate(ssp, stop_time, step, a, record=list(mission.RECORD))
                   for a in ("jacobi", "gauss-seidel")]
        rows.append(fmpy_row(name, step, result, *masters))
    return FMPY_HEADER + "\n" + "\n".join(rows)


def write_block(begin, end, table):
    text = DOC.read_text()
    i, j = text.index(begin) + len(begin), text.index(end)
    DOC.write_text(text[:i] + table + text[j:])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results")
    parser.add_argument("--step", type=float, default=mission.STEP, help="communication step, s")
    parser.add_argument("--algorithm", default="jacobi", choices=["gauss-seidel", "jacobi"],
                        help="jacobi (default) exchanges values as libcosim does")
    parser.add_argument("--no-libcosim", action="store_true")
    parser.add_argument("--all", action="store_true", help="every step (1, 10, 50 ms) and both algorithms")
    parser.add_argument("--write-docs", action="store_true", help="write the table into docs/cosimulation.md")
    parser.add_argument("--fmpy", action="store_true", help="fmpy's simulate_ssp against the project's master")
    args = parser.parse_args(argv)
    # a mistake one line with exit 2 before anything runs, Ctrl-C one line with exit 130, as the
    # wcr command ends (an --out that is a file was a traceback after the whole missions had run)
    return cli.run_guarded(Path(__file__).name, lambda: _main(args), argv)


def _main(args):
    if not (math.isfinite(args.step) and args.step > 0):
        raise cli.UsageError(f"--step {args.step:g}: the communication step must be finite and positive")
    cli._output_folder(args.out)
    if args.fmpy:
        table = fmpy_table()
        print(table)
        if args.write_docs:
            write_block(FMPY_BEGIN, FMPY_END, table)
        return 0 if all(row.endswith("| all met |") for row in table.splitlines()[2:]) else 1
    out = Path(args.out)
    runs = ([(s, a) for s in (0.001, 0.01, 0.05) for a in ("jacobi", "gauss-seidel")] if args.all
            else [(args.step, args.algorithm)])
    rows, failed = [], False
    for name in MISSIONS:
        for step, algorithm in runs:
            figures = out if (step, algorithm) == runs[0] else None
            libcosim = not args.no_libcosim and algorithm == "jacobi"
            n, problems, end = run(name, step, algorithm, figures, libcosim)
            rows.append(table_row(name, "wcr", algorithm, step, n))
            if end is not None:
                last = mission.parse_waypoints(MISSIONS[name][0])[-1]
                rows.append(f"| {name} | libcosim | fixed step | {1000 * step:g} | | | "
                            f"{1000 * math.hypot(end[0] - last[0], end[1] - last[1]):.2f} | "
                            f"({end[0]:.4f}, {end[1]:.4f}) | | | |")
            print(f"{name}, wcr master ({algorithm}, {1000 * step:g} ms):")
            print("  " + (numbers_text(n).replace("\n", "\n  ") if n else "no result"))
            if end is not None:
                print(f"  libcosim ends at ({end[0]:.4f}, {end[1]:.4f}) m, "
                      f"{1000 * math.hypot(end[0] - n['end_position'][0], end[1] - n['end_position'][1]):.2f} mm "
                      "from the wcr master")
            for p in problems:
                print("  FAILED:", p)
            failed = failed or bool(problems)
    table = HEADER + "\n" + "\n".join(rows)
    print(table)
    if args.write_docs:
        write_block(BEGIN, END, table)
    print("all numbers met" if not failed else "some numbers missed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
