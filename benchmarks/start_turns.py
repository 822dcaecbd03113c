"""The turn at the start onto a first leg up: what the plan predicts, what the guide's robot does,
and the least that any speed profile along the heading could do.

    python benchmarks/start_turns.py [--step H] [--write-docs] [--verbose]

For start headings psi_a off a 0.5 m leg straight up, and robots (m, mu_r) at the corners and
the middle of the range, each with the settings a mission binds for it
(generated.controller_settings):

* pinned: the backward drift along the leg's line the plan used to predict (controllers.
  turn_on_line: the speed holding the robot on the line turns the creep into a drift down it);
* guide's path: the plan's prediction now (controllers.slide_path, off_polyline): where
  holding the line would drive the robot backwards the guide stops the speed, and the robot
  turns in place with the creep;
* best: the least largest distance from the polyline that ANY speed along the heading could
  keep during the same turn, under the same creep model (a linear programme over the speed
  profile: the creep across the heading is the model's, the motion along it is free within
  +-v_max); no guide can do better than this with the robot's thrust ceiling F_a_max;
* measured: the mission driven (the in-process loop, no limit on the slide): the largest
  distance from the polyline, whether every number of the mission was met, and F_a when the
  heading has turned 0.05 rad, over F_a_max (the thrust is at its ceiling before the turn gets
  going: the robot starts at rest and the heading loop's lag is longer than the thrust's rise).

``--write-docs`` writes the table into docs/cosimulation.md between
<!-- start-turns:begin/end -->.
"""
import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wcr.control import controllers as C  # noqa: E402
from wcr.control import generated  # noqa: E402
from wcr.cosim import inprocess as loop  # noqa: E402
from wcr.cosim import mission  # noqa: E402

DOC = ROOT / "docs" / "cosimulation.md"
BEGIN, END = "<!-- start-turns:begin -->\n", "\n<!-- start-turns:end -->"
LEG = ((0.5, 0.0, 0.0),)                   # one leg straight up from the start at (0, 0)
HEADINGS = (0.25, 0.5, 0.75, 1.0, 1.25, math.pi / 2)
ROBOTS = ((1.0, 0.3), (3.0, 0.9), (2.0, 0.6))


def best_profile(psi_a, psi_b, segment, slide, v_max=0.15, turn_rate=0.08, samples=32, directions=16):
    """The least largest distance (m) from ``segment`` ((X, Y), (X, Y)) of a robot turning in
    place from psi_a to psi_b at ``turn_rate`` while creeping ``slide`` m/rad times the creep
    (controllers.creep) across its heading, over every speed profile along the heading within
    +-v_max (a linear programme; the distance to the segment bounded through ``directions``
    support lines, which overestimates it by at most 1/cos(pi/directions) - 1 = 2 %)."""
    from scipy.optimize import linprog
    d = abs(psi_b - psi_a) / samples
    mids = [psi_a + (k + 0.5) * (psi_b - psi_a) / samples for k in range(samples)]
    creep = np.array([[slide * d * c for c in C.creep(p)] for p in mids])
    along = np.array([[math.cos(p), -math.sin(p)] for p in mids])
    w_max = v_max * d / turn_rate                  # m along the heading per sample at v_max
    rows, bounds = [], []
    for k in range(1, samples + 1):
        drift = creep[:k].sum(axis=0)
        for j in range(directions):
            u = np.array([math.cos(2 * math.pi * j / directions), math.sin(2 * math.pi * j / directions)])
            support = max(u @ np.array(segment[0]), u @ np.array(segment[1]))
            row = np.zeros(samples + 1)
            row[:k] = along[:k] @ u
            row[samples] = -1.0
            rows.append(row)
            bounds.append(support - u @ drift)
    cost = np.zeros(samples + 1)
    cost[samples] = 1.0
    res = linprog(cost, A_ub=np.array(rows), b_ub=np.array(bounds),
                  bounds=[(-w_max, w_max)] * samples + [(0.0, None)])
    return float(res.x[samples]) / math.cos(math.pi / directions) if res.success else math.inf


