"""The slide of a turn in place, measured with the in-process physics and compared with the
plan's model of it (holding.turn_slide times the creep direction controllers.creep, integrated
over the turn): for a grid of turns psi_a -> psi_b and robots (m, mu_r).

    python benchmarks/turn_slide.py [--step H] [--quick] [--write-docs] [--verbose]

Each turn: the robot at rest at (0, 0) facing psi_a, the motion controller holding it (speed 0)
and the adhesion controller told of a manoeuvre (``manoeuvre`` = 1, as the guide announces a
turn: the thrust rises to F_a_max) for SETTLE s, then the heading command ramped to psi_b at the
guide's turn rate, then SETTLE s more. Measured: the displacement (X, Y) from the turn's start to
its end; the model's: slide * integral of creep(psi) |dpsi| with slide = holding.turn_slide at
the thrust the controller reached. ``--write-docs`` writes the table into docs/controllers.md
between <!-- turn-slide:begin/end -->.
"""
import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wcr.control.controllers import AdhesionController, MotionController, WaypointGuide, creep, toward  # noqa: E402
from wcr.control.holding import adhesion_settings, turn_slide  # noqa: E402
from wcr.physics.model import Model, OUTPUT_NAMES  # noqa: E402
from wcr.physics.parameters import Parameters, STATE_NAMES  # noqa: E402
from wcr.solver.integrator import Integrator  # noqa: E402

DOC = ROOT / "docs" / "controllers.md"
BEGIN, END = "<!-- turn-slide:begin -->\n", "\n<!-- turn-slide:end -->"
_PUBLISHED = {name: i for i, name in enumerate(STATE_NAMES + OUTPUT_NAMES)}
#: s, the hold before the turn (the thrust rises to F_a_max) and after it (the heading settles)
SETTLE = 1.5
#: The turns (psi_a, psi_b), rad (psi clockwise from up, as in the model spec), and the robots.
TURNS = ((math.pi / 2, 0.0), (0.0, math.pi / 2), (math.pi / 2, math.pi), (math.pi, math.pi / 2),
         (math.pi / 4, 3 * math.pi / 4), (0.0, math.pi / 4))
ROBOTS = ((1.0, 0.3), (3.0, 0.3), (1.0, 0.9), (3.0, 0.9), (2.0, 0.6))
QUICK_ROBOTS = ((2.0, 0.6),)


def measure(psi_a, psi_b, m=2.0, mu_r=0.6, step=0.05, turn_rate=None):
    """The turn psi_a -> psi_b (rad) in place of the robot (m kg, mu_r) at communication step
    ``step`` (s): (dX, dY) m from the turn's start to its end, the thrust F_a (N) at the turn's
    start, and the heading reached (rad)."""
    turn_rate = WaypointGuide([]).turn_rate if turn_rate is None else turn_rate
    p = Parameters(m=m, mu_r=mu_r)
    limits = adhesion_settings(p)
    adhesion = AdhesionController(**{"F_a" if k == "F_a_start" else k: v for k, v in limits.items()},
                                  tau=0.3, tau_down=2.0)
    motion = MotionController(u_max=2.0, mass=p.m, r=p.r, c_r=p.c_r, g=p.g)
    x0 = [0.0, 0.0, psi_a] + [0.0] * (len(STATE_NAMES) - 3)
    robot = Integrator(Model(p), x0, 0.0, 1e-6)
    y = [*x0, *robot.model.evaluate(x0, (0.0, 0.0, 0.0, 0.0, adhesion.F_a)).outputs()]
    ref, k, begin, F_begin = psi_a, 0, None, None
    total = 2 * SETTLE + abs(psi_b - psi_a) / turn_rate
    while k * step < total - 1e-9:
        if k * step >= SETTLE - 1e-9:
            if begin is None:
                begin, F_begin = (y[_PUBLISHED["X"]], y[_PUBLISHED["Y"]]), adhesion.F_a
            ref = toward(ref, psi_b, turn_rate * step)
        u = motion.step(step, 0.0, ref, y[_PUBLISHED["v_x"]], y[_PUBLISHED["psi"]], y[_PUBLISHED["omega"]])
        F_a = adhesion.step(step, [y[_PUBLISHED[f"F_N{i}"]] for i in range(1, 5)],
                            [y[_PUBLISHED[f"S_f{i}"]] for i in range(1, 5)], 1.0)
        k += 1
        robot.advance(k * step, (*u, F_a))
        y = robot.published()
    return (y[_PUBLISHED["X"]] - begin[0], y[_PUBLISHED["Y"]] - begin[1]), F_begin, y[_PUBLISHED["psi"]]


