"""The guidance over many generated missions (wcr/control/generated.py): how many meet every
number of the missions, which the guide refuses before the run, and why.

    python benchmarks/missions.py [--count N] [--seed S] [--step H] [--algorithm A] [--all]
                                  [--check-refusals] [--write-docs] [--figure PATH] [--verbose]
    python benchmarks/missions.py --corners [--step H] [--algorithm A] [--write-docs]
    python benchmarks/missions.py --shapes [--count N] [--seed S] [--all] [--check-refusals] [--write-docs]

Each mission runs in one process with the robot's core and the Python controllers
(wcr/cosim/inprocess.py: the master's exchange, its initial exchange included, without the FMUs) until the guide reports done
(plus 0.5 s), reports stalled, or the mission's stop time. ``--write-docs`` writes the summary
into docs/cosimulation.md, ``--figure`` draws a few generated missions beside the two shipped ones;
``--all`` runs 10 and 50 ms in both algorithms, ``--check-refusals`` drives the refused missions
anyway and compares the slide the plan predicted with the distance from the polyline measured.
``--corners`` runs the two shipped missions with robots at the corners of the range instead
(1 and 3 kg, mu_r 0.3 and 0.9) and writes their numbers, the mission's done time as judged and
as the guide reports it. ``--shapes`` draws the missions from generated.shaped (the red team's
shapes: squares, zig-zags, reversals, spirals, repeated and close waypoints, starts away from the
first waypoint, holds everywhere, legs of metres) instead of generated.generate, and writes its
summary into its own block of docs/cosimulation.md.
"""
import argparse
import math
import random
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wcr.control import generated  # noqa: E402
from wcr.cosim import inprocess as loop  # noqa: E402
from wcr.control.controllers import HOLD_ACROSS, plan_refusal  # noqa: E402
from wcr.cosim import mission  # noqa: E402

DOC = ROOT / "docs" / "cosimulation.md"
BEGIN, END = "<!-- generated-missions:begin -->\n", "\n<!-- generated-missions:end -->"
SHAPES_BEGIN, SHAPES_END = "<!-- shaped-missions:begin -->\n", "\n<!-- shaped-missions:end -->"


def missions(count, seed, shapes=False):
    rng = random.Random(seed)
    draw = generated.shaped if shapes else generated.generate
    return [draw(rng.uniform) for _ in range(count)]


def settings(m):
    """The controllers' settings for the robot of mission ``m`` as a mission written for it binds
    them (generated.controller_settings: the holding criterion's thrusts, the guide's slide)."""
    return generated.controller_settings(m)


def run(m, step, algorithm):
    """(refusal or None, numbers or None, problems, result) of one generated mission."""
    p, adhesion, guide = settings(m)
    refusal = plan_refusal(list(m.waypoints), m.start, **guide)
    if refusal is not None:
        return refusal, None, [], None
    result = loop.run(m.waypoints, m.stop_time, step, algorithm, start=m.start, parameters=p, guide=guide,
                      adhesion=adhesion, stop_when_done=0.5, stop_when_stalled=True)
    n = mission.measure(result, m.text, m.start[:2])
    # the thrust judged against this robot's own bounds (check's default bounds are the paper robot's)
    problems = mission.check(n, m.text, (adhesion["F_a_min"], adhesion["F_a_max"]))
    if result["guide.stalled"][-1] > 0.5:
        problems.append("the guide reported stalled")
    return None, n, problems, result


def run_all(ms, step, algorithm, verbose=False):
    """(refused, passed, failed, results) of the missions ``ms`` at ``step`` with ``algorithm``."""
    refused, passed, failed, results = [], [], [], []
    for i, m in enumerate(ms):
        out = run(m, step, algorithm)
        if out[0] is not None:
            refused.append((m, out[0]))
            line = f"refused: {out[0]}"
        elif out[2]:
            failed.append((m, out[2]))
            line = "FAILED: " + "; ".join(out[2])
        else:
            passed.append(m)
            results.append((m, out[3]))
            line = "met every number"
        if verbose:
            print(f"{i + 1:4d} {m}: {line}", flush=True)
    return refused, passed, failed, results