def row(psi_a, m, mu_r, step):
    robot = generated.Mission(LEG, (0.0, 0.0, psi_a), m, mu_r)
    p, adhesion, guide = generated.controller_settings(robot)
    slide = guide["slide"]
    tasks = C.plan(list(LEG), (0.0, 0.0), psi_a, 0.002, slide, 10.0)
    heading = tasks[0].heading
    tangent = (1.0, 0.0)
    polyline = [(0.0, 0.0), LEG[0][:2]]
    pinned = C.turn_on_line(psi_a, heading, tangent, slide)[0]
    path = C.off_polyline(C.slide_path(psi_a, heading, tangent, slide, (0.0, 0.0)), polyline)
    the_long_way = heading - math.copysign(2 * math.pi, heading - psi_a)
    best = min(best_profile(psi_a, h, polyline, slide) for h in (heading, the_long_way))
    refusal = C.plan_refusal(list(LEG), robot.start, **guide)
    result = loop.run(LEG, robot.stop_time, step, "jacobi", start=robot.start, parameters=p,
                      guide={**guide, "slide_margin": 10.0}, adhesion=adhesion, stop_when_done=0.5)
    n = mission.measure(result, robot.text, (0.0, 0.0))
    met = not mission.check(n, robot.text, (adhesion["F_a_min"], adhesion["F_a_max"]))
    turned = np.nonzero(np.abs(result["robot.psi"] - psi_a) > 0.05)[0]
    F_turn = float(result["robot.F_a"][turned[0]]) / adhesion["F_a_max"] if len(turned) else math.nan
    return {"psi_a": psi_a, "m": m, "mu_r": mu_r, "slide": slide, "heading": heading, "pinned": pinned,
            "path": path, "best": best, "measured": n["path"], "met": met, "F_turn": F_turn,
            "refused": refusal is not None}


def _line(r, sep="  "):
    return sep.join([f"{r['m']:g}", f"{r['mu_r']:g}", f"{r['psi_a']:.2f} -> {r['heading']:.2f}",
                     f"{100 * r['slide']:.2f}", f"{100 * r['pinned']:.1f}", f"{100 * r['path']:.1f}",
                     f"{100 * r['best']:.1f}", f"{100 * r['measured']:.1f}", "yes" if r["met"] else "no",
                     "refused" if r["refused"] else "driven", f"{r['F_turn']:.2f}"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=0.05)
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    started = time.time()
    rows = []
    try:
        for m, mu_r in ROBOTS:
            for psi_a in HEADINGS:
                rows.append(row(psi_a, m, mu_r, args.step))
                if args.verbose:
                    print(_line(rows[-1]), flush=True)
    except KeyboardInterrupt:
        print("interrupted (Ctrl-C): nothing written")
        return 130
    over = sum(r["refused"] and r["met"] for r in rows)
    under = sum(not r["refused"] and not r["met"] for r in rows)
    ratios = sorted(r["measured"] / r["path"] for r in rows if r["path"] > 0.005)
    summary = (f"{len(rows)} start turns onto a leg up: the plan refuses {sum(r['refused'] for r in rows)}, "
               f"{over} of them driven anyway meet every number, {under} of those it drives miss one; "
               f"measured over the guide's path predicted "
               f"{ratios[0]:.2f}-{ratios[-1]:.2f} where it predicts more than 5 mm; the best any speed profile "
               f"could do is {min(r['best'] / r['path'] for r in rows if r['path'] > 0.005):.2f}-"
               f"{max(r['best'] / r['path'] for r in rows if r['path'] > 0.005):.2f} of the guide's path")
    print(summary)
    print(f"[{time.time() - started:.0f} s]")
    if args.write_docs:
        command = "python benchmarks/start_turns.py" + (f" --step {args.step:g}" if args.step != 0.05 else "") + \
            " --write-docs"
        lines = [f"Written by `{command}` ({1000 * args.step:g} ms, Jacobi): {summary}.", "",
                 "| m [kg] | mu_r | psi_a -> leg heading [rad] | slide [cm/rad] | pinned on the line [cm] "
                 "| guide's path (plan) [cm] | best any speed profile [cm] | measured [cm] | every number met "
                 "| plan | F_a at 0.05 rad / F_a_max |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        lines += ["| " + _line(r, " | ") + " |" for r in rows]
        text = DOC.read_text()
        start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
        DOC.write_text(text[:start] + "\n".join(lines) + text[end:])
        print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
