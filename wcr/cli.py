"""The wcr command: build the FMUs, run the paper's cases or an input file through the robot FMU,
run the closed-loop mission or another SSP system, parameter studies, host settings."""
from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

from ._version import __version__


class UsageError(Exception):
    """A request the command refuses; main prints it as one line and exits 2."""


#: optional feature -> (module it needs, what it is called, the extra that brings it)
EXTRAS = {"sweep": ("dask.distributed", "Dask", "sweep"),
          "libcosim": ("libcosimpy", "OSP libcosim (libcosimpy)", "cosim")}


def require_extra(feature: str, who: str) -> None:
    """Refuse with the pip command to run if ``feature``'s optional dependency is missing."""
    module, name, extra = EXTRAS[feature]
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):     # a parent package is missing, or blocked
        found = False
    if not found:
        raise UsageError(f"{who} needs {name}: pip install 'wcr[{extra}]'")


def _existing(path: str, what: str) -> Path:
    if not Path(path).is_file():
        raise UsageError(f"{path}: no such {what}")
    return Path(path)


def _build(args):
    from .cosim import mission
    from .fmi.build import build_all
    from .fmi.runner import compile_notice
    out = Path(args.out)
    notice = compile_notice(out / "WallClimbingRobot.fmu")    # names the code, not the file
    if notice:
        print(notice, flush=True)
    build_all(out)
    print(f"wrote {mission.write(build_dir=out)} (the closed-loop mission as SSP 1.0)")
    print(f"wrote {mission.write(build_dir=out, sweep=True)} (the inspection sweep as SSP 1.0)")


def _paper(args):
    from .studies.reproduction import run_paper_cases
    run_paper_cases(Path(args.out), args.interval, args.variant == "paper", args.cases)
    print(f"figures and CSVs in {Path(args.out).resolve()}")


def _start_values(pairs) -> dict:
    if not pairs:
        return {}
    if len(pairs) % 2:
        raise UsageError(f"--start-values takes name value pairs; {pairs[-1]!r} has no value")
    values = {}
    for name, text in zip(pairs[::2], pairs[1::2]):
        if text.lower() in ("true", "false"):
            values[name] = text.lower() == "true"
            continue
        try:
            values[name] = float(text)
        except ValueError:
            raise UsageError(f"--start-values {name} {text}: not a number, true or false") from None
    return values


def _input_table(path):
    """The fmpy input table in the CSV file ``path``, or a one-line UsageError."""
    from fmpy.util import read_csv
    file = _existing(path, "input file")
    try:
        table = read_csv(str(file))
    except Exception as exc:
        raise UsageError(f"{path}: not an input table (a CSV with a time column and a column per "
                         f"input): {exc}") from None
    if table.dtype.names is None or "time" not in table.dtype.names:
        raise UsageError(f"{path}: not an input table (it has no time column)")
    return table


def _simulate(args):
    import dataclasses

    from .physics.cases import CASES
    from .physics.parameters import INPUT_NAMES
    from .fmi.runner import (EarlyEnd, case_input, compile_notice, ensure_robot_fmu, not_holding,
                             simulate_fmu)
    from .studies.reproduction import write_result_csv

    start_values = _start_values(args.start_values)
    if args.case:
        case = CASES[args.case]
        if args.F_a is not None:
            case = dataclasses.replace(case, F_a=args.F_a)
        table, source = case_input(case), f"case {args.case}'s input table"
        start_values.setdefault("psi_start", case.psi0)
        stop = case.stop_time if args.stop_time is None else args.stop_time
    else:
        table = _input_table(args.input) if args.input else None
        source = f"the input file {args.input}"
        if table is not None and args.F_a is not None:
            if "F_a" not in table.dtype.names:
                raise UsageError(f"--F-a: {args.input} has no F_a column to replace")
            table["F_a"] = args.F_a
        elif args.F_a is not None:
            start_values["F_a"] = args.F_a
        stop = 20.0 if args.stop_time is None else args.stop_time
    for name in start_values:
        if name in INPUT_NAMES and table is not None and name in table.dtype.names:
            hint = "use --F-a VALUE to set F_a in the table" if name == "F_a" else \
                "edit the input table (--input FILE)"
            raise UsageError(f"--start-values {name}: {name} is an input, and {source} sets it "
                             f"(the start value would be replaced at t = 0); {hint}")
    fmu = _existing(args.fmu, "FMU") if args.fmu else ensure_robot_fmu()
    notice = compile_notice(fmu)
    if notice:
        print(notice, file=sys.stderr, flush=True)
    try:
        result = simulate_fmu(fmu, stop, args.output_interval, input=table, start_values=start_values)
        code = 0
    except ValueError as exc:             # a request fmpy cannot do as asked (runner.check_request)
        raise UsageError(str(exc)) from None
    except EarlyEnd as exc:
        result, code = exc.result, 2
        print(f"error: {exc}", file=sys.stderr)
        if result is None or not len(result):   # refused before the first communication point
            return code
    warning = not_holding(result)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    if args.output:
        write_result_csv(result, Path(args.output))
    last = {n: float(result[n][-1]) for n in ("time", "X", "Y", "psi")}
    print("  ".join(f"{k} = {v:.6g}" for k, v in last.items()))
    return code


