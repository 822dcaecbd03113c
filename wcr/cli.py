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
          "libcosim": ("libcosimpy", "OSP libcosim (libcosimpy)", "cosim"),
          "fmi3": ("pythonfmu3", "pythonfmu3", "fmi3")}


def require_extra(feature: str, who: str) -> None:
    """Refuse with the pip command to run if ``feature``'s optional dependency is missing."""
    module, name, extra = EXTRAS[feature]
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):     # a parent package is missing, or blocked
        found = False
    if not found:
        raise UsageError(f"{who} needs {name}: pip install 'wcr[{extra}]'")


def number(text: str) -> float:
    """A number as the user wrote it (wcr.control.controllers.number: ASCII digits, no '1_0',
    no digits of other scripts); the type of every numeric option."""
    from .control.controllers import number as strict
    return strict(text)


def _existing(path: str, what: str) -> Path:
    if not Path(path).is_file():
        raise UsageError(f"{path}: no such {what}" if not Path(path).exists() else f"{path}: not a file")
    return Path(path)


def _nearest_existing(path) -> Path:
    """``path`` itself or its nearest parent that exists (a name too long to look up counts as
    missing)."""
    existing = Path(path)
    while existing != existing.parent:
        try:
            if existing.exists():
                break
        except OSError:               # a name too long to look up
            pass
        existing = existing.parent
    return existing


def _cannot_make_in(folder: Path) -> str | None:
    """Why nothing can be made in the existing ``folder`` (tried: root passes os.access where the
    file system refuses, /proc, /sys), or None."""
    import os
    import tempfile
    try:
        os.rmdir(tempfile.mkdtemp(dir=folder, prefix=".wcr-probe-"))
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def _writable_folder(path) -> None:
    """UsageError unless ``path`` is a folder that exists or can be made (its nearest existing
    parent is a folder this user can write): checked before a run, so no result is lost."""
    import os
    path = Path(path)
    existing = _nearest_existing(path)
    if not existing.is_dir():
        raise UsageError(f"{path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UsageError(f"{path}: {existing} is a folder this user cannot write to")


def _output_folder(path: str, option: str = "--out") -> Path:
    """The output folder ``path`` of ``option``, checked before the run (it is made when written):
    a name the file system takes, not a file, below a folder in which a folder can be made
    (tried: /proc passes os.access for root, and refuses)."""
    out = Path(path)
    problem = _name_problem(out / "x")
    if problem:
        raise UsageError(f"{option} {path}: cannot be made ({problem})")
    try:
        if out.exists() and not out.is_dir():
            raise UsageError(f"{path}: a file, not a folder")
        _writable_folder(path)
    except UsageError as exc:
        raise UsageError(f"{option} {exc}") from None
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot be made ({exc.strerror or exc})") from None
    problem = _cannot_make_in(_nearest_existing(out))
    if problem:
        raise UsageError(f"{option} {path}: cannot be made ({problem})")
    return out


def _name_problem(path: Path) -> str | None:
    """Why the file system cannot hold a file at ``path`` (a name or path too long for it), or
    None: asked of its nearest existing folder before a run, so a result is never lost at the end
    to "File name too long"."""
    import os
    existing = _nearest_existing(path.absolute().parent)
    try:
        longest = os.pathconf(existing, "PC_NAME_MAX")
        whole = os.pathconf(existing, "PC_PATH_MAX")
    except (OSError, ValueError):
        longest, whole = 255, 4096
    for part in path.parts:
        if len(os.fsencode(part)) > longest:
            return f"a name of {len(os.fsencode(part))} bytes (the file system takes {longest} at most)"
    if len(os.fsencode(str(path.absolute()))) >= whole:
        return f"a path of {len(os.fsencode(str(path.absolute())))} bytes (the file system takes {whole - 1} at most)"
    return None


def _same_file(a: Path, b) -> bool:
    try:
        return Path(b).exists() and a.exists() and a.samefile(b)
    except OSError:
        return False


def _output_file(path: str | None, option: str = "--output", inputs: dict | None = None) -> Path | None:
    """The output file ``path`` of ``option``, checked before the run: not a folder, not one of
    the run's own ``inputs`` ({what: path}: the SSP, the FMU, the input table, which the result
    would replace), a name the file system takes, in a folder that exists or can be made and in
    which a file can be made (tried: root may write where os.access says it can but the file
    system refuses, /sys)."""
    if path is None:
        return None
    out = Path(path)
    problem = _name_problem(out)
    if problem:
        raise UsageError(f"{option} {path}: cannot be written ({problem})")
    try:
        folder = out.is_dir()
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot be written ({exc.strerror or exc})") from None
    if folder:
        raise UsageError(f"{option} {path}: a folder, not a file (name the CSV file to write)")
    for what, given in (inputs or {}).items():
        if given is not None and _same_file(out, given):
            raise UsageError(f"{option} {path}: it is {what} of this run, which the result would replace "
                             "(name another file)")
    try:
        _writable_folder(out.parent)
    except UsageError as exc:
        raise UsageError(f"{option} {path}: {str(exc).split(': ', 1)[1]}") from None
    problem = _cannot_make_in(_nearest_existing(out.parent))
    if problem:
        raise UsageError(f"{option} {path}: cannot be written ({problem})")
    return out


def _write_csv(path: Path, write, option: str = "--output") -> None:
    """Call write(file) for a new file beside ``path`` (its folder made first), then rename it to
    ``path``: a write that fails (a full disk, /dev/full) is a UsageError of one line, one that is
    interrupted (Ctrl-C) a KeyboardInterrupt that says so; either way ``path`` is as it was (no
    truncated file that looks complete) and the new file is removed. The file gets the
    permissions a new file of the user gets (the umask)."""
    import os
    import tempfile
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, part = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:40]}.", suffix=".part")
        os.close(fd)
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot be written ({exc.strerror or exc})") from None
    try:
        write(Path(part))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(part, 0o666 & ~umask)
        os.replace(part, path)
    except OSError as exc:
        _remove(part)
        raise UsageError(f"{option} {path}: cannot be written ({exc.strerror or exc})") from None
    except KeyboardInterrupt:
        _remove(part)
        raise KeyboardInterrupt(f"while {path} was written: it was left as it was") from None
    except BaseException:
        _remove(part)
        raise


