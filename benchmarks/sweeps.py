"""Benchmark of the Dask sweeps, in one run: speed-up, 2 workers against a plain process, Dask's
share, why a worker was slower than a plain process, and a large Monte-Carlo study's time and
worker memory.

    python benchmarks/sweeps.py [--samples 1000] [--mc-samples 10000] [--write-docs]

1. The holding envelope with --samples samples in one plain process without Dask (a fresh
   interpreter that loads the FMU and runs the same judged runs in a loop): the baseline.
   Then two such processes at once, half of the samples each: what the machine's cores allow
   right now (they may be shared).
2. The same study on a LocalCluster of 1 worker, then of 2 workers (wall time of
   wcr.studies.sweep.run_study: cluster start, the FMU's task and sweep). Rows of 1 worker, 2 workers
   and the plain process must be identical.
3. A Monte-Carlo study of --mc-samples samples on 2 workers, the workers' resident memory
   sampled every second.

4. The cause of a worker's slowdown against a plain process, in each round: --ab-samples
   samples on 1 and on 2 workers with Dask's default intervals of the workers' event loop (the
   tick every 20 ms, the memory monitor every 100 ms, the system monitor every 500 ms) and with
   the sweeps' settings (wcr.studies.sweep.WORKER_CONFIG: once a second), alternating. For each:
   per sample the wall time and the CPU time of the thread that ran it, and how often that
   thread slept (voluntary context switches: waits for the GIL; a plain process never sleeps).

The runs of 1. and 2. are made in --rounds rounds (default 3), and each keeps its fastest; the
plain process and the 1-worker run are made back to back (their order swapped every round), and a
worker against a plain process is the median over the rounds of the ratio of each such pair.
Every time is stated with the 1-minute load average at its end (the cores may be shared).
Prints the ratios against their targets (exit status 1 if one is missed). With --write-docs it
writes the numbers into docs/sweeps.md and docs/performance.md (between markers) and the
studies' figures into docs/figures/.
"""
from __future__ import annotations

import argparse
import json
import statistics
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wcr.fmi.runner import ensure_robot_fmu  # noqa: E402
from wcr.studies import sweep  # noqa: E402

TARGETS = {  # name: (description, limit, "max" or "min")
    "speedup": ("1,000-sample holding envelope: time on 1 worker / time on 2 workers", 1.8, "min"),
    # issue 26: "a per-worker efficiency of at least 1.5 against a plain process": 2 workers
    # against one plain process, i.e. each worker at least 0.75 of a plain process (the earlier
    # ratio, per-worker time / plain time <= 1.5, allowed 1.33 and was a time, lower is better)
    "vs_plain": ("2 workers against a plain process without Dask: plain time / time on 2 workers "
                 "(per-worker efficiency x 2)", 1.5, "min"),
    "one_worker": ("a worker against a plain process: time per sample on 1 worker (sweep, without "
                   "the cluster's start) / plain process, the two back to back; median of the rounds", 1.1, "max"),
    "dask_share": ("share of the 2 workers' time not spent in the runs (scheduler, transfers, idle)", 0.05, "max"),
    "client_share": ("CPU of the client and scheduler per second of the runs' work, 2 workers", 0.05, "max"),
    "memory_growth": ("10,000-sample Monte-Carlo: worker memory growth, last quarter / second quarter - 1",
                      0.05, "max"),
}


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def load1() -> float:
    """The 1-minute load average now."""
    return float(Path("/proc/loadavg").read_text().split()[0])


#: The sweeps' Dask settings before issue 26 (Dask's defaults but the profiler): the A/B's "before".
DASK_DEFAULTS = {"distributed.worker.profile.enabled": False}


def plain_run(study: str, n: int, iterations: int, fmu: str, out: str, part: str = "0/1") -> None:
    """In this (fresh) process, without Dask: load the FMU, run the study's samples in a loop
    (with ``part`` k/K only every K-th sample from the k-th on)."""
    k, K = (int(x) for x in part.split("/"))
    t0 = time.perf_counter()
    data = Path(fmu).read_bytes()
    sweep._fmu_on_worker(data)
    t1, c1, z1 = time.perf_counter(), time.thread_time(), sweep.thread_sleeps()
    rows = [sweep.run_sample(study, s, data, iterations, {}) for s in sweep.STUDIES[study](n)[k::K]]
    t2, c2, z2 = time.perf_counter(), time.thread_time(), sweep.thread_sleeps()
    sweep.write_results(rows, Path(out))
    print(json.dumps({"load": t1 - t0, "run": t2 - t1, "cpu": c2 - c1, "sleeps": z2 - z1, "n": len(rows),
                      "loadavg": load1()}))


