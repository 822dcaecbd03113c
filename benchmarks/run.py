"""Benchmarks: the FMU against what a user would otherwise pick, in one process and one run.

    python benchmarks/run.py [--repeat 7] [--quick] [--no-docs]

For each of the paper's cases (20 s): the FMU through fmpy.simulate_fmu at 1, 10 and 100 ms
communication steps; the wcr core alone at the same steps; idiomatic SciPy (solve_ivp Radau,
rtol 1e-6, NumPy right-hand side); the paper's setting (solve_ivp RK45, rtol 1e-4); and the
overhead floor (an FMU with the same variable table and no physics). Times are medians of
--repeat runs, made in rounds (each run once per round); a ratio is the median of its ratios
within the rounds. Only ratios measured in this run are compared with the targets. Writes the table
to docs/performance.md (between markers) and a plot to docs/performance.png, and exits 1 if a
target is missed.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import fmpy  # noqa: E402

from peers import solve_case  # noqa: E402
from wcr.physics.cases import CASES  # noqa: E402
from wcr.fmi.build import NULL_FMU, build  # noqa: E402
from wcr.fmi.runner import case_input, ensure_robot_fmu  # noqa: E402
from wcr.solver.simulation import column, simulate_case  # noqa: E402
from wcr.solver.solvers import default_solver  # noqa: E402

INTERVALS = (0.001, 0.01, 0.1)
FLOOR_INTERVAL = 0.001           # the do-nothing FMU runs at the shortest step only
TARGETS = {  # name: (description, limit)
    "fmu100_vs_scipy": ("FMU at 100 ms / idiomatic SciPy", 0.15),
    "fmu10_vs_scipy": ("FMU at 10 ms / idiomatic SciPy", 0.4),
    "fmu1_vs_floor": ("FMU at 1 ms / do-nothing FMU at 1 ms", 1.25),
    "fmu100_vs_paper": ("FMU at 100 ms / paper's RK45 setting", 0.01),
}


def timed(fn, repeat):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def rounds(functions: dict, repeat: int):
    """Call each of ``functions`` once per round, ``repeat`` rounds: (times per name, last result
    per name). Runs compared in a ratio are then seconds apart, not minutes, so a drift of the
    machine's speed during the benchmark lands on both sides of the ratio."""
    times = {name: [] for name in functions}
    results = {}
    for _ in range(repeat):
        for name, fn in functions.items():
            t0 = time.perf_counter()
            results[name] = fn()
            times[name].append(time.perf_counter() - t0)
    return times, results


def paired_ratio(times, a, b):
    """Median over the rounds of the ratio of a's time to b's time in the same round."""
    return statistics.median(x / y for x, y in zip(times[a], times[b]))


def pose_error(final, reference):
    return max(abs(final[i] - reference[i]) for i in range(3))


def first_run_in_a_new_process(fmu: str) -> float:
    """Seconds from a new interpreter's start to the end of one 20 s run of ``fmu`` at 100 ms:
    the imports and the loading of the compiled model from its cache, which the medians below
    leave out."""
    import subprocess
    code = ("import sys, time; t0 = time.perf_counter(); import fmpy; "
            "fmpy.simulate_fmu(sys.argv[1], stop_time=20, output_interval=0.1); "
            "print(time.perf_counter() - t0)")
    done = subprocess.run([sys.executable, "-c", code, fmu], capture_output=True, text=True, check=True)
    return float(done.stdout.split()[-1])


def run(repeat: int, quick: bool):
    robot = str(ensure_robot_fmu())
    null = str(build(NULL_FMU, Path(tempfile.mkdtemp(prefix="wcr_bench_"))))
    first_run_in_a_new_process(robot)           # compiles the model once, if not cached yet
    startup = first_run_in_a_new_process(robot)
    rows = {}
    for n, case in CASES.items():
        # The reference comes from SciPy's Radau (not the compiled one being measured).
        ref = simulate_case(case, 0.5, rtol=1e-10, solver="scipy-radau")
        reference = [column(ref, name)[-1] for name in ("X", "Y", "psi")]
        inp = case_input(case)
        start = {"psi_start": case.psi0}
        fmpy.simulate_fmu(robot, stop_time=0.1, output_interval=0.1)     # this process's first load
        fmpy.simulate_fmu(null, stop_time=0.1, output_interval=0.1)
        functions = {}
        for h in INTERVALS:
            functions[f"fmu_{h}"] = partial(fmpy.simulate_fmu, robot, stop_time=20, output_interval=h,
                                            input=inp, start_values=start)
            if h == FLOOR_INTERVAL:       # right after the FMU it is compared with
                functions["floor_0.001"] = partial(fmpy.simulate_fmu, null, stop_time=20,
                                                   output_interval=FLOOR_INTERVAL, input=inp)
            functions[f"core_{h}"] = partial(simulate_case, case, h)
        functions["scipy"] = partial(solve_case, case, "Radau", 1e-6)
        times, results = rounds(functions, repeat)
        row = rows[n] = {name: statistics.median(t) for name, t in times.items()}
        row["ratios"] = {"fmu100_vs_scipy": paired_ratio(times, "fmu_0.1", "scipy"),
                         "fmu10_vs_scipy": paired_ratio(times, "fmu_0.01", "scipy"),
                         "fmu1_vs_floor": paired_ratio(times, "fmu_0.001", "floor_0.001")}
        for h in INTERVALS:
            r = results[f"fmu_{h}"]
            row[f"fmu_{h}_err"] = pose_error([r["X"][-1], r["Y"][-1], r["psi"][-1]], reference)
            r = results[f"core_{h}"]
            row[f"core_{h}_err"] = pose_error([column(r, k)[-1] for k in ("X", "Y", "psi")], reference)
        x, row["scipy_steps"], _ = results["scipy"]
        row["scipy_err"] = pose_error(x, reference)
        if not quick:
            t, (x, steps, _) = timed(lambda: solve_case(case, "RK45", 1e-4), 1)
            row["paper"], row["paper_err"], row["paper_steps"] = t, pose_error(x, reference), steps
            row["ratios"]["fmu100_vs_paper"] = row["fmu_0.1"] / row["paper"]
        print(f"case {n}: " + ", ".join(f"{k} {v:.4g}" for k, v in row.items() if k != "ratios")
              + ", " + ", ".join(f"{k} {v:.3f}" for k, v in row["ratios"].items()), flush=True)
    return rows, startup