def _remove(path) -> None:
    import os
    try:
        os.unlink(path)
    except OSError:
        pass


def _fmu_file(path: str, name: str = "WallClimbingRobot.fmu") -> Path:
    """``path`` as an FMU to run: a file, or a folder holding ``name`` (as ``wcr build --out``
    writes); UsageError unless it is an FMU (a zip archive with a modelDescription.xml)."""
    import zipfile
    fmu = Path(path)
    if fmu.is_dir():
        if not (fmu / name).is_file():
            raise UsageError(f"{path}: a folder without {name} (wcr build --out {path} writes it)")
        fmu = fmu / name
    fmu = _existing(str(fmu), "FMU")
    try:
        with zipfile.ZipFile(fmu) as z:
            if "modelDescription.xml" not in z.namelist():
                raise UsageError(f"{fmu}: not an FMU (a zip archive without modelDescription.xml)")
    except (zipfile.BadZipFile, OSError):
        raise UsageError(f"{fmu}: not an FMU (an FMU is a zip archive with a modelDescription.xml)") from None
    from .fmi.runner import check_fmu, unpack
    try:                 # before fmpy reads or loads any of it: XML, version, its own binary
        check_fmu(fmu)
        # what it needs to run here, under caps on sizes and compression ratios (wcr.fmi.archive)
        unpack(fmu)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return fmu


#: The robot's outputs that wcr simulate reads after a run (the pose it prints, the friction use
#: its not-holding warning reads).
ROBOT_OUTPUTS = ("X", "Y", "psi", "S_f1", "S_f2", "S_f3", "S_f4")


def _check_robot(md, fmu) -> None:
    """UsageError unless the FMU ``md`` describes has the robot's outputs ROBOT_OUTPUTS: another FMU
    ran to its end and then failed with "no field of name S_f1"."""
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    missing = [n for n in ROBOT_OUTPUTS if n not in outputs]
    if missing:
        raise UsageError(f"{fmu}: not a robot FMU: it has no output {', '.join(missing)} (wcr simulate runs "
                         f"WallClimbingRobot.fmu; run other FMUs in an SSP with wcr cosim)")


def _say_running(command: str, path: Path) -> None:
    """Say which file runs (a user may have several builds), on stderr."""
    print(f"wcr {command}: running {Path(path).resolve()}", file=sys.stderr, flush=True)


def _build_fmi3(out: Path) -> None:
    """`wcr build --fmi 3`: the robot as an FMI 3.0 FMU (co-simulation and model exchange) and
    the waypoint guide as one (co-simulation, its waypoints also as a Float64 array)."""
    import time
    require_extra("fmi3", "wcr build --fmi 3")
    from .fmi.build import FMI3_SPECS, build_fmi3
    kinds = {"WallClimbingRobot": "FMI 3.0 co-simulation and model exchange",
             "WaypointGuide": "FMI 3.0 co-simulation, waypoints also as the Float64 array waypoint_table"}
    for spec in FMI3_SPECS:
        t0 = time.perf_counter()
        fmu = build_fmi3(out, spec=spec)
        print(f"built {fmu} ({fmu.stat().st_size / 1024:.0f} KiB, {time.perf_counter() - t0:.1f} s; "
              f"{kinds[spec.model_name]})", flush=True)


def _build(args):
    from .cosim import mission
    from .fmi.build import build_all
    from .fmi.runner import build_notice
    out = _output_folder(args.out)
    if getattr(args, "fmi", "2") == "3":
        _build_fmi3(out)
        return
    notice = build_notice()
    if notice:
        print(notice, flush=True)
    build_all(out)
    print(f"wrote {mission.write(build_dir=out)} (the closed-loop mission as SSP 1.0)")
    print(f"wrote {mission.write(build_dir=out, sweep=True)} (the inspection sweep as SSP 1.0)")