def without_reruns(rows):
    return [{k: v for k, v in r.items() if k != "reruns"} for r in rows]


def timed_study(study, n, workers, iterations, fmu, memory_every=None, worker_config=None, progress=sys.stderr):
    stats = sweep.SweepStats()
    t0 = time.perf_counter()
    rows = sweep.run_study(study, n, workers=workers, fmu=fmu, iterations=iterations, stats=stats,
                           memory_every=memory_every, worker_config=worker_config, progress=progress)
    stats.loadavg = load1()
    return time.perf_counter() - t0, rows, stats


def memory_summary(stats: sweep.SweepStats) -> dict:
    """Peak RSS and growth per worker (last quarter of the sweep against its second quarter;
    the first quarter includes loading the FMU)."""
    per_pid: dict = {}
    for t, sample in stats.worker_rss:
        for pid, rss in sample.items():
            per_pid.setdefault(pid, []).append((t, rss))
    peak = max(rss for series in per_pid.values() for _, rss in series)
    growth = []
    for series in per_pid.values():
        T = series[-1][0]
        second = [rss for t, rss in series if 0.25 * T <= t < 0.5 * T]
        last = [rss for t, rss in series if t >= 0.75 * T]
        if second and last:
            growth.append(max(last) / max(second) - 1)
    return {"peak_mb": peak / 2 ** 20, "growth": max(growth) if growth else float("nan"),
            "samples": len(stats.worker_rss), "workers": len(per_pid)}


def lift_off_sentence(rows) -> str:
    """The closed-form bounds and where the smallest normal force reaches zero, read from the
    lift-off study's rows."""
    from wcr.physics.parameters import F_A_PAPER, Parameters
    p = Parameters()
    bounds = (f"For the paper's robot l_r / mu_r = {p.l_r / p.mu_r:.3f} m and F_a l_r / (m g) = "
              f"{F_A_PAPER * p.l_r / (p.m * p.g):.3f} m. ")
    torques = sorted({r["u_r"] for r in rows})
    parts = []
    for u in (torques[0], torques[-1]):
        held = [r["H"] for r in rows if r["u_r"] == u and r["outcome"] != "lift-off"]
        lifted = [r["H"] for r in rows if r["u_r"] == u and r["outcome"] == "lift-off"]
        parts.append(f"{u:g} N m: between H = {max(held):.3f} m (held) and {min(lifted):.3f} m (lifted)"
                     if held and lifted else f"{u:g} N m: no boundary in the range")
    return (bounds + f"The boundary of the {len(rows)}-sample study at a drive torque of "
            + "; at ".join(parts) + ".")


def climb_sentence(rows) -> str:
    c = sweep.climb_versus_hold(rows)
    step = (sweep.F_A_RANGE[1] - sweep.F_A_RANGE[0]) / 2 ** 12
    return (f"In the benchmark's {c['rows']}-sample holding envelope (12 bisection steps of "
            f"{step:.2f} N), climb and hold differ in {c['differ']} rows, by at most {c['max_abs']:.2f} N; "
            f"in {c['climb_less']} of them climbing needs less.")


def autogroup() -> str:
    """Whether the kernel shares the cores between sessions (autogroup scheduling)."""
    try:
        return {"1": "on", "0": "off"}.get(Path("/proc/sys/kernel/sched_autogroup_enabled").read_text().strip(), "?")
    except OSError:
        return "not available"