def _sweep(args):
    import time as _time

    require_extra("sweep", "wcr sweep")
    from .fmi.runner import ensure_robot_fmu
    from .studies.sweep import figure, nominal_row, run_study, write_results
    t0 = _time.perf_counter()
    fmu = ensure_robot_fmu()
    try:
        rows = run_study(args.study, args.samples, args.workers, args.scheduler, fmu=fmu,
                         iterations=args.iterations, batch=args.batch)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    csv_path = write_results(rows, out)
    png = figure(args.study, rows, out, nominal=nominal_row(args.study, fmu))
    failed = sum(1 for r in rows if str(r.get("outcome", "")).startswith("error"))
    print(f"{len(rows)} samples in {_time.perf_counter() - t0:.1f} s ({failed} errors): {csv_path}, {png}")
    return 1 if failed else 0


def _default_mission() -> str:
    from .cosim import mission
    return str(mission.default_path())


def _mission_paths() -> dict:
    """The project's missions' default SSP paths (resolved) -> whether it is the sweep."""
    from .cosim import mission
    return {mission.default_path(sweep).resolve(): sweep for sweep in (False, True)}


def _cosim_parameters(args, plan) -> dict:
    """--set and --waypoints as master.simulate's ``parameters`` ('component.variable' -> text)."""
    parameters = {}
    for item in args.set or []:
        name, sep, value = item.partition("=")
        if not sep or "." not in name.strip(".") or not name.strip():
            raise UsageError(f"--set {item}: expected COMPONENT.VARIABLE=VALUE, e.g. robot.m=2.0")
        parameters[name.strip()] = value
    if args.waypoints is not None:
        from .control.controllers import parse_waypoints
        try:
            parse_waypoints(args.waypoints)
        except ValueError as exc:
            raise UsageError(f"--waypoints: {exc}") from None
        guides = [c.name for c in plan.system.components
                  if (v := plan.model(c.name).variables.get("waypoints")) is not None
                  and v.causality == "parameter" and v.type == "String"]
        if not guides:
            raise UsageError("--waypoints: no component of the system has a String parameter 'waypoints' "
                             "(set a guide's own parameters with --set COMPONENT.VARIABLE=VALUE)")
        for name in guides:
            parameters[f"{name}.waypoints"] = args.waypoints
    return parameters


def _judge(result, ssp, parameters, plan) -> list:
    """The mission's checks over a run: wcr.cosim.mission.judge where it exists, else (until it is
    merged) an adapter with its signature over mission.measure and mission.check, which read the
    signals of mission.RECORD and the waypoints bound to the component that has them."""
    from .cosim import mission
    judge = getattr(mission, "judge", None)
    if judge is not None:
        return judge(result, ssp, parameters)
    missing = [s for s in mission.RECORD if s not in result.dtype.names]
    if missing:
        raise UsageError(f"--check: the run has no {missing[0]!r}, which the mission's checks read")
    bound = plan.parameters
    waypoints = next((values["waypoints"] for values in bound.values() if "waypoints" in values), mission.WAYPOINTS)
    robot = next((values for values in bound.values() if "X_start" in values or "Y_start" in values), {})
    numbers = mission.measure(result, waypoints, (float(robot.get("X_start", 0.0)), float(robot.get("Y_start", 0.0))))
    return mission.check(numbers, waypoints)