def _paper(args):
    from .studies.reproduction import run_paper_cases
    out = _output_folder(args.out)
    if not args.interval > 0 or args.interval != args.interval or args.interval == float("inf"):
        raise UsageError(f"--interval {args.interval:g}: the communication step must be finite and positive")
    from .fmi.variables import ROBOT_VARIABLES
    from .physics.cases import CASES
    for n in args.cases:
        try:
            _check_rows(ROBOT_VARIABLES, CASES[n].stop_time, args.interval, "--interval")
        except UsageError as exc:
            raise UsageError(f"case {n}: {str(exc).replace('--stop-time ', 'its stop time ')}") from None
    csv = getattr(args, "csv", True)      # examples/paper_cases.py --figures-only: the PNGs alone
    run_paper_cases(out, args.interval, args.variant == "paper", args.cases, write_csv=csv)
    print(f"figures and CSVs in {out.resolve()}" if csv else f"figures in {out.resolve()}")


def _start_values(pairs) -> dict:
    if not pairs:
        return {}
    if len(pairs) % 2:
        raise UsageError(f"--start-values takes name value pairs; {pairs[-1]!r} has no value")
    values = {}
    for name, text in zip(pairs[::2], pairs[1::2]):
        if name in values:
            raise UsageError(f"--start-values {name} given twice: give it once")
        if text.lower() in ("true", "false"):
            values[name] = text.lower() == "true"
            continue
        try:
            values[name] = number(text)
        except ValueError:
            raise UsageError(f"--start-values {name} {text}: not a number, true or false") from None
    return values


def _check_start_types(md, start_values: dict) -> None:
    """UsageError where a --start-values value is not of its variable's type
    (runner.start_value_type_problem: a number for a Boolean, true/false for a Real, 2.7 for an
    Integer)."""
    from .fmi.runner import start_value_type_problem
    for name, value in start_values.items():
        problem = start_value_type_problem(md, name, value)
        if problem:
            given = str(value).lower() if isinstance(value, bool) else f"{value:g}"
            raise UsageError(f"--start-values {name} {given}: {problem}")


def _check_rows(variables, stop: float, interval: float, option: str = "--output-interval") -> None:
    """UsageError where a run of the FMU with these ``variables`` (its model variables; fmpy
    records every output) would record more values than it can hold (rows times columns, at
    most wcr.cosim.master.MAX_VALUES): fmpy allocated for minutes, or forever, for --stop-time
    1e308 or an output interval of 1e-300 s instead of saying so."""
    from .cosim.master import MAX_VALUES
    columns = 1 + sum(1 for v in variables if v.causality == "output")
    rows = stop / interval + 1
    if not rows * columns <= MAX_VALUES:
        shown = f"{rows:.3g}" if rows != float("inf") else "more than 1e+308"
        raise UsageError(f"--stop-time {stop:g} s at {option} {interval:g} s: {shown} rows of "
                         f"{columns} values, more than a result holds ({MAX_VALUES}; a longer "
                         f"{option} or a shorter run)")


def _input_table(path, fmu):
    """The input table in the CSV file ``path`` for ``fmu``, checked, or a one-line UsageError."""
    from .fmi.runner import read_input_table, unpack
    file = _existing(path, "input file")
    try:          # one open file, checked (a regular file, its size) and read: read_input_table
        return read_input_table(file, unpack(fmu)[1])
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _simulate(args):
    import dataclasses

    from .physics.cases import CASES
    from .physics.parameters import INPUT_NAMES
    from .fmi.runner import (ROBOT_FMU, EarlyEnd, case_input, check_request, compile_notice, ensure_robot_fmu,
                             not_holding, simulate_fmu, start_value_range_problem, unpack)
    from .studies.reproduction import write_result_csv

    if args.case and args.input:
        raise UsageError(f"--case {args.case} and --input {args.input}: a run takes one input table, "
                         "the case's or the file's (give one of them)")
    start_values = _start_values(args.start_values)
    fmu = _fmu_file(args.fmu) if args.fmu else None
    if args.input:
        _existing(args.input, "input file")
    output = _output_file(args.output, inputs={"the FMU": fmu or ROBOT_FMU, "the input table": args.input})
    if fmu is None:
        fmu = ensure_robot_fmu()
    if args.case:
        case = CASES[args.case]
        if args.F_a is not None:
            case = dataclasses.replace(case, F_a=args.F_a)
        table, source = case_input(case), f"case {args.case}'s input table"
        start_values.setdefault("psi_start", case.psi0)
        stop = case.stop_time if args.stop_time is None else args.stop_time
    else:
        table = _input_table(args.input, fmu) if args.input else None
        source = f"the input file {args.input}"
        if table is not None and args.F_a is not None and "F_a" in table.dtype.names:
            table["F_a"] = args.F_a
        elif args.F_a is not None:        # held from the start, as for a table without F_a
            start_values["F_a"] = args.F_a
        stop = 20.0 if args.stop_time is None else args.stop_time
    for name in start_values:
        if name in INPUT_NAMES and table is not None and name in table.dtype.names:
            hint = "use --F-a VALUE to set F_a in the table" if name == "F_a" else \
                "edit the input table (--input FILE)"
            raise UsageError(f"--start-values {name}: {name} is an input, and {source} sets it "
                             f"(the start value would be replaced at t = 0); {hint}")
    try:
        md = unpack(fmu)[1]
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.F_a is not None:              # in the option's words, before the run
        problem = start_value_range_problem(md, "F_a", args.F_a)
        if problem:
            raise UsageError(f"--F-a {args.F_a:g}: {problem}")
    _check_start_types(md, start_values)  # in the option's words, before check_request's
    try:
        check_request(md, stop, args.output_interval, start_values)
    except ValueError as exc:             # a request fmpy cannot do as asked
        raise UsageError(str(exc)) from None
    _check_robot(md, fmu)
    _check_rows(md.modelVariables, stop, args.output_interval)
    _say_running("simulate", fmu)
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
        if result is None or not _moved(result):   # refused before the first step
            print(f"error: {exc}" + (f" (nothing written to {output})" if output is not None else ""),
                  file=sys.stderr)
            return code
        print(f"error: {exc}", file=sys.stderr)
    warning = not_holding(result)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    if output is not None:
        _write_csv(output, lambda path: write_result_csv(result, path))
        if code:
            print(f"wrote the result up to t = {float(result['time'][-1]):.6g} s (cut short) to {output}",
                  file=sys.stderr)
    last = {n: float(result[n][-1]) for n in ("time", "X", "Y", "psi")}
    print("  ".join(f"{k} = {v:.6g}" for k, v in last.items()))
    return code