def predict(psi_a, psi_b, m=2.0, mu_r=0.6, F_a=None, samples=200):
    """The model's (dX, dY) (m) of the turn psi_a -> psi_b in place: turn_slide at F_a (N; by
    default the robot's F_a_max) times the creep direction, integrated over |dpsi|."""
    p = Parameters(m=m, mu_r=mu_r)
    F_a = adhesion_settings(p)["F_a_max"] if F_a is None else F_a
    slide = turn_slide(p.m, p.g, p.mu_r, p.mu_s, F_a)
    dX = dY = 0.0
    d = (psi_b - psi_a) / samples
    for j in range(samples):
        cX, cY = creep(psi_a + (j + 0.5) * d)
        dX += slide * cX * abs(d)
        dY += slide * cY * abs(d)
    return dX, dY


def compare(psi_a, psi_b, m, mu_r, step=0.05):
    """One row: the measured and predicted (dX, dY), the ratio of their sizes (measured over
    predicted) and the angle between them (rad)."""
    (mX, mY), F_a, reached = measure(psi_a, psi_b, m, mu_r, step)
    pX, pY = predict(psi_a, psi_b, m, mu_r, F_a)
    size_m, size_p = math.hypot(mX, mY), math.hypot(pX, pY)
    angle = abs(math.remainder(math.atan2(mY, mX) - math.atan2(pY, pX), 2 * math.pi)) if size_m and size_p else 0.0
    return {"psi_a": psi_a, "psi_b": psi_b, "m": m, "mu_r": mu_r, "F_a": F_a, "measured": (mX, mY),
            "predicted": (pX, pY), "ratio": size_m / size_p if size_p else math.inf, "angle": angle,
            "reached": reached}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=0.05)
    ap.add_argument("--quick", action="store_true", help="only the 2 kg, mu_r 0.6 robot")
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    started = time.time()
    rows = []
    try:
        for m, mu_r in (QUICK_ROBOTS if args.quick else ROBOTS):
            for psi_a, psi_b in TURNS:
                row = compare(psi_a, psi_b, m, mu_r, args.step)
                rows.append(row)
                if args.verbose:
                    print(_line(row), flush=True)
    except KeyboardInterrupt:
        print("interrupted (Ctrl-C): nothing written")
        return 130
    ratios = sorted(r["ratio"] for r in rows)
    summary = (f"{len(rows)} turns in place: measured over predicted slide {ratios[0]:.2f}-{ratios[-1]:.2f} "
               f"(median {ratios[len(ratios) // 2]:.2f}), largest angle between them "
               f"{max(r['angle'] for r in rows):.2f} rad")
    print(summary)
    print(f"[{time.time() - started:.0f} s]")
    if args.write_docs:
        command = "python benchmarks/turn_slide.py" + (" --quick" if args.quick else "") + \
            (f" --step {args.step:g}" if args.step != 0.05 else "") + " --write-docs"
        lines = [f"Written by `{command}` ({1000 * args.step:g} ms step): {summary}.", "",
                 "| m [kg] | mu_r | psi_a -> psi_b [rad] | F_a [N] | measured (dX, dY) [mm] | model (dX, dY) [mm] "
                 "| measured / model | angle [rad] |", "|---|---|---|---|---|---|---|---|"]
        lines += ["| " + _line(r, " | ") + " |" for r in rows]
        text = DOC.read_text()
        if BEGIN not in text:
            text = text.rstrip("\n") + "\n\n" + BEGIN + END + "\n"
        start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
        DOC.write_text(text[:start] + "\n".join(lines) + text[end:])
        print(f"wrote {DOC}")
    return 0


def _line(r, sep="  "):
    return sep.join([f"{r['m']:g}", f"{r['mu_r']:g}", f"{r['psi_a']:.3f} -> {r['psi_b']:.3f}", f"{r['F_a']:.1f}",
                     f"({1000 * r['measured'][0]:.1f}, {1000 * r['measured'][1]:.1f})",
                     f"({1000 * r['predicted'][0]:.1f}, {1000 * r['predicted'][1]:.1f})", f"{r['ratio']:.2f}",
                     f"{r['angle']:.2f}"])


if __name__ == "__main__":
    sys.exit(main())