def driven_anyway(refused, step, algorithm):
    """The refused missions driven all the same (no limit on the slide): for each, (mission, the
    slide the refusal predicts in m, the largest distance from the polyline measured in m, and
    whether every number was met)."""
    rows = []
    for m, why in refused:
        p, adhesion, guide = settings(m)
        predicted = float(why.split("about ", 1)[1].split(" cm", 1)[0]) / 100
        if plan_refusal(list(m.waypoints), m.start, **{**guide, "slide_margin": 10.0}) is not None:
            # a hold with no leg to turn on and more across than the hold allows: no margin lifts it
            rows.append((m, predicted, None, False))
            continue
        result = loop.run(m.waypoints, m.stop_time, step, algorithm, start=m.start, parameters=p,
                          guide={**guide, "slide_margin": 10.0}, adhesion=adhesion, stop_when_done=0.5,
                          stop_when_stalled=True)
        n = mission.measure(result, m.text, m.start[:2])
        met = not mission.check(n, m.text, (adhesion["F_a_min"], adhesion["F_a_max"]))
        rows.append((m, predicted, n["path"], met))
    return rows


#: The robots at the corners of the range (kg, mu_r) the shipped missions are run with (--corners).
CORNERS = ((1.0, 0.3), (3.0, 0.3), (1.0, 0.9), (3.0, 0.9))
CORNERS_BEGIN, CORNERS_END = "<!-- range-corners:begin -->\n", "\n<!-- range-corners:end -->"


def corners(step=0.05, algorithm="jacobi"):
    """The two shipped missions with the robots of CORNERS, each with the settings a mission
    binds for it, within the mission's stop time: rows of (mission name, m, mu_r, largest
    distance from the polyline m, done as judged s, done as the guide reports it s or None,
    stop time s, what the check found missing)."""
    rows = []
    for name, text, stop in (("waypoint mission", mission.WAYPOINTS, mission.STOP_TIME),
                             ("inspection sweep", mission.SWEEP_WAYPOINTS, mission.SWEEP_STOP_TIME)):
        for m, mu_r in CORNERS:
            robot = generated.Mission(tuple(mission.parse_waypoints(text)), (0.0, 0.0, 0.0), m, mu_r)
            p, adhesion, guide = settings(robot)
            result = loop.run(robot.waypoints, stop, step, algorithm, parameters=p, guide=guide, adhesion=adhesion,
                              stop_when_done=0.5)
            n = mission.measure(result, text)
            done = result["guide.done"] > 0.5
            rows.append((name, m, mu_r, n["path"], n["done"], float(result["time"][done.argmax()]) if done.any() else None,
                         stop, mission.check(n, text, (adhesion["F_a_min"], adhesion["F_a_max"]))))
    return rows


def write_corners(rows, step, algorithm):
    lines = [f"Written by `python benchmarks/missions.py --corners --write-docs` ({1000 * step:g} ms, {algorithm}):", "",
             "| mission | m [kg] | mu_r | off the polyline [cm] | done, judged [s] | done, as the guide reports it [s] "
             "| stop time [s] | every number met |", "|---|---|---|---|---|---|---|---|"]
    for name, m, mu_r, path, done, guide_done, stop, problems in rows:
        lines.append(f"| {name} | {m:g} | {mu_r:g} | {100 * path:.1f} | "
                     f"{'not done' if done is None else f'{done:.1f}'} | "
                     f"{'not within the stop time' if guide_done is None else f'{guide_done:.1f}'} | {stop:g} | "
                     f"{'yes' if not problems else '; '.join(problems)} |")
    text = DOC.read_text()
    start, end = text.index(CORNERS_BEGIN) + len(CORNERS_BEGIN), text.index(CORNERS_END)
    DOC.write_text(text[:start] + "\n".join(lines) + text[end:])
    print(f"wrote {DOC}")