def _sweep(args):
    import time as _time

    require_extra("sweep", "wcr sweep")
    out = _output_folder(args.out)
    if args.workers < 1 and not args.scheduler:
        raise UsageError(f"--workers {args.workers}: a local cluster needs at least 1 worker process")
    if args.samples < 1:
        raise UsageError(f"--samples {args.samples}: a study needs at least 1 sample")
    from .studies.sweep import MAX_SAMPLES, max_local_workers
    if args.samples > MAX_SAMPLES:
        raise UsageError(f"--samples {args.samples}: a study takes at most {MAX_SAMPLES} samples (its samples "
                         "and results are held in memory; a million take days on a few cores)")
    if not args.scheduler and args.workers > max_local_workers():
        raise UsageError(f"--workers {args.workers}: a local cluster on this machine takes at most "
                         f"{max_local_workers()} worker processes (4 per core, each about 150 MB; more make a "
                         "study no faster); --scheduler ADDRESS runs on a bigger cluster")
    if args.iterations < 1:
        raise UsageError(f"--iterations {args.iterations}: a bisection needs at least 1 step")
    if args.batch is not None and args.batch < 1:
        raise UsageError(f"--batch {args.batch}: a task holds at least 1 sample")
    from .fmi.runner import ensure_robot_fmu
    from .studies.sweep import Interrupted, SchedulerUnreachable, figure, nominal_row, run_study, write_results
    t0 = _time.perf_counter()
    fmu = _fmu_file(args.fmu) if args.fmu else ensure_robot_fmu()
    _say_running("sweep", fmu)
    try:
        rows = run_study(args.study, args.samples, args.workers, args.scheduler, fmu=fmu,
                         iterations=args.iterations, batch=args.batch)
    except SchedulerUnreachable as exc:
        raise UsageError(f"--scheduler {args.scheduler}: {exc}") from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    except Interrupted as exc:
        if not exc.rows:
            raise KeyboardInterrupt(f"0 of {exc.total} samples finished: nothing written") from None
        csv_path = write_results(exc.rows, out)
        raise KeyboardInterrupt(f"{len(exc.rows)} of {exc.total} samples finished: written to {csv_path}") from None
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
        name = name.strip()
        if name in parameters and parameters[name] != value:
            raise UsageError(f"--set {name} given twice, as {parameters[name]!r} and {value!r}: give it once")
        parameters[name] = value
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
            if f"{name}.waypoints" in parameters:
                raise UsageError(f"--waypoints and --set {name}.waypoints both give {name}'s waypoints: give them once")
            parameters[f"{name}.waypoints"] = args.waypoints
    return parameters


def _mission_in(folder: Path) -> Path:
    """The closed-loop mission of the FMUs in ``folder`` (as wcr build --out writes them):
    folder/closed_loop.ssp, written from them if missing."""
    from .cosim import mission
    from .fmi.build import FMUS
    from .fmi.build import built_here
    ssp = folder / mission.SSP_NAME
    if ssp.is_file():
        stale = mission.stale_in(ssp, folder)
        if not stale:
            return ssp
        if not built_here(folder, ssp.name, ssp):     # not as wcr wrote it: the user's, kept
            raise UsageError(f"{ssp} carries another {stale[0]} than {folder / stale[0]}, and wcr did not write "
                             f"it as it is: remove it (wcr cosim {folder} then writes it from the folder's FMUs) "
                             "or run it by name")
    missing = [f"{spec.model_name}.fmu" for spec in FMUS if not (folder / f"{spec.model_name}.fmu").is_file()]
    if missing:
        raise UsageError(f"{folder}: a folder without {mission.SSP_NAME} or the FMUs to write it from "
                         f"({', '.join(missing)} missing; wcr build --out {folder} writes them)")
    try:
        return mission.write(build_dir=folder)
    except ValueError as exc:             # an FMU of the user's own that lacks what the mission needs
        raise UsageError(str(exc)) from None


def _can_judge(ssp, parameters, record) -> None:
    """UsageError, before the run, where --check could not judge it: the SSP is no mission the
    checks know (no component 'robot', no guide with waypoints: wcr.cosim.mission.mission_of) or
    --record leaves out a signal they read (it was a 'miss' with exit 1 after the whole run)."""
    from .cosim import mission
    try:
        mission.mission_of(ssp, parameters)
    except ValueError as exc:
        raise UsageError(f"--check: {exc}") from None
    missing = [s for s in mission.REQUIRED_SIGNALS if s not in record]
    if missing:
        raise UsageError(f"--check: --record leaves out {', '.join(missing)}, which the mission's checks read "
                         "(record them too, or leave --record out)")