def where_the_time_goes(plain: dict, n: int, s1, s2, halves_cpu: float) -> str:
    """Per sample: wall time and the CPU time of the thread that ran it, in the plain process and
    in the workers' tasks, so that a worker's slowdown is told apart as more work (CPU) or as
    waiting (wall time beyond the CPU: for the GIL, for a core), and how often the thread slept."""
    def ms(x):
        return f"{1000 * x / n:.1f} ms"
    return (f"Per sample, wall time and CPU time of the thread that ran it: plain process {ms(plain['run'])} "
            f"and {ms(plain['cpu'])} (load {plain['loadavg']:.1f}); tasks on 1 worker {ms(s1.busy_seconds)} and "
            f"{ms(s1.busy_cpu_seconds)} (load {s1.loadavg:.1f}); tasks on 2 workers {ms(s2.busy_seconds)} and "
            f"{ms(s2.busy_cpu_seconds)} (summed over both; load {s2.loadavg:.1f}). "
            f"A task's CPU time / the plain process's: {s1.busy_cpu_seconds / plain['cpu']:.2f} on 1 worker, "
            f"{s2.busy_cpu_seconds / plain['cpu']:.2f} on 2; its wall time / its CPU time: "
            f"{s1.busy_seconds / s1.busy_cpu_seconds:.2f} and {s2.busy_seconds / s2.busy_cpu_seconds:.2f} "
            f"(the plain process: {plain['run'] / plain['cpu']:.2f}); the thread slept "
            f"{s1.busy_sleeps / n:.2f} and {s2.busy_sleeps / n:.2f} times per sample (the plain process: "
            f"{plain['sleeps'] / n:.2f}). Two plain processes at once used {1000 * halves_cpu:.1f} ms of CPU per "
            f"sample ({halves_cpu / (plain['cpu'] / n):.2f} of one alone: what running two at once costs on "
            f"these cores, with or without Dask). Dask's cost per task (the workers' time not spent in the runs, "
            f"per task): {1000 * s1.dask_seconds_per_task:.1f} ms on 1 worker, "
            f"{1000 * s2.dask_seconds_per_task:.1f} ms on 2, against {1000 * s2.busy_seconds / s2.tasks:.0f} ms "
            f"of runs per task.")