def summary_of(args, step, algorithm, refused, passed, failed):
    run_count = len(passed) + len(failed)
    return (f"{args.count} missions (seed {args.seed}), step {1000 * step:g} ms, {algorithm}: "
            f"{len(refused)} refused before the run, {len(passed)} of the {run_count} run met every number "
            f"({100 * len(passed) / max(run_count, 1):.0f} %), {len(failed)} did not")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--seed", type=int, default=23)
    ap.add_argument("--step", type=float, default=0.05)
    ap.add_argument("--algorithm", default="jacobi", choices=("jacobi", "gauss-seidel"))
    ap.add_argument("--all", action="store_true", help="10 and 50 ms, Jacobi and Gauss-Seidel")
    ap.add_argument("--check-refusals", action="store_true",
                    help="drive the refused missions anyway (at --step, --algorithm) and compare")
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--figure", type=Path)
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--shapes", action="store_true", help="draw from generated.shaped (the red team's shapes)")
    ap.add_argument("--corners", action="store_true",
                    help="only the shipped missions with robots at the corners of the range (at --step, --algorithm)")
    args = ap.parse_args(argv)
    started = time.time()
    if args.corners:
        try:
            rows = corners(args.step, args.algorithm)
        except KeyboardInterrupt:
            print("interrupted (Ctrl-C): nothing written")
            return 130
        for row in rows:
            print(*row)
        print(f"[{time.time() - started:.0f} s]")
        if args.write_docs:
            write_corners(rows, args.step, args.algorithm)
        return 0
    ms = missions(args.count, args.seed, args.shapes)
    configs = ([(0.05, "jacobi"), (0.05, "gauss-seidel"), (0.01, "jacobi"), (0.01, "gauss-seidel")] if args.all
               else [(args.step, args.algorithm)])
    outcomes = []
    try:
        for step, algorithm in configs:
            refused, passed, failed, results = run_all(ms, step, algorithm, args.verbose)
            summary = summary_of(args, step, algorithm, refused, passed, failed)
            print(summary, flush=True)
            for m, why in failed:
                print(f"  failed: {m}: {'; '.join(why)}")
            outcomes.append((step, algorithm, refused, passed, failed, results, summary))
        checked = driven_anyway(outcomes[0][2], *configs[0]) if args.check_refusals else None
    except KeyboardInterrupt:
        print("interrupted (Ctrl-C): nothing written")
        return 130
    if checked is not None:
        wrong = [row for row in checked if row[3]]
        print(f"refused missions driven anyway: {len(checked) - len(wrong)} missed a number, {len(wrong)} met every "
              "number")
    print(f"[{time.time() - started:.0f} s]")
    if args.write_docs:
        write_docs(args, outcomes, checked)
    if args.figure:
        figure(outcomes[0][5][:4], args.figure)
    return 0


def write_docs(args, outcomes, checked):
    command = (f"python benchmarks/missions.py {'--shapes ' if args.shapes else ''}--count {args.count} --seed {args.seed} "
               + ("--all" if args.all else f"--step {args.step:g} --algorithm {args.algorithm}")
               + (" --check-refusals" if checked is not None else "") + " --write-docs")
    lines = [f"Written by `{command}`:", ""]
    lines += ["| step [ms] | algorithm | refused before the run | run | met every number | success |",
              "|---|---|---|---|---|---|"]
    for step, algorithm, refused, passed, failed, _, _ in outcomes:
        run_count = len(passed) + len(failed)
        lines.append(f"| {1000 * step:g} | {algorithm} | {len(refused)} | {run_count} | {len(passed)} | "
                     f"{100 * len(passed) / max(run_count, 1):.0f} % |")
    lines.append("")
    refused = outcomes[0][2]
    reasons = {}
    for m, why in refused:
        reasons.setdefault(_kind(why), []).append((m, why))
    if refused:
        lines += ["The refusals (the plan's, the same at every step and algorithm), by the turn refused:", "",
                  "| refused because | missions | example |", "|---|---|---|"]
        for key, items in sorted(reasons.items(), key=lambda kv: -len(kv[1])):
            lines.append(f"| {key} | {len(items)} | {items[0][1]} |")
        lines.append("")
    if checked is not None:
        step, algorithm = outcomes[0][0], outcomes[0][1]
        missed = [row for row in checked if not row[3]]
        wrong = [row for row in checked if row[3]]
        ratios = sorted(row[2] / row[1] for row in checked if row[1] > 0 and row[2] is not None)
        fixed = [row for row in checked if row[2] is None]
        lines += [f"The refused missions driven all the same ({1000 * step:g} ms, {algorithm}, no limit on the slide): "
                  f"{len(missed)} of {len(checked)} missed a number (rightly refused), {len(wrong)} met every number "
                  f"(refused although they could be driven)"
                  + (f", {len(fixed)} cannot be driven at any margin (a hold turned in place that leaves the robot "
                     f"beyond {1000 * HOLD_ACROSS:g} mm across)" if fixed else "")
                  + (f"; the largest distance from the polyline measured over the slide predicted ranges from "
                     f"{ratios[0]:.2f} to {ratios[-1]:.2f} (median {ratios[len(ratios) // 2]:.2f})" if ratios else "")
                  + ":", "",
                  "| refused mission | slide predicted [cm] | measured off the polyline [cm] | every number met |",
                  "|---|---|---|---|"]
        lines += [f"| {m} | {100 * pred:.0f} | {'not driven' if meas is None else f'{100 * meas:.1f}'} | "
                  f"{'yes' if met else 'no'} |" for m, pred, meas, met in checked]
        lines.append("")
    failed_rows = [(step, algorithm, m, why) for step, algorithm, _, _, failed, _, _ in outcomes for m, why in failed]
    if failed_rows:
        lines += ["| step [ms] | algorithm | mission run that did not meet every number | what it missed |",
                  "|---|---|---|---|"]
        lines += [f"| {1000 * step:g} | {algorithm} | {m} | {'; '.join(why)} |" for step, algorithm, m, why in failed_rows]
    text = DOC.read_text()
    begin, finish = (SHAPES_BEGIN, SHAPES_END) if args.shapes else (BEGIN, END)
    start, end = text.index(begin) + len(begin), text.index(finish)
    DOC.write_text(text[:start] + "\n".join(lines).rstrip() + text[end:])
    print(f"wrote {DOC}")


def _kind(why):
    """The rule a refusal names."""
    if "holding needs the robot to face up or down" in why:
        return "a hold with no leg before it to turn on (a turn in place slides the robot downhill)"
    if "for the hold" in why:
        return "the turn to face up or down for a hold slides the robot backwards off the polyline"
    if "there is no leg before it" in why:
        return "the turn at the start onto the first leg slides the robot off the polyline (the path the guide drives)"
    return "the turn at a corner slides the robot backwards off the polyline, on either leg"


def figure(results, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    shipped = [("closed_loop", mission.WAYPOINTS, mission.STOP_TIME), ("inspection_sweep", mission.SWEEP_WAYPOINTS,
                                                                       mission.SWEEP_STOP_TIME)]
    panels = [(name, mission.parse_waypoints(w), (0.0, 0.0, 0.0), loop.run(mission.parse_waypoints(w), stop, 0.05,
                                                                          stop_when_done=0.5), None)
              for name, w, stop in shipped]
    panels += [(f"generated {i + 1}", m.waypoints, m.start, r, m) for i, (m, r) in enumerate(results)]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 4.6))
    for ax, (name, wps, start, r, m) in zip(axes, panels):
        pts = [start[:2]] + [w[:2] for w in wps]
        ax.plot([p[1] for p in pts], [p[0] for p in pts], "k--", lw=1, label="polyline")
        ax.plot(r["robot.Y"], r["robot.X"], color="tab:blue", lw=1.3, label="robot")
        for X, Y, hold in wps:
            ax.plot(Y, X, "rs" if hold > 0 else "ko", ms=4)
        ax.plot(start[1], start[0], "g^", ms=6)
        ax.arrow(start[1], start[0], -0.15 * math.sin(start[2]), 0.15 * math.cos(start[2]), width=0.005,
                 color="tab:green")
        ax.invert_xaxis()
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("Y [m]")
        title = name if m is None else f"{name}: {m.m:g} kg, mu_r {m.mu_r:g}"
        ax.set_title(title, fontsize=9)
    axes[0].set_ylabel("X [m] (up)")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle("Shipped missions and generated ones (red squares: holds; green: start and heading)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