def _judge(result, ssp, parameters) -> list:
    """The mission's checks over a run (wcr.cosim.mission.judge: the robot's signals alone)."""
    from .cosim import mission
    return mission.judge(result, ssp, parameters)


def _cosim(args):
    import math

    from .cosim.master import CosimError, check_record, load, signals, simulate, steps
    from .cosim.mission import RECORD
    from .fmi.runner import Interrupts
    if args.master == "fmpy" and args.algorithm != "jacobi":
        raise UsageError("--master fmpy: fmpy's simulate_ssp has one algorithm, Jacobi (each component gets the "
                         f"outputs of the step before); --algorithm {args.algorithm} needs --master wcr")
    if not (math.isfinite(args.step) and args.step > 0):
        raise UsageError(f"--step {args.step:g}: the communication step must be finite and positive")
    if args.stop_time is not None and not math.isfinite(args.stop_time):
        raise UsageError(f"--stop-time {args.stop_time:g}: it must be finite")
    given = args.ssp if args.ssp is not None and Path(args.ssp).is_file() else None
    _output_file(args.output, inputs={"the SSP": given})     # before a mission is written
    if args.ssp is not None and Path(args.ssp).is_dir():   # a folder of FMUs (wcr build --out DIR)
        ssp = _mission_in(Path(args.ssp))
    elif args.ssp is None:                  # the mission: written (and its FMUs built) on demand
        from .cosim import mission
        ssp = mission.write()
    elif not Path(args.ssp).is_file() and Path(args.ssp).resolve() in _mission_paths():
        from .cosim import mission    # one of the project's missions: written on demand
        ssp = mission.write(sweep=_mission_paths()[Path(args.ssp).resolve()])
    else:
        ssp = _existing(args.ssp, "SSP file")
    if given is None:                     # the SSP just written or found in a folder
        _output_file(args.output, inputs={"the SSP": ssp})
    _say_running("cosim", ssp)
    result, code = None, 0
    try:
        plan = load(ssp)
        parameters = _cosim_parameters(args, plan)
        if any(name.startswith("robot.") for name in parameters):
            from .cosim.mission import follow_robot_in     # the controllers' plant constants follow
            try:
                parameters = follow_robot_in(ssp, parameters)
            except ValueError as exc:
                raise UsageError(f"--set: {exc}") from None
        if parameters:
            plan = load(ssp, parameters)
        from .cosim.mission import creeps_at_holds, held_against_external_force, slides_at_the_start
        cannot = held_against_external_force(ssp, parameters) or creeps_at_holds(ssp, parameters, plan) or \
            slides_at_the_start(ssp, parameters, plan)
        if cannot:                        # physics, not the controllers: refused before the run
            raise UsageError(f"refused before the run: {cannot}")
        from .cosim.mission import step_beyond_the_controllers
        long_step = step_beyond_the_controllers(plan, args.step)
        if long_step:
            print(f"warning: {long_step}", file=sys.stderr)
        system = plan.system
        start = system.start_time if system.start_time is not None else 0.0
        if args.stop_time is not None:
            stop, origin = args.stop_time, ""
        elif system.stop_time is not None:      # stopTime="0" is the SSD's, not "none" (it ran to 90 s)
            stop, origin = system.stop_time, " (the SSD's DefaultExperiment stopTime; --stop-time gives another)"
        else:
            stop, origin = 90.0, ""
        if not (math.isfinite(stop) and stop > start):
            raise UsageError(f"stop time {stop:g} s{origin}: it must be finite and after the start time ({start:g} s)")
        if args.record:
            record = [s.strip() for s in args.record.split(",")]
        else:                             # every input and output, the mission's signals first
            every = signals(plan)
            record = [s for s in RECORD if s in every] if set(RECORD) <= set(every) else []
            record += [s for s in every if s not in record]
        check_record(plan, record)
        steps(start, stop, args.step, len(record))
        if args.check:
            _can_judge(ssp, parameters, record)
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
                Interrupts.check()            # Ctrl-C caught by an FMU's callback: no error
                text = " ".join(str(exc).split()) or type(exc).__name__
                print(f"error: fmpy's simulate_ssp stopped: {text}", file=sys.stderr)
                return 2
        else:
            show = _Progress("cosim", stop) if args.progress or sys.stderr.isatty() else None
            try:
                result = simulate(ssp, stop, args.step, args.algorithm, record, start, parameters,
                                  stop_on_stall=True, progress=show)
            finally:
                if show is not None:
                    show.end()
    except CosimError as exc:
        if Interrupts.seen:               # Ctrl-C caught by an FMU's callback: no error
            _interrupted_with(exc.result, args.output, args.master)
        if exc.result is None or not _moved(exc.result):     # refused before the first step
            print(f"error: {exc}" + (f" (nothing written to {args.output})" if args.output else ""),
                  file=sys.stderr)
            return 2
        print(f"error: {exc}", file=sys.stderr)
        result, code = exc.result, 2
    except KeyboardInterrupt as exc:      # keep the rows finished so far, then end as main() ends
        _interrupted_with(getattr(exc, "result", None), args.output, args.master)
    if args.output:
        _write_result(result, args.output)
        if code:
            print(f"wrote the result up to t = {result['time'][-1]:.6g} s (cut short) to {args.output}", file=sys.stderr)
    names = result.dtype.names
    sliding = _not_held(result)
    if sliding:
        print(f"warning: {sliding}", file=sys.stderr)
    pose = [n for n in ("robot.X", "robot.Y", "robot.psi") if n in names]     # the robot's, where recorded
    shown = pose if len(pose) == 3 else names[1:4]
    print(f"t = {result['time'][-1]:g} s; " + ", ".join(f"{n} = {result[n][-1]:.6g}" for n in shown))
    if args.check and code == 0:
        problems = _judge(result, ssp, parameters)
        for problem in problems:
            print(f"miss: {problem}", file=sys.stderr)
        if problems:
            unfinished = [n for n in names if n.endswith(".done") and not result[n][-1]]
            if unfinished:                # a hint only: the judge reads the robot alone
                origin = "" if args.stop_time is not None else ", the SSP's stop time"
                print(f"note: the run ended at t = {result['time'][-1]:g} s{origin}, before {unfinished[0]} "
                      "reported the mission done: a longer --stop-time may be all it needs", file=sys.stderr)
            return 1
        print("check: the mission was met (path, holds, end, torques, normal forces, thrust)", file=sys.stderr)
    return code