def _cosim(args):
    import math

    from .cosim.master import CosimError, load, signals, simulate
    from .cosim.mission import RECORD
    if args.ssp is None:                  # the mission: written (and its FMUs built) on demand
        from .cosim import mission
        ssp = mission.write()
    elif not Path(args.ssp).is_file() and Path(args.ssp).resolve() in _mission_paths():
        from .cosim import mission    # one of the project's missions: written on demand
        ssp = mission.write(sweep=_mission_paths()[Path(args.ssp).resolve()])
    else:
        ssp = _existing(args.ssp, "SSP file")
    if args.master == "fmpy" and args.algorithm != "jacobi":
        raise UsageError("--master fmpy: fmpy's simulate_ssp has one algorithm, Jacobi (each component gets the "
                         f"outputs of the step before); --algorithm {args.algorithm} needs --master wcr")
    if not (math.isfinite(args.step) and args.step > 0):
        raise UsageError(f"--step {args.step:g}: the communication step must be finite and positive")
    result, code = None, 0
    try:
        plan = load(ssp)
        parameters = _cosim_parameters(args, plan)
        if parameters:
            plan = load(ssp, parameters)
        system = plan.system
        stop = args.stop_time if args.stop_time is not None else (system.stop_time or 90.0)
        start = system.start_time or 0.0
        if not (math.isfinite(stop) and stop > start):
            raise UsageError(f"stop time {stop:g} s: it must be finite and after the start time ({start:g} s)")
        if args.record:
            record = args.record.split(",")
        else:                             # every input and output, the mission's signals first
            every = signals(plan)
            record = [s for s in RECORD if s in every] if set(RECORD) <= set(every) else []
            record += [s for s in every if s not in record]
        if args.master == "fmpy":
            from .cosim import fmpy_ssp
            try:
                result = fmpy_ssp.simulate(ssp, stop, args.step, record if args.record else None, start, parameters)
                if not args.record:       # fmpy records the connectors: in the order of ``record``
                    names = result.dtype.names[1:]
                    result = result[["time", *[n for n in record if n in names],
                                     *[n for n in names if n not in record]]]
                caveat = fmpy_ssp.initial_exchange_caveat(ssp, result, args.step, start, parameters)
                if caveat:
                    print(f"warning: {caveat}", file=sys.stderr)
            except CosimError:
                raise
            except Exception as exc:          # fmpy names no component: say what it said
                text = " ".join(str(exc).split()) or type(exc).__name__
                print(f"error: fmpy's simulate_ssp stopped: {text}", file=sys.stderr)
                return 2
        else:
            result = simulate(ssp, stop, args.step, args.algorithm, record, start, parameters,
                              stop_on_stall=True)
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        if exc.result is None or not len(exc.result):
            return 2
        result, code = exc.result, 2
    except KeyboardInterrupt as exc:      # keep the rows finished so far, then end as main() ends
        partial = getattr(exc, "result", None)
        if args.output and partial is not None and len(partial):
            _write_result(partial, args.output)
        raise
    if args.output:
        _write_result(result, args.output)
    names = result.dtype.names
    print(f"t = {result['time'][-1]:g} s; " + ", ".join(f"{n} = {result[n][-1]:.6g}" for n in names[1:4]))
    if args.check and code == 0:
        problems = _judge(result, ssp, parameters, plan)
        for problem in problems:
            print(f"miss: {problem}", file=sys.stderr)
        if problems:
            return 1
    return code


def _write_result(result, path):
    import numpy as np
    np.savetxt(path, np.column_stack([result[n] for n in result.dtype.names]), delimiter=",",
               header=",".join(result.dtype.names), comments="")


