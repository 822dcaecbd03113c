"""What the FMI 2.0 guard (fmu_src/fmi2_guard.c) costs per call: the robot FMU as built against a
copy of it without the guard (pythonfmu's binary alone, as a build without a C compiler makes
it), in one process, in alternating rounds; and the memory of 20,000 fmi2GetFMUstate calls into
one state (H1), which the guard bounds.

    python benchmarks/guard.py [--rounds 5] [--write-docs]

Prints per-call times (the fastest round of each) and their ratios; exits 1 if a ratio exceeds
its target. With --write-docs the lines go into docs/reliability.md (between markers).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from fmu_helpers import OpenSlave, unguarded_copy  # noqa: E402
from wcr.fmi.runner import ensure_robot_fmu  # noqa: E402

CLIMB = {"u_r1": 0.5, "u_r2": 0.5, "u_r3": 0.5, "u_r4": 0.5}
OUTPUTS = ("X", "Y", "psi", "v_x", "F_N1", "F_N2", "F_N3", "F_N4")
TARGETS = {"getReal": 1.10, "setReal+doStep": 1.10}   # guarded / unguarded (the latter includes
# the slave's check of an input at the setter, which it makes only through the guard)


def per_call(s, calls=20_000, steps=1_000):
    vrs = [s.vr[n] for n in OUTPUTS]
    t = time.perf_counter()
    for _ in range(calls):
        s.fmu.getReal(vrs)
    get = (time.perf_counter() - t) / calls
    u = s.vr["u_r1"]
    t = time.perf_counter()
    for k in range(steps):
        s.fmu.setReal([u], [0.5 + 1e-3 * (k % 2)])      # an input change: a solver restart
        s.fmu.doStep(s.time, 0.01)
        s.time += 0.01
    return {"getReal": get, "setReal+doStep": (time.perf_counter() - t) / steps}


def state_reuse_growth(s, calls=20_000):
    from ctypes import byref
    from fmpy.fmi2 import fmi2FMUstate

    def rss():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096 / 2 ** 20
    state = fmi2FMUstate()
    s.fmu.fmi2GetFMUstate(s.fmu.component, byref(state))
    before = rss()
    for _ in range(calls):
        s.fmu.fmi2GetFMUstate(s.fmu.component, byref(state))
    growth = rss() - before
    s.fmu.fmi2FreeFMUstate(s.fmu.component, byref(state))
    return growth


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--write-docs", action="store_true", help="write the results into docs/reliability.md")
    args = parser.parse_args(argv)
    guarded = ensure_robot_fmu()
    with tempfile.TemporaryDirectory(prefix="wcr_guard_bench_") as tmp:
        plain = unguarded_copy(guarded, Path(tmp) / guarded.name)
        slaves = {"guarded": OpenSlave(guarded, start_values=CLIMB, instance_name="guarded"),
                  "pythonfmu alone": OpenSlave(plain, start_values=CLIMB, instance_name="plain")}
        best = {name: {} for name in slaves}
        for _ in range(args.rounds):
            for name, s in slaves.items():
                for call, seconds in per_call(s).items():
                    best[name][call] = min(best[name].get(call, seconds), seconds)
        growth = {name: state_reuse_growth(s) for name, s in slaves.items()}
        for s in slaves.values():
            s.close()
    failed = False
    lines = ["| call | guarded | pythonfmu alone | ratio | target |", "|---|---|---|---|---|"]
    for call, limit in TARGETS.items():
        g, p = best["guarded"][call], best["pythonfmu alone"][call]
        ratio = g / p
        failed |= ratio > limit
        lines.append(f"| {call} | {g * 1e6:.2f} us | {p * 1e6:.2f} us | {ratio:.3f} | <= {limit} "
                     f"{'(met)' if ratio <= limit else '(MISSED)'} |")
    lines.append(f"| RSS growth, 20,000 fmi2GetFMUstate into one state | {growth['guarded']:.1f} MB | "
                 f"{growth['pythonfmu alone']:.1f} MB | | |")
    with open("/proc/loadavg") as f:
        load = f.read().split()[0]
    text = "\n".join(lines) + f"\n\n(`benchmarks/guard.py`, fastest of {args.rounds} rounds, load {load})\n"
    print(text)
    if args.write_docs:
        path = ROOT / "docs" / "reliability.md"
        content = path.read_text()
        begin, end = "<!-- guard-benchmark:begin -->", "<!-- guard-benchmark:end -->"
        i, j = content.index(begin) + len(begin), content.index(end)
        path.write_text(content[:i] + "\n" + text + content[j:])
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