def ratios(rows):
    return {n: r["ratios"] for n, r in rows.items()}


def table(rows, rat, startup):
    lines = [f"Solver: {default_solver()}. Times in seconds (median of the repeats, after one run that "
             "loads the compiled model); ratios are medians of the ratios within each round of runs; "
             "pose error in m against SciPy's Radau at rtol 1e-10. "
             f"A new process's first run (imports, loading the compiled model from its cache, one "
             f"20 s run at 100 ms) took {startup:.2f} s.", "",
             "| case | FMU 1 ms | FMU 10 ms | FMU 100 ms | core 1 ms | core 100 ms | do-nothing FMU 1 ms | SciPy Radau 1e-6 | paper RK45 1e-4 (steps) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for n, r in rows.items():
        paper = f"{r['paper']:.2f} ({r['paper_steps']})" if "paper" in r else "-"
        lines.append(f"| {n} | {r['fmu_0.001']:.3f} | {r['fmu_0.01']:.3f} | {r['fmu_0.1']:.3f} | {r['core_0.001']:.3f} | "
                     f"{r['core_0.1']:.3f} | {r['floor_0.001']:.3f} | {r['scipy']:.3f} ({r['scipy_steps']} steps) | {paper} |")
    lines += ["", "| case | FMU pose error 1 / 10 / 100 ms | SciPy Radau error | RK45 error |", "|---|---|---|---|"]
    for n, r in rows.items():
        lines.append(f"| {n} | {r['fmu_0.001_err']:.1e} / {r['fmu_0.01_err']:.1e} / {r['fmu_0.1_err']:.1e} | "
                     f"{r['scipy_err']:.1e} | {r.get('paper_err', float('nan')):.1e} |")
    lines += ["", "| ratio | target | " + " | ".join(f"case {n}" for n in rows) + " |",
              "|---|---|" + "---|" * len(rows)]
    for key, (label, limit) in TARGETS.items():
        cells = []
        for n in rows:
            v = rat[n].get(key)
            cells.append("-" if v is None else f"{v:.3f} {'ok' if v <= limit else 'MISSED'}")
        lines.append(f"| {label} | <= {limit} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = ["FMU 1 ms", "FMU 10 ms", "FMU 100 ms", "core 100 ms", "do-nothing 1 ms", "SciPy Radau", "RK45 1e-4"]
    keys = ["fmu_0.001", "fmu_0.01", "fmu_0.1", "core_0.1", "floor_0.001", "scipy", "paper"]
    fig, ax = plt.subplots(figsize=(9, 4.5))
    width = 0.25
    for i, (n, r) in enumerate(rows.items()):
        vals = [r.get(k, float("nan")) for k in keys]
        ax.bar([j + i * width for j in range(len(keys))], vals, width, label=f"case {n}")
    ax.set_xticks([j + width for j in range(len(keys))], labels, rotation=20)
    ax.set_yscale("log")
    ax.set_ylabel("wall time for 20 s simulated [s]")
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=7, help="rounds of runs (default 7)")
    parser.add_argument("--quick", action="store_true", help="skip the (slow) RK45 runs")
    parser.add_argument("--no-docs", action="store_true", help="do not rewrite docs/performance.md")
    args = parser.parse_args(argv)
    rows, startup = run(args.repeat, args.quick)
    rat = ratios(rows)
    text = table(rows, rat, startup)
    print(text)
    if not args.no_docs:
        doc = ROOT / "docs" / "performance.md"
        content = doc.read_text()
        begin, end = "<!-- benchmark:begin -->\n", "\n<!-- benchmark:end -->"
        i, j = content.index(begin) + len(begin), content.index(end)
        doc.write_text(content[:i] + text + content[j:])
        plot(rows, ROOT / "docs" / "performance.png")
    missed = [(n, k) for n in rat for k, v in rat[n].items() if v > TARGETS[k][1]]
    for n, k in missed:
        print(f"target missed on case {n}: {TARGETS[k][0]} = {rat[n][k]:.3f} > {TARGETS[k][1]}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