def _host_env(args):
    from .fmi.host_env import shell_lines
    print(shell_lines())


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in its help, unless the help states it already."""

    def _get_help_string(self, action):
        if action.default is None or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    from .fmi.build import BUILD_DIR

    fmt = _HelpFormatter
    parser = argparse.ArgumentParser(prog="wcr", description=__doc__, formatter_class=fmt)
    parser.add_argument("--version", action="version", version=f"wcr {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", formatter_class=fmt,
                       help="build the four FMUs and the two missions' SSPs",
                       description="Build WallClimbingRobot.fmu, MotionController.fmu, WaypointGuide.fmu "
                                   "and AdhesionController.fmu into a folder, and the missions' closed_loop.ssp "
                                   "and inspection_sweep.ssp (into examples/ of a source tree, else the "
                                   "same folder).")
    p.add_argument("--out", default=str(BUILD_DIR),
                   help=f"destination folder (default: {BUILD_DIR}: build/ of a source tree, else a "
                        "per-user folder; wcr simulate and wcr cosim look there)")
    p.set_defaults(run=_build)

    p = sub.add_parser("paper", formatter_class=fmt, help="the paper's cases through the FMU, with figures",
                       description="Run the paper's Cases 1-3 through the robot FMU with fmpy; write "
                                   "OUT/caseN.csv and OUT/caseN.png and print a summary.")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--interval", type=float, default=0.01, help="communication step, s")
    p.add_argument("--variant", choices=("consistent", "paper"), default="consistent",
                   help="'paper' uses the printed signs, which diverge")
    p.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3], choices=[1, 2, 3],
                   help="which cases")
    p.set_defaults(run=_paper)

    p = sub.add_parser("simulate", formatter_class=fmt,
                       help="run the robot FMU with fmpy; says why if it ends early",
                       description="Run the robot FMU with fmpy over a paper case, an input file or "
                                   "constant inputs; say why if it ends early (exit 2) and warn if "
                                   "the robot is not held by the wall.")
    p.add_argument("--fmu", help="FMU file (default: WallClimbingRobot.fmu in wcr build's default "
                                 "folder, built if missing or stale)")
    p.add_argument("--case", type=int, choices=[1, 2, 3],
                   help="one of the paper's cases (its input table; default: none)")
    p.add_argument("--input", help="input CSV: time [s], u_r1..u_r4 [N m], F_a [N], and optionally the "
                                   "external force F_dX, F_dY [N, world frame] (default: none: the "
                                   "inputs' start values, all torques and the external force 0)")
    p.add_argument("--F-a", dest="F_a", type=float,
                   help="adhesion force F_a, N, for the whole run: replaces the F_a of the case's or "
                        "the input file's table (default: the table's; 51.5 N without one)")
    p.add_argument("--stop-time", type=float, help="stop time, s (default: the case's, else 20 s)")
    p.add_argument("--output-interval", type=float, default=0.01, help="communication step, s")
    p.add_argument("--start-values", nargs="+", metavar="NAME VALUE",
                   help="parameters (SI units, as in the README's table) as name value pairs, "
                        "e.g. m 2.0 paper_signs true (default: none: the README table's start values)")
    p.add_argument("--output", help="result CSV (default: none)")
    p.set_defaults(run=_simulate)

    p = sub.add_parser("sweep", formatter_class=fmt,
                       help="a parameter study on Dask (holding-envelope, monte-carlo, lift-off)")
    p.add_argument("study", choices=["holding-envelope", "monte-carlo", "lift-off"])
    p.add_argument("--samples", type=int, default=40, help="samples of the study (grid points or draws)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786 (default: a "
                        "LocalCluster)")
    p.add_argument("--iterations", type=int, default=12, help="bisection steps per search")
    p.add_argument("--batch", type=int, help="samples per Dask task (default: about 0.5 s of work, at "
                                             "least 4 tasks per worker)")
    p.add_argument("--out", default="sweep", help="output folder (CSV and figure)")
    p.set_defaults(run=_sweep)

    p = sub.add_parser("cosim", formatter_class=fmt,
                       help="run an SSP system of FMUs with the project's master (or fmpy's)",
                       description="Run an SSP system of FMUs with the project's fmpy-driven master "
                                   "(default: the closed-loop mission, built first where missing or stale).")
    p.add_argument("ssp", nargs="?",
                   help="SSP file (default: the mission, %s; it and the inspection sweep's "
                        "inspection_sweep.ssp beside it are written when missing)" % _default_mission())
    p.add_argument("--stop-time", type=float,
                   help="stop time, s (default: the SSD's DefaultExperiment stopTime, else 90 s)")
    p.add_argument("--step", type=float, default=0.01, help="communication step, s")
    p.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="jacobi",
                   help="jacobi (as libcosim) or gauss-seidel (in the order of the SSD)")
    p.add_argument("--master", choices=["wcr", "fmpy"], default="wcr",
                   help="wcr: the project's master; fmpy: fmpy's own simulate_ssp (Jacobi only) with the "
                        "system's parameters and the workarounds of wcr.stack_defects (docs/cosimulation.md); "
                        "it refuses in one line what fmpy's runner cannot do, and its result has no row at the "
                        "start time")
    p.add_argument("--set", action="append", metavar="COMPONENT.VARIABLE=VALUE",
                   help="a parameter (or input start value) of a component, in the variable's unit, taking "
                        "precedence over the SSD's bindings; repeatable; nothing is written into the SSP "
                        "(default: none)")
    p.add_argument("--waypoints", metavar="'X,Y,hold; ...'",
                   help="the mission's waypoints (m, m, s): set as the 'waypoints' parameter of the "
                        "component(s) that have one (default: the SSP's)")
    p.add_argument("--check", action="store_true",
                   help="judge the run by the mission's checks (path, holds, end, torques, normal forces, "
                        "thrust) and exit 1 on a miss")
    p.add_argument("--record", help="comma-separated component.variable names (default: every Real, Integer "
                                    "and Boolean input and output of every component, the mission's signals first)")
    p.add_argument("--output", help="result CSV (default: none)")
    p.set_defaults(run=_cosim)

    p = sub.add_parser("host-env", formatter_class=fmt,
                       help="environment a C/C++ FMI host needs for these FMUs")
    p.set_defaults(run=_host_env)

    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args) or 0
    except UsageError as exc:
        print(f"wcr {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
