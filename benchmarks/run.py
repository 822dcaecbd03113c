"""Benchmarks: the FMU against what a user would otherwise pick, in one process and one run.

    python benchmarks/run.py [--repeat 7] [--quick] [--write-docs]

For each of the paper's cases (20 s): the FMU through fmpy.simulate_fmu at 1, 10 and 100 ms
communication steps; the wcr core alone at the same steps; idiomatic SciPy (solve_ivp Radau,
rtol 1e-6, NumPy right-hand side); the paper's setting (solve_ivp RK45, rtol 1e-4); and the
overhead floor (an FMU with the same variable table and no physics). Times are medians of
--repeat runs, made in rounds (each run once per round); a ratio is the median of its ratios
within the rounds. Only ratios measured in this run are compared with the targets.

Then, as a user meets the FMU (each run a new process, in rounds with the do-nothing FMU): the
`fmpy simulate` command line on Case 1 at 10 ms, on a machine with empty caches (a new HOME,
XDG_CACHE_HOME and NUMBA_CACHE_DIR: nothing compiled, nothing copied yet) and with warm ones; and
the time per step at 1 ms in a C++ master, Ecos (ecospy, in process).

Prints the tables and the targets, and exits 1 if a target is missed. With --write-docs it writes
the tables into docs/performance.md (between markers) and the figure docs/performance.png.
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
    "fmu10_vs_scipy": ("FMU at 10 ms / idiomatic SciPy", 0.3),
    "fmu1_vs_floor": ("FMU at 1 ms / do-nothing FMU at 1 ms", 1.25),
    "fmu100_vs_paper": ("FMU at 100 ms / paper's RK45 setting", 0.01),
}
START_TARGETS = {  # name: (description, limit); Case 1 at 10 ms through the fmpy command line
    "first_run_s": ("first run on empty caches, new process [s]", 3.0),
    "new_process_vs_floor": ("new process / do-nothing FMU's new process", 1.5),
    "ecos_step_vs_floor": ("per step at 1 ms in Ecos / do-nothing FMU's", 1.5),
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


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def fmpy_command_line(fmu: str, inputs: Path, out: Path, env=None) -> float:
    """Seconds of one `fmpy simulate` of Case 1 at 10 ms (20 s, all outputs written) in a new
    process: interpreter start, imports, unpacking, loading (or compiling) the model, the run."""
    import subprocess
    case = CASES[1]
    command = [sys.executable, "-c", "import sys; from fmpy.cli import main; sys.exit(main())",
               "simulate", fmu, "--stop-time", "20", "--output-interval", "0.01",
               "--input-file", str(inputs), "--output-file", str(out),
               "--start-values", "psi_start", repr(case.psi0)]
    t0 = time.perf_counter()
    subprocess.run(command, capture_output=True, text=True, check=True, env=env, cwd=str(out.parent))
    return time.perf_counter() - t0


def empty_caches(folder: Path) -> dict:
    """The environment of a user who never ran this FMU: new HOME, no cache settings."""
    import os
    env = {k: v for k, v in os.environ.items() if k not in ("WCR_CACHE_DIR", "XDG_CACHE_HOME")}
    folder.mkdir(parents=True)
    env.update(HOME=str(folder / "home"), NUMBA_CACHE_DIR=str(folder / "numba"))
    return env


_ECOS = """
import os, statistics, sys, time
from ecospy import EcosSimulation, EcosSimulationStructure
steps, repeat, names = int(sys.argv[1]), int(sys.argv[2]), ("robot", "null")
sims = {}
for name, fmu in zip(names, sys.argv[3:5]):
    structure = EcosSimulationStructure()
    structure.add_model("m", fmu)
    sims[name] = sim = EcosSimulation(structure=structure, step_size=0.001)
    for variable, value in zip(("u_r1", "u_r2", "u_r3", "u_r4", "F_a"), sys.argv[5:10]):
        sim.set_real("m::" + variable, float(value))
    sim.init()
    sim.step(10)
times = {name: [] for name in names}
for _ in range(repeat):
    for name in names:
        t0 = time.perf_counter()
        sims[name].step(steps)
        times[name].append((time.perf_counter() - t0) / steps)