def _not_held(result) -> str | None:
    """wcr simulate's not-holding rule (wcr.fmi.runner.not_holding) over a co-simulation's robot,
    where its X and friction use S_f1..S_f4 were recorded: a robot that slides down the wall (too
    little thrust for its weight and an external force) is said as such, not only by the error
    the run ended with (a controller's input range, a guide's no progress)."""
    names = result.dtype.names
    columns = ["robot.X"] + [f"robot.S_f{i}" for i in range(1, 5)]
    if not all(n in names for n in columns):
        return None
    from .fmi.runner import not_holding
    return not_holding({"time": result["time"], **{n.split(".", 1)[1]: result[n] for n in columns}})


def _moved(result) -> bool:
    """True if ``result`` (rows with a time column) reaches past its first time: a run refused at
    its start has one or two rows at t0 and nothing to keep (an --output of it replaced the user's
    file with a header and a row)."""
    return result is not None and len(result) > 0 and float(result["time"][-1]) > float(result["time"][0])


def _interrupted_with(partial, output, master="wcr"):
    """End an interrupted run as main() ends one (KeyboardInterrupt), keeping the rows finished so
    far in ``output`` and saying so in its one line."""
    if output and partial is not None and _moved(partial):
        _write_result(partial, output)
        raise KeyboardInterrupt(f"the result up to t = {partial['time'][-1]:.6g} s written to {output}") from None
    if master == "fmpy":                  # not "before the first step": fmpy returns no rows of a cut run
        where = f": {output} not written" if output else ""
        raise KeyboardInterrupt(f"fmpy's simulate_ssp keeps no rows of a run it did not finish{where}") from None
    if output:
        raise KeyboardInterrupt(f"before the first step: {output} not written") from None
    raise KeyboardInterrupt() from None


class _Progress:
    """The simulated time on one line of stderr, redrawn in place (``--progress``; on by itself
    when stderr is a terminal)."""

    def __init__(self, command: str, stop: float):
        self.command, self.stop, self.shown = command, stop, False

    def __call__(self, t: float):
        print(f"\rwcr {self.command}: t = {t:.6g} s of {self.stop:g} s", end="", file=sys.stderr, flush=True)
        self.shown = True

    def end(self):
        """End the progress line, so what follows starts a line of its own."""
        if self.shown:
            print(file=sys.stderr, flush=True)
            self.shown = False


def _write_result(result, path):
    """The co-simulation's result as CSV at ``path`` (_write_csv: all or nothing); the header in
    CSV's quoting, so that a name with a comma or a quote (a user's component) stays one column."""
    import csv

    import numpy as np

    def write(file):
        with open(file, "w", newline="") as f:
            csv.writer(f).writerow(result.dtype.names)
            np.savetxt(f, np.column_stack([result[n] for n in result.dtype.names]), delimiter=",")
    _write_csv(Path(path), write)