def ab_table(ab: dict, plains: list, n_ab: int) -> str:
    """The A/B of the cause: per configuration the median over the rounds of the time per sample,
    the thread's CPU per sample, wall / CPU and how often it slept per sample, with the loads."""
    import statistics

    def row(name, entries):
        wall = statistics.median(e["wall"] / e["n"] for e in entries)
        cpu = statistics.median(e["cpu"] / e["n"] for e in entries)
        busy = statistics.median(e["busy"] / e["cpu"] for e in entries)
        sleeps = statistics.median(e["sleeps"] / e["n"] for e in entries)
        loads = ", ".join(f"{e['loadavg']:.1f}" for e in entries)
        return (f"| {name} | {1000 * wall:.1f} ms | {1000 * cpu:.1f} ms | {busy:.2f} | {sleeps:.2f} | {loads} |")
    plain_entries = [{"wall": p["run"], "cpu": p["cpu"], "busy": p["run"], "sleeps": p["sleeps"], "n": p["n"],
                      "loadavg": p["loadavg"]} for p in plains]
    lines = [f"| {n_ab} samples, medians over the rounds | time per sample | CPU per sample (the runs' thread) | "
             "runs' wall / CPU | sleeps per sample | load (each round) |", "|---|---|---|---|---|---|",
             row(f"plain process (the {plain_entries[0]['n']} samples)", plain_entries)]
    for workers in (1, 2):
        for config in ("defaults", "ours"):
            what = ("Dask's default intervals (tick 20 ms, memory 100 ms, system 500 ms)" if config == "defaults"
                    else "the sweeps' settings (once a second)")
            lines.append(row(f"{workers} worker{'s' if workers > 1 else ''}, {what}", ab[(workers, config)]))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000, help="holding-envelope samples")
    ap.add_argument("--iterations", type=int, default=12)
    ap.add_argument("--mc-samples", type=int, default=10000, help="Monte-Carlo samples")
    ap.add_argument("--lift-off-samples", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=3,
                    help="rounds of the speed-up runs (fastest of each kept; a worker against a plain process: "
                         "the median of the rounds' back-to-back ratios)")
    ap.add_argument("--ab-samples", type=int, default=200,
                    help="samples of the A/B of Dask's default intervals against the sweeps' settings")
    ap.add_argument("--write-docs", action="store_true", help="write the numbers into docs/sweeps.md")
    ap.add_argument("--plain-run", nargs=2, metavar=("FMU", "OUT"), help=argparse.SUPPRESS)
    ap.add_argument("--part", default="0/1", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.plain_run:
        return plain_run("holding-envelope", args.samples, args.iterations, *args.plain_run, args.part)

    load_before = loadavg()
    fmu = str(ensure_robot_fmu())
    n, it = args.samples, args.iterations
    work = Path(tempfile.mkdtemp(prefix="wcr_sweep_bench_"))
    print(f"load average before: {load_before}; {os.cpu_count()} cores", flush=True)

    def plain(out, part="0/1"):
        return subprocess.Popen([sys.executable, __file__, "--samples", str(n), "--iterations", str(it),
                                 "--plain-run", fmu, str(out), "--part", part], stdout=subprocess.PIPE, text=True)

    # rounds of (plain, two plain at once, 1 worker, 2 workers); each time is the fastest of its
    # rounds, the usual filter for interference from other work on shared cores
    runs = {"plain": [], "halves": [], "halves_cpu": [], "one": [], "two": []}
    ab = {(w, c): [] for w in (1, 2) for c in ("defaults", "ours")}
    pairs = []          # per round: a worker against the plain process run just before or after it
    for r in range(args.rounds):
        # the cause: Dask's default intervals against the sweeps' settings, alternating (the
        # order swapped every round, so that a drift of the load does not favour one)
        order = ("defaults", "ours") if r % 2 == 0 else ("ours", "defaults")
        for workers in (1, 2):
            for config in order:
                _, _, st = timed_study("holding-envelope", args.ab_samples, workers, it, fmu, progress=None,
                                       worker_config=DASK_DEFAULTS if config == "defaults" else None)
                ab[(workers, config)].append({"wall": st.sweep_seconds, "busy": st.busy_seconds,
                                              "cpu": st.busy_cpu_seconds, "sleeps": st.busy_sleeps,
                                              "n": args.ab_samples, "loadavg": st.loadavg})
                print(f"A/B {workers} worker(s), {config}: {st.sweep_seconds:.1f} s, "
                      f"{st.busy_sleeps / args.ab_samples:.2f} sleeps per sample, load {st.loadavg:.1f}", flush=True)
        # a worker against a plain process: the two back to back, in the order swapped every
        # round, their ratio taken per round (the machine's speed drifts by up to 2x within
        # minutes: times of different rounds are not compared)
        for what in (("plain", "one") if r % 2 == 0 else ("one", "plain")):
            if what == "plain":
                one = json.loads(plain(work / "plain").communicate()[0])
                runs["plain"].append(one)
                print(f"round {r + 1}: plain process: load {one['load']:.2f} s, {n} samples {one['run']:.1f} s",
                      flush=True)
            else:
                runs["one"].append(timed_study("holding-envelope", n, 1, it, fmu))
                print(f"\n1 worker: {runs['one'][-1][0]:.1f} s", flush=True)
        pairs.append({"ratio": (runs["one"][-1][2].sweep_seconds / n) / (one["run"] / one["n"]),
                      "loads": (one["loadavg"], runs["one"][-1][2].loadavg)})
        print(f"round {r + 1}: a worker's time per sample / the plain process's, back to back: "
              f"{pairs[-1]['ratio']:.3f}", flush=True)
        # the machine's own ceiling: two plain processes at once, half of the samples each
        halves = [json.loads(proc.communicate()[0]) for proc in [plain(work / f"half{k}", f"{k}/2") for k in range(2)]]
        runs["halves"].append(max(h["load"] + h["run"] for h in halves))
        runs["halves_cpu"].append(sum(h["cpu"] for h in halves) / sum(h["n"] for h in halves))
        print(f"two plain processes at once: {runs['halves'][-1]:.1f} s", flush=True)
        runs["two"].append(timed_study("holding-envelope", n, 2, it, fmu))
        print(f"\n2 workers: {runs['two'][-1][0]:.1f} s", flush=True)
    one = min(runs["plain"], key=lambda o: o["load"] + o["run"])
    plain_work = one["load"] + one["run"]
    ceiling = plain_work / min(runs["halves"])
    t1, rows1, s1 = min(runs["one"], key=lambda x: x[0])
    t2, rows2, s2 = min(runs["two"], key=lambda x: x[0])
    sweep.write_results(without_reruns(rows1), work / "one")
    sweep.write_results(without_reruns(rows2), work / "two")
    identical = ((work / "one" / "results.csv").read_bytes() == (work / "two" / "results.csv").read_bytes()
                 == (work / "plain" / "results.csv").read_bytes())

    t_mc, rows_mc, s_mc = timed_study("monte-carlo", args.mc_samples, 2, it, fmu, memory_every=1.0)
    mem = memory_summary(s_mc)
    print(f"\nMonte-Carlo {args.mc_samples}: {t_mc:.1f} s, peak worker RSS {mem['peak_mb']:.0f} MB", flush=True)
    t_lo, rows_lo, _ = timed_study("lift-off", args.lift_off_samples, 2, it, fmu)
    load_after = loadavg()

    ratios = {"speedup": t1 / t2, "vs_plain": plain_work / t2,
              "one_worker": statistics.median(p["ratio"] for p in pairs), "dask_share": s2.dask_share,
              "client_share": s2.client_share,
              "memory_growth": mem["growth"]}
    pair_text = ", ".join(f"{p['ratio']:.3f} (loads {p['loads'][0]:.1f}, {p['loads'][1]:.1f})" for p in pairs)
    print(f"\nload average after: {load_after}")
    print(f"rows of the plain process, 1 worker and 2 workers identical: {identical}")
    missed = []
    for name, (what, limit, kind) in TARGETS.items():
        ok = ratios[name] >= limit if kind == "min" else ratios[name] <= limit
        missed += [] if ok else [name]
        print(f"{what}: {ratios[name]:.3f} (target {'>=' if kind == 'min' else '<='} {limit}) "
              f"{'ok' if ok else 'MISSED'}")
    print(f"kernel autogroup scheduling: {autogroup()}")
    print(f"two plain processes at once (the machine's ceiling now): {ceiling:.2f}x; "
          f"Dask's speed-up is {ratios['speedup'] / ceiling:.2f} of it")
    where = where_the_time_goes(one, n, s1, s2, min(runs["halves_cpu"]))
    print(where)
    print(f"sweep part only (without cluster start): speed-up {s1.sweep_seconds / s2.sweep_seconds:.2f}, "
          f"2 workers against the plain process {one['run'] / s2.sweep_seconds:.2f}; "
          f"Dask share on 1 worker {s1.dask_share:.3f}")
    table = ab_table(ab, runs["plain"], args.ab_samples)
    print(table)

    if args.write_docs:
        doc = ROOT / "docs" / "sweeps.md"
        text = doc.read_text()
        speed = "\n".join([
            f"Measured by `python benchmarks/sweeps.py --write-docs` (fastest of {args.rounds} rounds; 2 cores; load average "
            f"{load_before} before, {load_after} after: the cores were shared with other work):",
            "",
            "| | time | per sample |",
            "|---|---|---|",
            f"| {n} samples, plain process without Dask (loading the FMU {one['load']:.1f} s; load "
            f"{one['loadavg']:.1f}) | {plain_work:.1f} s | {1000 * plain_work / n:.1f} ms |",
            f"| {n} samples, LocalCluster of 1 worker (start {s1.start_seconds:.1f} s, {s1.tasks} tasks "
            f"of {s1.batch}; load {s1.loadavg:.1f}) | {t1:.1f} s | {1000 * t1 / n:.1f} ms |",
            f"| {n} samples, LocalCluster of 2 workers (start {s2.start_seconds:.1f} s, {s2.tasks} tasks "
            f"of {s2.batch}; load {s2.loadavg:.1f}) | {t2:.1f} s | {1000 * t2 / n:.1f} ms |",
            f"| {args.mc_samples} Monte-Carlo samples, 2 workers ({s_mc.tasks} tasks of {s_mc.batch}; load "
            f"{s_mc.loadavg:.1f}) | "
            f"{t_mc:.1f} s | {1000 * t_mc / args.mc_samples:.2f} ms |",
            "",
            f"Speed-up on 2 workers: {ratios['speedup']:.2f}x (target 1.8x); two plain processes at once "
            f"ran {ceiling:.2f}x as fast as one in the same run (what the shared cores allowed). 2 workers "
            f"against a plain process: {ratios['vs_plain']:.2f}x (target at least 1.5; per-worker efficiency "
            f"{ratios['vs_plain'] / 2:.2f}). A worker's time per sample / the plain process's: "
            f"{ratios['one_worker']:.2f} (target at most 1.1; the median over the rounds of the two run back to back, "
            f"each round: {pair_text}). Share of the "
            f"workers' time not spent in the runs: {100 * ratios['dask_share']:.1f} % (target below 5 %); CPU of "
            f"the client and scheduler: {100 * ratios['client_share']:.1f} % of the runs' work. "
            f"Rows of the plain process, 1 and 2 workers identical: {identical}.",
            "",
            where,
            "",
            "Why a worker was slower than a plain process, and what changed: docs/performance.md, "
            "\"Sweeps on Dask\".",
            "",
            f"The {args.mc_samples}-sample Monte-Carlo study: peak worker memory {mem['peak_mb']:.0f} MB "
            f"(resident, {mem['samples']} samples of {mem['workers']} workers), growth from the second to "
            f"the last quarter of the sweep {100 * mem['growth']:.1f} %.",
        ])
        for name, block in (("speedup", speed),
                            ("holding-facts", sweep.holding_facts_markdown(sweep.holding_facts(Path(fmu).read_bytes()))),
                            ("lift-off", lift_off_sentence(rows_lo)),
                            ("climb-versus-hold", climb_sentence(rows2))):
            begin, end = f"<!-- {name}:begin -->\n", f"\n<!-- {name}:end -->"
            i, j = text.index(begin) + len(begin), text.index(end)
            text = text[:i] + block + text[j:]
        doc.write_text(text)
        perf = ROOT / "docs" / "performance.md"
        verdicts = []
        for name, (what, limit, kind) in TARGETS.items():
            ok = ratios[name] >= limit if kind == "min" else ratios[name] <= limit
            verdicts.append(f"| {what} | {'>=' if kind == 'min' else '<='} {limit} | {ratios[name]:.3f} "
                            f"{'ok' if ok else 'MISSED'} |")
        block = "\n".join([
            f"Measured by `python benchmarks/sweeps.py --write-docs` ({args.rounds} rounds, the fastest of each "
            f"configuration kept; 2 cores shared with other work, load average {load_before} before, {load_after} "
            f"after; the 1-minute load at the end of each run is given with it):",
            "",
            "| measure | target | value |", "|---|---|---|", *verdicts,
            "",
            f"Two plain processes at once, half the samples each, ran {ceiling:.2f}x as fast as one in the same "
            f"run: the speed-up the shared cores allowed then (Dask reached {ratios['speedup'] / ceiling:.2f} of it). "
            f"Time of the 1,000 samples: plain process {plain_work:.1f} s (load {one['loadavg']:.1f}), 1 worker "
            f"{t1:.1f} s (load {s1.loadavg:.1f}), 2 workers {t2:.1f} s (load {s2.loadavg:.1f}), each with the "
            f"cluster's start ({s1.start_seconds:.1f} s, {s2.start_seconds:.1f} s). The kernel's autogroup "
            f"scheduling is {autogroup()} here: with it on, the cores are shared between sessions, and all "
            f"processes this benchmark starts are in its session, so while other sessions keep the cores busy "
            f"two processes get about the CPU one would (the ceiling above). "
            f"Missed: {', '.join(missed) if missed else 'none'}.",
            "",
            where,
            "",
            "The cause, A/B in the same run (each configuration once per round, alternating):",
            "",
            table,
        ])
        text = perf.read_text()
        begin, end = "<!-- sweeps:begin -->\n", "\n<!-- sweeps:end -->"
        i, j = text.index(begin) + len(begin), text.index(end)
        perf.write_text(text[:i] + block + text[j:])
        figures = ROOT / "docs" / "figures"
        for study, rows in (("holding-envelope", rows2), ("monte-carlo", rows_mc), ("lift-off", rows_lo)):
            sweep.figure(study, rows, figures, nominal=sweep.nominal_row(study, Path(fmu)))
        print(f"wrote {doc}, {perf} and the figures in {figures}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