print(" ".join(",".join(repr(t) for t in times[name]) for name in names), flush=True)
os._exit(0)
"""


def ecos_per_step(robot: str, null: str, repeat: int, steps: int = 5000):
    """Seconds per 1 ms step of each FMU in Ecos (in process, a child of its own), in rounds:
    (robot's times, do-nothing's times), or None where ecospy cannot be loaded."""
    import subprocess
    u = CASES[1].inputs_at(0.0)
    done = subprocess.run([sys.executable, "-c", _ECOS, str(steps), str(repeat), robot, null,
                           *map(repr, u)], capture_output=True, text=True)
    if done.returncode != 0:
        print(f"Ecos not measured: {done.stderr.strip().splitlines()[-1:]}")
        return None
    robot_times, null_times = done.stdout.split()
    return [float(t) for t in robot_times.split(",")], [float(t) for t in null_times.split(",")]


def starts(robot: str, null: str, repeat: int) -> dict:
    """The start and per-step measurements (see the module's docstring), with their ratios."""
    from wcr.fmi.runner import write_input_csv
    work = Path(tempfile.mkdtemp(prefix="wcr_bench_start_"))
    inputs = work / "case1.csv"
    write_input_csv(CASES[1], inputs)
    fmpy_command_line(robot, inputs, work / "out.csv")          # this machine's warm caches
    times = {"first": [], "robot": [], "null": []}
    for i in range(repeat):
        times["first"].append(fmpy_command_line(robot, inputs, work / "out.csv", empty_caches(work / f"user{i}")))
        times["robot"].append(fmpy_command_line(robot, inputs, work / "out.csv"))
        times["null"].append(fmpy_command_line(null, inputs, work / "out.csv"))
    ecos = ecos_per_step(robot, null, repeat)
    row = {"first_s": statistics.median(times["first"]), "first_max": max(times["first"]),
           "first_min": min(times["first"]),
           "robot_s": statistics.median(times["robot"]), "null_s": statistics.median(times["null"]),
           "ratios": {"first_run_s": max(times["first"]),
                      "new_process_vs_floor": paired_ratio(times, "robot", "null")}}
    row["spread"] = {"first_run_s": (min(times["first"]), max(times["first"])),
                     "new_process_vs_floor": _ratio_range(times, "robot", "null")}
    if ecos is not None:
        times["ecos_robot"], times["ecos_null"] = ecos
        row["ecos_robot_us"] = statistics.median(ecos[0]) * 1e6
        row["ecos_null_us"] = statistics.median(ecos[1]) * 1e6
        row["ratios"]["ecos_step_vs_floor"] = paired_ratio(times, "ecos_robot", "ecos_null")
        row["spread"]["ecos_step_vs_floor"] = _ratio_range(times, "ecos_robot", "ecos_null")
    print("start: " + ", ".join(f"{k} {v:.4g}" for k, v in row.items() if isinstance(v, float))
          + ", " + ", ".join(f"{k} {v:.3f}" for k, v in row["ratios"].items()), flush=True)
    return row


def _ratio_range(times, a, b):
    ratios = [x / y for x, y in zip(times[a], times[b])]
    return min(ratios), max(ratios)


def run(repeat: int, quick: bool):
    robot = str(ensure_robot_fmu())
    null = str(build(NULL_FMU, Path(tempfile.mkdtemp(prefix="wcr_bench_"))))
    launch = starts(robot, null, repeat)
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
        pairs = {"fmu100_vs_scipy": ("fmu_0.1", "scipy"), "fmu10_vs_scipy": ("fmu_0.01", "scipy"),
                 "fmu1_vs_floor": ("fmu_0.001", "floor_0.001")}
        row["ratios"] = {k: paired_ratio(times, a, b) for k, (a, b) in pairs.items()}
        row["spread"] = {k: _ratio_range(times, a, b) for k, (a, b) in pairs.items()}
        row["time_range"] = {k: (min(t), max(t)) for k, t in times.items()}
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
        print(f"case {n}: " + ", ".join(f"{k} {v:.4g}" for k, v in row.items() if isinstance(v, float))
              + ", " + ", ".join(f"{k} {v:.3f}" for k, v in row["ratios"].items()), flush=True)
    return rows, launch


def ratios(rows):
    return {n: r["ratios"] for n, r in rows.items()}


def table(rows, rat, start, load):
    lines = [f"Solver: {default_solver()}. Load average before and after the run: {load} (2 cores, "
             "shared). Times in seconds (median of the rounds, after one run that loads the "
             "compiled model); ratios are medians of the ratios within each round of runs, with "
             "their range over the rounds; pose error in m against SciPy's Radau at rtol 1e-10.", "",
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
            spread = rows[n]["spread"].get(key)
            cells.append("-" if v is None else f"{v:.3f} {_verdict(v, limit)}"
                         + (f" ({spread[0]:.3f}-{spread[1]:.3f})" if spread else ""))
        lines.append(f"| {label} | <= {limit} | " + " | ".join(cells) + " |")
    lines += ["", "As a user meets it, Case 1 at 10 ms through the `fmpy simulate` command line, each run "
              f"a new process (the do-nothing FMU: {start['null_s']:.2f} s; the robot's with warm caches: "
              f"{start['robot_s']:.2f} s; on empty caches: {start['first_s']:.2f} s, "
              f"{start['first_min']:.2f}-{start['first_max']:.2f} s), and per step at 1 ms in Ecos "
              "(in process) " + (f"({start['ecos_robot_us']:.2f} us against {start['ecos_null_us']:.2f} us)"
                                 if "ecos_robot_us" in start else "(not measured: ecospy missing)") + ":", "",
              "| measure | target | value (range over the rounds) |", "|---|---|---|"]
    for key, (label, limit) in START_TARGETS.items():
        v = start["ratios"].get(key)
        low, high = start["spread"].get(key, (None, None))
        value = "-" if v is None else f"{v:.3f} {_verdict(v, limit)} ({low:.3f}-{high:.3f})"
        lines.append(f"| {label} | <= {limit} | {value} |")
    lines.append("")
    lines.append("The first run's target holds for its slowest round; the ratios are medians.")
    return "\n".join(lines)


def readme_blocks(doc: str) -> dict:
    """The README's numbers, from the latest run in docs/performance.md (``doc``, its text, as
    this script wrote it): each with the conditions it was measured under, and the targets that
    run MISSED named where the README makes the claim. {marker name: text}."""
    import re
    block = doc[doc.index("<!-- benchmark:begin -->"):doc.index("<!-- benchmark:end -->")]
    load = re.search(r"Load average before and after the run: ([^(]+) \((\d+) cores", block)
    where = f"benchmarks/run.py on {load.group(2)} shared cores, load average {load.group(1).strip()}"
    rounds = re.search(r"over the rounds.*?\n", block)
    first = re.search(r"on empty caches: ([\d.]+) s, ([\d.]+)-([\d.]+) s", block)
    warm = re.search(r"\| new process / do-nothing FMU's new process \| <= [\d.]+ \| ([\d.]+)", block)
    times = {}
    for line in block.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 9 and cells[0].isdigit():
            times[cells[0]] = [float(c) for c in cells[1:4]]
    missed = []
    for line in block.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and any("MISSED" in c for c in cells[2:]):
            cases = [f"case {k}" for k, c in enumerate(cells[2:], 1) if "MISSED" in c] if len(cells) == 5 else []
            values = [c.split()[0] for c in cells[2:] if "MISSED" in c]
            missed.append(f"{cells[0]} {cells[1]}: {', '.join(f'{v} in {c}' for v, c in zip(values, cases)) or values[0]}")
    missed_text = ("; targets missed in that run: " + "; ".join(missed)) if missed else "; every target met"
    span = {step: (min(t[i] for t in times.values()), max(t[i] for t in times.values()))
            for i, step in enumerate(("1 ms", "10 ms", "100 ms"))}
    speed = ", ".join(f"{lo:.2g}-{hi:.2g} s at {step}" for step, (lo, hi) in reversed(list(span.items())))
    return {
        "benchmark-start": (f"the first run on empty caches (a new user's `fmpy simulate` of Case 1 at 10 ms, new "
                            f"process) took {first.group(1)} s ({first.group(2)}-{first.group(3)} s over the rounds; "
                            f"{where}: a busier machine takes longer); with warm caches a new process took "
                            f"{warm.group(1)} times the do-nothing FMU's"),
        "benchmark-speed": (f"a 20 s case through `fmpy.simulate_fmu` took {speed} steps over the paper's three "
                            f"cases ({where}){missed_text}"),
    }


def write_readme(doc_path: Path, readme: Path) -> None:
    """Write the README's blocks from docs/performance.md (python benchmarks/run.py --readme)."""
    for name, text in readme_blocks(doc_path.read_text()).items():
        write_between(readme, name, text)


def write_between(path: Path, name: str, text: str) -> None:
    content = path.read_text()
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    i, j = content.index(begin) + len(begin), content.index(end)
    path.write_text(content[:i] + text + content[j:])


def _verdict(value, limit):
    return "ok" if value <= limit else "MISSED"


def plot(rows, start, path, load, repeat):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    labels = ["FMU 1 ms", "FMU 10 ms", "FMU 100 ms", "core 100 ms", "do-nothing 1 ms", "SciPy Radau", "RK45 1e-4"]
    keys = ["fmu_0.001", "fmu_0.01", "fmu_0.1", "core_0.1", "floor_0.001", "scipy", "paper"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1.1, 1]})
    width = 0.25
    for i, (n, r) in enumerate(rows.items()):
        vals = [r.get(k, float("nan")) for k in keys]
        spans = [r["time_range"].get(k, (v, v)) for k, v in zip(keys, vals)]
        errors = [[v - lo for v, (lo, _) in zip(vals, spans)], [hi - v for v, (_, hi) in zip(vals, spans)]]
        ax.bar([j + i * width for j in range(len(keys))], vals, width, yerr=errors, capsize=2,
               label=f"case {n}")
    ax.set_xticks([j + width for j in range(len(keys))], labels, rotation=20)
    ax.set_yscale("log")
    ax.set_ylabel("wall time for 20 s simulated [s]")
    ax.set_title("Wall time (median; bars: range over the rounds)")
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    # The ratios against their targets.
    short = {"fmu100_vs_scipy": "FMU 100 ms /\nSciPy", "fmu10_vs_scipy": "FMU 10 ms /\nSciPy",
             "fmu1_vs_floor": "FMU 1 ms /\ndo-nothing", "fmu100_vs_paper": "FMU 100 ms /\nRK45 1e-4",
             "new_process_vs_floor": "new process /\ndo-nothing", "ecos_step_vs_floor": "Ecos step /\ndo-nothing"}
    items = [(short[k], rows[n]["ratios"][k], rows[n]["spread"].get(k),
              TARGETS[k][1], f"case {n}") for k in TARGETS for n in rows if k in rows[n]["ratios"]]
    items += [(short[k], start["ratios"][k], start["spread"][k],
               START_TARGETS[k][1], "case 1") for k in START_TARGETS if k in start["ratios"]
              and k != "first_run_s"]
    colors = {f"case {n}": f"C{i}" for i, n in enumerate(rows)}
    names = list(dict.fromkeys(item[0] for item in items))
    xs = [j + 1.5 * names.index(item[0]) for j, item in enumerate(items)]     # a gap between groups
    seen = set()
    for x, (label, value, spread, limit, case) in zip(xs, items):
        lo, hi = spread or (value, value)
        bx.errorbar([x], [value], yerr=[[value - lo], [hi - value]], fmt="o", color=colors[case],
                    capsize=3, label=case if case not in seen else None)
        seen.add(case)
        bx.plot([x - 0.4, x + 0.4], [limit, limit], color="red", lw=2,
                label="target" if "target" not in seen else None)
        seen.add("target")
    # slanted: the one-item groups (new process, Ecos step) are too close for level labels
    bx.set_xticks([sum(x for x, item in zip(xs, items) if item[0] == name)
                   / sum(1 for item in items if item[0] == name) for name in names],
                  [name.replace("\n", " ") for name in names], fontsize=7,
                  rotation=30, ha="right", rotation_mode="anchor")
    bx.set_yscale("log")
    bx.set_ylabel("ratio (median; bars: range over the rounds)")
    first = start["ratios"]["first_run_s"]
    bx.set_title(f"Ratios and targets (first run on empty caches: {first:.2f} s, target "
                 f"{START_TARGETS['first_run_s'][1]:g} s)", fontsize=10)
    bx.legend(fontsize=8)
    bx.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"wcr benchmark (benchmarks/run.py, {repeat} rounds; load average {load} on 2 "
                 "shared cores)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=7, help="rounds of runs (default 7)")
    parser.add_argument("--quick", action="store_true", help="skip the (slow) RK45 runs")
    parser.add_argument("--write-docs", action="store_true",
                        help="write the tables into docs/performance.md and the figure docs/performance.png")
    parser.add_argument("--readme", action="store_true",
                        help="only write the README's numbers from the latest run in docs/performance.md")
    args = parser.parse_args(argv)
    if args.readme:
        write_readme(ROOT / "docs" / "performance.md", ROOT / "README.md")
        return 0
    before = loadavg()
    rows, start = run(args.repeat, args.quick)
    load = f"{before} / {loadavg()}"
    rat = ratios(rows)
    text = table(rows, rat, start, load)
    print(text)
    if args.write_docs:
        write_between(ROOT / "docs" / "performance.md", "benchmark", "\n" + text + "\n")
        write_readme(ROOT / "docs" / "performance.md", ROOT / "README.md")
        plot(rows, start, ROOT / "docs" / "performance.png", load, args.repeat)
    missed = [f"case {n}: {TARGETS[k][0]} = {rat[n][k]:.3f} > {TARGETS[k][1]}"
              for n in rat for k, v in rat[n].items() if v > TARGETS[k][1]]
    missed += [f"{START_TARGETS[k][0]} = {v:.3f} > {START_TARGETS[k][1]}"
               for k, v in start["ratios"].items() if v > START_TARGETS[k][1]]
    for line in missed:
        print(f"target missed: {line}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