def _host_env(args):
    from .fmi.host_env import shell_lines
    print(shell_lines())


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in its help, unless the help states it already."""

    def _get_help_string(self, action):
        if action.default is None or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class _Once(argparse.Action):
    """An option that may be given once: a second one is refused, not silently taken over the
    first (two --waypoints: which mission was meant?)."""

    def __call__(self, parser, namespace, values, option_string=None):
        if getattr(namespace, self.dest, None) is not None:
            parser.error(f"{option_string} given twice: give it once")
        setattr(namespace, self.dest, values)


class _Parser(argparse.ArgumentParser):
    """argparse's parser, but a mistake is one line and exit 2, as every refusal of the command
    (argparse printed its usage, up to 12 lines, before the error)."""

    def __init__(self, *args, **kwargs):
        import re
        super().__init__(*args, **kwargs)
        # a value that begins with '-' and is a number (-1e-3, -.5, -2E+3, -inf) is the option's
        # value, not an option: argparse's own rule takes only -1 and -1.5 (no option of the
        # command looks like a number)
        self._negative_number_matcher = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$|^-inf(?:inity)?$",
                                                   re.IGNORECASE)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())} (--help lists the options)\n")


def build_parser() -> argparse.ArgumentParser:
    from .fmi.build import BUILD_DIR

    fmt = _HelpFormatter
    parser = _Parser(prog="wcr", description=__doc__, formatter_class=fmt)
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
    p.add_argument("--fmi", choices=("2", "3"), default="2",
                   help="FMI version: 2 (default) builds the four FMI 2.0 FMUs and the SSPs; 3 builds "
                        "only WallClimbingRobot-fmi3.fmu (FMI 3.0, co-simulation and model exchange) and "
                        "WaypointGuide-fmi3.fmu (co-simulation), with pythonfmu3: pip install 'wcr[fmi3]'")
    p.set_defaults(run=_build)

    p = sub.add_parser("paper", formatter_class=fmt, help="the paper's cases through the FMU, with figures",
                       description="Run the paper's Cases 1-3 through the robot FMU with fmpy; write "
                                   "OUT/caseN.csv and OUT/caseN.png and print a summary.")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--interval", type=number, default=0.01, help="communication step, s")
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
    p.add_argument("--fmu", help="FMU file, or a folder holding WallClimbingRobot.fmu such as wcr build "
                                 "--out DIR writes (default: WallClimbingRobot.fmu in wcr build's default "
                                 "folder, built if missing or stale)")
    p.add_argument("--case", type=int, choices=[1, 2, 3],
                   help="one of the paper's cases (its input table; default: none)")
    p.add_argument("--input", help="input CSV: time [s], u_r1..u_r4 [N m], F_a [N], and optionally the "
                                   "external force F_dX, F_dY [N, world frame] (default: none: the "
                                   "inputs' start values, all torques and the external force 0)")
    p.add_argument("--F-a", dest="F_a", type=number,
                   help="adhesion force F_a, N, for the whole run: replaces the F_a of the case's or "
                        "the input file's table (default: the table's; 51.5 N without one)")
    p.add_argument("--stop-time", type=number, help="stop time, s (default: the case's, else 20 s)")
    p.add_argument("--output-interval", type=number, default=0.01, help="communication step, s")
    p.add_argument("--start-values", nargs="+", metavar="NAME VALUE",
                   help="parameters (SI units, as in the README's table) as name value pairs, "
                        "e.g. m 2.0 paper_signs true (default: none: the README table's start values)")
    p.add_argument("--output", help="result CSV (default: none)")
    p.set_defaults(run=_simulate)

    p = sub.add_parser("sweep", formatter_class=fmt,
                       help="a parameter study on Dask (holding-envelope, monte-carlo, lift-off)",
                       description="Run a parameter study of the robot FMU on Dask (a local cluster, or "
                                   "--scheduler) and write OUT/results.csv (a row per sample) and "
                                   "OUT/STUDY.png. holding-envelope: the smallest adhesion force F_a to "
                                   "hold station and to climb at 5 cm/s, over heading and payload; "
                                   "monte-carlo: the paper's Case 3 with mu_r, mu_s, m and H uncertain; "
                                   "lift-off: the smallest normal force over the centre-of-mass height H "
                                   "and the drive torque. Ctrl-C writes the samples that finished. "
                                   "Needs pip install 'wcr[sweep]'; docs/sweeps.md.")
    p.add_argument("study", choices=["holding-envelope", "monte-carlo", "lift-off"],
                   help="which study")
    p.add_argument("--samples", type=int, default=40, help="samples of the study (grid points or draws)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786 (default: a "
                        "LocalCluster)")
    p.add_argument("--iterations", type=int, default=12, help="bisection steps per search")
    p.add_argument("--batch", type=int, help="samples per Dask task (default: about 0.5 s of work, at "
                                             "least 4 tasks per worker)")
    p.add_argument("--fmu", help="robot FMU file, or a folder holding WallClimbingRobot.fmu (default: "
                                 "the one in wcr build's default folder, built if missing or stale)")
    p.add_argument("--out", default="sweep", help="output folder (CSV and figure)")
    p.set_defaults(run=_sweep)

    p = sub.add_parser("cosim", formatter_class=fmt,
                       help="run an SSP system of FMUs with the project's master (or fmpy's)",
                       description="Run an SSP system of FMUs with the project's fmpy-driven master "
                                   "(default: the closed-loop mission, built first where missing or stale).")
    p.add_argument("ssp", nargs="?",
                   help="SSP file, or a folder of FMUs (wcr build --out DIR) whose closed_loop.ssp runs "
                        "(default: the mission, %s; it and the inspection sweep's "
                        "inspection_sweep.ssp beside it are written when missing)" % _default_mission())
    p.add_argument("--stop-time", type=number,
                   help="stop time, s (default: the SSD's DefaultExperiment stopTime, else 90 s; a mission given "
                        "with --waypoints may need longer, which --check notes)")
    p.add_argument("--step", type=number, default=0.01, help="communication step, s")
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
    p.add_argument("--waypoints", metavar="'X,Y,hold; ...'", action=_Once,
                   help="the mission's waypoints (m, m, s): set as the 'waypoints' parameter of the "
                        "component(s) that have one (default: the SSP's)")
    p.add_argument("--check", action="store_true",
                   help="judge the run by the mission's checks (path, holds, end, torques, normal forces, "
                        "thrust) and exit 1 on a miss")
    p.add_argument("--record", help="comma-separated component.variable names (default: every Real, Integer "
                                    "and Boolean input and output of every component, the mission's signals first)")
    p.add_argument("--progress", action="store_true",
                   help="show the simulated time on stderr as the run goes (on by itself on a terminal)")
    p.add_argument("--output", help="result CSV (default: none)")
    p.set_defaults(run=_cosim)

    p = sub.add_parser("host-env", formatter_class=fmt,
                       help="environment a C/C++ FMI host needs for these FMUs",
                       description="Print the shell lines (export NAME=value) that let a C or C++ FMI "
                                   "host (libcosim, Ecos, OMSimulator, Simulink, ...) on another machine "
                                   "load these FMUs' Python: LD_PRELOAD (libpython), PYTHONHOME and "
                                   "PYTHONPATH (numpy, scipy). On the machine that built them no setting "
                                   "is needed. Use: eval \"$(wcr host-env)\"; docs/interop.md.")
    p.set_defaults(run=_host_env)

    return parser


def _interrupted_exit(argv) -> int:
    """130, the exit status of a command ended by Ctrl-C. Run as the command (``argv`` None),
    the process ends here, after its exit handlers: an interrupt raised in Python code that a
    pythonfmu FMU runs from C (PyRun_*) marks the interpreter, which then ends itself by SIGINT
    at exit (status -2, whatever main returned)."""
    import atexit
    import os
    if argv is not None:
        return 130
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(130)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


#: Options whose value may begin with '-': a mission whose first waypoint lies below the start
#: (`--waypoints "-0.3,0,2"`) or a negative value of a variable.
_DASHED_VALUES = ("--waypoints",)


def _values_of_options(argv: list) -> list:
    """``argv`` with ``--waypoints -0.3,0,2`` given as ``--waypoints=-0.3,0,2``: argparse takes a
    value that begins with '-' and is not a plain number for an option of its own and refused
    the mission ("expected one argument"; found by a user's trial)."""
    import re
    out, k = [], 0
    while k < len(argv):
        if argv[k] in _DASHED_VALUES and k + 1 < len(argv) and re.match(r"-[\d.]", argv[k + 1]):
            out.append(f"{argv[k]}={argv[k + 1]}")
            k += 2
        else:
            out.append(argv[k])
            k += 1
    return out


def main(argv=None):
    """The wcr command: every refusal is one line on stderr and exit 2, Ctrl-C one line and exit
    130 (with what was kept), an unexpected error one line and exit 1 (WCR_TRACEBACK=1 shows its
    traceback); never a traceback otherwise."""
    try:
        parser = build_parser()
        given = sys.argv[1:] if argv is None else list(argv)
        empty = next((k for k, a in enumerate(given) if a == "" or (a.startswith("--") and a.endswith("="))), None)
        if empty is not None:             # an unset shell variable: '' ran the default before
            arg = given[empty]
            what = arg[:-1] if arg else given[empty - 1] if empty and given[empty - 1].startswith("-") \
                else "an argument"
            who = f"wcr {given[0]}" if given and given[0] and not given[0].startswith("-") else "wcr"
            parser.exit(2, f"{who}: error: {what} '': an empty value (an unset shell variable?); give one or "
                           "leave the option out\n")
        args = parser.parse_args(_values_of_options(given))
    except KeyboardInterrupt:             # Ctrl-C before the command began: nothing was done
        print("wcr: interrupted (Ctrl-C)", file=sys.stderr, flush=True)
        return 130
    return run_guarded(f"wcr {args.command}", lambda: args.run(args), argv)


def run_guarded(who: str, run, argv=None) -> int:
    """``run()``'s exit status, as the wcr command ends (main): a refusal (UsageError) one line
    on stderr and exit 2, Ctrl-C one line and exit 130, an unexpected error one line and exit 1
    (WCR_TRACEBACK=1 shows its traceback). ``who`` starts each line (``wcr paper``, or a script's
    name: examples/paper_cases.py runs through it); ``argv`` None: run as the process itself."""
    import os
    from .fmi.runner import Interrupts
    try:
        Interrupts.watch()
        code = run() or 0
        Interrupts.check()                # an interrupt something swallowed
        return code
    except KeyboardInterrupt as exc:
        detail = f": {_one_line(exc)}" if str(exc) else ""
        print(f"{who}: interrupted (Ctrl-C){detail}", file=sys.stderr, flush=True)
        return _interrupted_exit(argv)
    except Exception as exc:
        if Interrupts.seen:               # Ctrl-C caught in an FMU's callback, which then failed
            print(f"{who}: interrupted (Ctrl-C)", file=sys.stderr, flush=True)
            return _interrupted_exit(argv)
        if isinstance(exc, UsageError):
            print(f"{who}: error: {_one_line(exc)}", file=sys.stderr)
            return 2
        if os.environ.get("WCR_TRACEBACK"):
            raise
        print(f"{who}: error: {type(exc).__name__}: {_one_line(exc)[:500]} (WCR_TRACEBACK=1 shows where)",
              file=sys.stderr)
        return 1

if __name__ == "__main__":
    sys.exit(main())
