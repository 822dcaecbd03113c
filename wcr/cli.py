"""The wcr command: build the FMU, run the paper's cases or an input file, print host settings."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _build(args):
    from .fmi.build import build_all
    build_all(Path(args.out))


def _paper(args):
    from .studies.reproduction import run_paper_cases
    run_paper_cases(Path(args.out), args.interval, args.variant == "paper", args.cases)


def _simulate(args):
    from fmpy.util import read_csv

    from .physics.cases import CASES
    from .fmi.runner import EarlyEnd, case_input, ensure_robot_fmu, simulate
    from .studies.reproduction import write_result_csv

    fmu = Path(args.fmu) if args.fmu else ensure_robot_fmu()
    start_values = dict(zip(args.start_values[::2], args.start_values[1::2])) if args.start_values else {}
    start_values = {k: (v.lower() == "true") if v.lower() in ("true", "false") else float(v)
                    for k, v in start_values.items()}
    if args.case:
        case = CASES[args.case]
        table = case_input(case)
        start_values.setdefault("psi_start", case.psi0)
        stop = args.stop_time or case.stop_time
    else:
        table = read_csv(args.input) if args.input else None
        stop = args.stop_time or 20.0
    try:
        result = simulate(fmu, stop, args.output_interval, input=table, start_values=start_values)
        code = 0
    except EarlyEnd as exc:
        result, code = exc.result, 2
        print(f"error: {exc}", file=sys.stderr)
    if args.output:
        write_result_csv(result, Path(args.output))
    last = {n: float(result[n][-1]) for n in ("time", "X", "Y", "psi")}
    print("  ".join(f"{k} = {v:.6g}" for k, v in last.items()))
    return code


def _sweep(args):
    import time as _time

    from .studies.sweep import figure, run_study, write_results
    t0 = _time.perf_counter()
    rows = run_study(args.study, args.samples, args.workers, args.scheduler, iterations=args.iterations)
    out = Path(args.out)
    csv_path = write_results(rows, out)
    png = figure(args.study, rows, out)
    failed = sum(1 for r in rows if str(r.get("outcome", "")).startswith("error"))
    print(f"{len(rows)} samples in {_time.perf_counter() - t0:.1f} s ({failed} errors): {csv_path}, {png}")
    return 1 if failed else 0


def _cosim(args):
    import numpy as np

    from .cosim.master import CosimError, simulate
    from .cosim.mission import RECORD
    record = args.record.split(",") if args.record else list(RECORD)
    try:
        result = simulate(Path(args.ssp), args.stop_time, args.step, args.algorithm, record)
        code = 0
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        if exc.result is None:
            return 2
        result, code = exc.result, 2
    if args.output:
        np.savetxt(args.output, np.column_stack([result[n] for n in result.dtype.names]), delimiter=",",
                   header=",".join(result.dtype.names), comments="")
    print(f"t = {result['time'][-1]:g} s; " + ", ".join(f"{n} = {result[n][-1]:.6g}" for n in result.dtype.names[1:4]))
    return code


def _host_env(args):
    from .fmi.host_env import shell_lines
    print(shell_lines())


def main(argv=None):
    parser = argparse.ArgumentParser(prog="wcr", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build the FMUs")
    p.add_argument("--out", default="build")
    p.set_defaults(run=_build)

    p = sub.add_parser("paper", help="the paper's cases through the FMU, with figures")
    p.add_argument("--out", default="results")
    p.add_argument("--interval", type=float, default=0.01)
    p.add_argument("--variant", choices=("consistent", "paper"), default="consistent")
    p.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3], choices=[1, 2, 3])
    p.set_defaults(run=_paper)

    p = sub.add_parser("simulate", help="run the robot FMU with fmpy; says why if it ends early")
    p.add_argument("--fmu", help="FMU file (default: build/WallClimbingRobot.fmu, built if missing)")
    p.add_argument("--case", type=int, choices=[1, 2, 3], help="one of the paper's cases")
    p.add_argument("--input", help="input CSV (time, u_r1..u_r4, F_a)")
    p.add_argument("--stop-time", type=float)
    p.add_argument("--output-interval", type=float, default=0.01)
    p.add_argument("--start-values", nargs="+", help="name value pairs")
    p.add_argument("--output", help="result CSV")
    p.set_defaults(run=_simulate)

    p = sub.add_parser("sweep", help="a parameter study on Dask (holding-envelope, monte-carlo)")
    p.add_argument("study", choices=["holding-envelope", "monte-carlo"])
    p.add_argument("--samples", type=int, default=40)
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://host:8786)")
    p.add_argument("--iterations", type=int, default=12, help="bisection steps per search")
    p.add_argument("--out", default="sweep")
    p.set_defaults(run=_sweep)

    p = sub.add_parser("cosim", help="run an SSP system of FMUs with the project's master")
    p.add_argument("ssp")
    p.add_argument("--stop-time", type=float, default=90.0)
    p.add_argument("--step", type=float, default=0.01)
    p.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="jacobi",
                   help="jacobi (default: as libcosim) or gauss-seidel (in the order of the SSD)")
    p.add_argument("--record", help="comma-separated component.variable names (default: the mission's)")
    p.add_argument("--output", help="result CSV")
    p.set_defaults(run=_cosim)

    p = sub.add_parser("host-env", help="environment a C/C++ FMI host needs for these FMUs")
    p.set_defaults(run=_host_env)

    args = parser.parse_args(argv)
    return args.run(args) or 0


if __name__ == "__main__":
    sys.exit(main())
