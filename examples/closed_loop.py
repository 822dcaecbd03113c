"""The waypoint mission in closed loop: robot + motion controller + waypoint guide + adhesion
controller, described once as build/closed_loop.ssp (wcr/cosim/mission.py; written by wcr build,
and here where missing or stale).

    python examples/closed_loop.py --out DIR [--algorithm gauss-seidel|jacobi] [--no-libcosim]

Runs the SSP with the project's fmpy-driven master and with OSP libcosim, writes DIR/mission.csv
and DIR/mission.png, prints the checks and the difference between the two masters' final
positions, and exits 0 only if every check passes.
"""
import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from wcr.cosim import master as cosim, mission  # noqa: E402


def run_libcosim(ssp, stop_time, step):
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
    return observer.last_real_values(robot, [refs["X"], refs["Y"]])


def figure(result, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = result["time"]
    fig, ax = plt.subplots(2, 2, figsize=(12, 8))
    ax[0, 0].plot(result["robot.Y"], result["robot.X"], label="path")
    for X, Y, _ in (tuple(float(v) for v in p.split(",")) for p in mission.WAYPOINTS.split(";")):
        ax[0, 0].plot(Y, X, "rs")
    ax[0, 0].invert_xaxis()
    ax[0, 0].set_aspect("equal", adjustable="datalim")
    ax[0, 0].set_xlabel("Y [m] (+ to the left)")
    ax[0, 0].set_ylabel("X [m] (up)")
    ax[0, 0].set_title("Path on the wall, waypoints in red")
    ax[0, 1].plot(t, result["robot.v_x"], label="v_x [m/s]")
    ax[0, 1].plot(t, result["guide.v_cmd"], "--", label="v_cmd [m/s]")
    ax[0, 1].plot(t, result["robot.psi"] / 10, label="psi / 10 [rad]")
    ax[0, 1].plot(t, result["guide.psi_cmd"] / 10, "--", label="psi_cmd / 10 [rad]")
    ax[0, 1].legend()
    ax[0, 1].set_title("Speeds and heading")
    for i in range(1, 5):
        ax[1, 0].plot(t, result[f"motion.u_r{i}"], label=f"u_r{i}")
    ax[1, 0].set_ylabel("torque [N m]")
    ax[1, 0].legend()
    ax[1, 1].plot(t, result["adhesion.F_a"], label="F_a [N]")
    ax[1, 1].plot(t, [min(result[f"robot.F_N{i}"][k] for i in range(1, 5)) for k in range(len(t))],
                  label="smallest F_N [N]")
    ax[1, 1].axhline(mission.ADHESION["margin"], color="k", ls=":", label="margin")
    ax[1, 1].legend()
    for a in ax.ravel()[1:]:
        a.set_xlabel("t [s]")
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results")
    parser.add_argument("--algorithm", default="jacobi", choices=["gauss-seidel", "jacobi"],
                        help="jacobi (default) exchanges values as libcosim does")
    parser.add_argument("--no-libcosim", action="store_true")
    args = parser.parse_args(argv)
    if not args.no_libcosim:     # before any work: say which extra is missing
        from wcr.cli import UsageError, require_extra
        try:
            require_extra("libcosim", "examples/closed_loop.py (without --no-libcosim)")
        except UsageError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    mission.write()              # builds the FMUs first where they are missing or stale
    result = cosim.simulate(mission.SSP_PATH, mission.STOP_TIME, mission.STEP, args.algorithm,
                            record=mission.RECORD)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import numpy as np
    np.savetxt(out / "mission.csv", np.column_stack([result[n] for n in result.dtype.names]),
               delimiter=",", header=",".join(result.dtype.names), comments="")
    figure(result, out / "mission.png")
    problems = mission.check(result)
    X, Y = result["robot.X"][-1], result["robot.Y"][-1]
    print(f"wcr master ({args.algorithm}): final position ({X:.4f}, {Y:.4f}) m")
    if not args.no_libcosim:
        Xl, Yl = run_libcosim(mission.SSP_PATH, mission.STOP_TIME, mission.STEP)
        gap = math.hypot(X - Xl, Y - Yl)
        print(f"libcosim: final position ({Xl:.4f}, {Yl:.4f}) m; difference {1000 * gap:.2f} mm")
        if gap > 0.01:
            problems.append(f"the masters differ by {100 * gap:.2f} cm (limit 1 cm)")
    for p in problems:
        print("FAILED:", p)
    print("mission passed" if not problems else "mission failed")
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
