"""The co-simulation master's own time per step on the waypoint mission: all but the FMUs' calls.

    python benchmarks/master_step.py [--steps 3000] [--step 0.001] [--rounds 3] [--write-docs]

Runs the mission (robot and three controller FMUs, Jacobi and Gauss-Seidel) through
wcr.cosim.master.simulate with every fmi2Get/fmi2Set/fmi2DoStep call of the FMUs timed
(fmpy's FMU2Slave.instantiate is wrapped so that each instance's call wrappers add the time
inside each call to a sum). The master's own time per step is (wall time of the stepping loop, from the first
fmi2DoStep to the last - time inside the FMUs' calls) / steps; the wrappers' own cost (a Python call and two clock reads per FMU call,
about 16 calls per step) is counted as the master's, so the number is an upper bound. Also
counts the FMU calls per step, and gives the same as CPU time of the thread (which other
processes on the cores do not inflate). Best of --rounds (by the master's own CPU time). With --write-docs the table goes into
docs/cosimulation.md between the master-step markers.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DOC = ROOT / "docs" / "cosimulation.md"
BEGIN, END = "<!-- master-step:begin -->", "<!-- master-step:end -->"
TIMED = ("fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
         "fmi2DoStep")


def measure(ssp, steps, step, algorithm):
    """(wall time per step of the stepping loop, wall time inside the FMUs' calls per step, the
    same two as CPU time of the thread, FMU calls per step): the loop is timed from the first
    fmi2DoStep's start to the last's end; the deliveries before the first step count as the
    initialisation's. The CPU times do not count what other processes take of the cores."""
    import fmpy.fmi2

    from wcr.cosim import master, mission
    state = {"inside": 0.0, "cpu": 0.0, "calls": 0, "first": None, "last": None, "at_first": (0.0, 0.0, 0),
             "cpu_first": None, "cpu_last": None}
    original = fmpy.fmi2.FMU2Slave.instantiate

    def instantiate(self, *args, **kwargs):
        original(self, *args, **kwargs)
        for name in TIMED:
            function = getattr(self, name)

            def timed(*a, _f=function, _step=name == "fmi2DoStep"):
                t0, c0 = time.perf_counter(), time.thread_time()
                if _step and state["first"] is None:
                    state["first"], state["cpu_first"] = t0, c0
                    state["at_first"] = (state["inside"], state["cpu"], state["calls"])
                try:
                    return _f(*a)
                finally:
                    t1, c1 = time.perf_counter(), time.thread_time()
                    state["inside"] += t1 - t0
                    state["cpu"] += c1 - c0
                    state["calls"] += 1
                    if _step:
                        state["last"], state["cpu_last"] = t1, c1
            setattr(self, name, timed)

    fmpy.fmi2.FMU2Slave.instantiate = instantiate
    try:
        master.simulate(ssp, steps * step, step, algorithm, record=list(mission.RECORD))
    finally:
        fmpy.fmi2.FMU2Slave.instantiate = original
    wall = state["last"] - state["first"]
    inside = state["inside"] - state["at_first"][0]
    cpu = state["cpu_last"] - state["cpu_first"]
    cpu_inside = state["cpu"] - state["at_first"][1]
    calls = state["calls"] - state["at_first"][2]
    return wall / steps, inside / steps, cpu / steps, cpu_inside / steps, calls / steps


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--step", type=float, default=0.001)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--write-docs", action="store_true")
    args = parser.parse_args(argv)
    from wcr.cosim import mission
    ssp = mission.write()
    rows = []
    for algorithm in ("jacobi", "gauss-seidel"):
        best = min((measure(ssp, args.steps, args.step, algorithm) for _ in range(args.rounds)),
                   key=lambda r: r[2] - r[3])
        wall, fmu, cpu, cpu_fmu, calls = best
        rows.append(f"| {algorithm} | {1e6 * wall:.0f} | {1e6 * (wall - fmu):.0f} | {1e6 * cpu:.0f} | "
                    f"{1e6 * (cpu - cpu_fmu):.0f} | {calls:.0f} |")
    load = os.getloadavg()[0]
    table = "\n".join([
        f"Measured by `python benchmarks/master_step.py` ({args.steps} steps of {1000 * args.step:g} ms, best of "
        f"{args.rounds} rounds, {platform.machine()} with {os.cpu_count()} cores, load average {load:.1f}):",
        "",
        "| algorithm | wall per step [us] | the master's own, wall [us] | CPU per step [us] | the master's own, CPU [us] "
        "| FMU calls per step |",
        "|---|---|---|---|---|---|", *rows])
    print(table)
    if args.write_docs:
        text = DOC.read_text()
        start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
        DOC.write_text(text[:start] + "\n" + table + "\n" + text[end:])
    return 0


if __name__ == "__main__":
    sys.exit(main())
