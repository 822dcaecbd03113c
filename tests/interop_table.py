"""Runs the robot FMU in every FMI host installed here and writes the tables of docs/interop.md
(between its interop markers): what was run, the exit status and the largest difference from
fmpy's result. The second table (between the external-tools markers) is the tools built from
source outside the repository (tests/tools.py finds them): the FMU Compliance Checker on all four
FMUs, the Reference-FMUs' fmusim and OMSimulator on the robot and on both missions' SSPs.
Run: python tests/interop_table.py (a few minutes); ``--external`` writes the second table only."""
from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import host_runs  # noqa: E402
import tools  # noqa: E402

from wcr.fmi.runner import ensure_robot_fmu  # noqa: E402
from wcr.physics.cases import CASES  # noqa: E402

DOC = host_runs.ROOT / "docs" / "interop.md"


def libcosim_vs_fmpy(fmu, stop=5.0, step=0.01):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(step_size=int(step * 1e9))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="robot"))
    vr = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    for name, value in zip(host_runs.INPUTS, CASES[3].inputs_at(0.0)):
        execution.real_initial_value(index, vr[name], value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    ok = execution.simulate_until(target_time=int(stop * 1e9))
    last = observer.last_real_values(index, [vr[n] for n in host_runs.OUTPUTS])
    reference = host_runs.fmpy_reference(fmu, 3, step, stop)[-1]
    return ok, float(np.max(np.abs(np.array(last) - reference)))


def _max_against_master(ssp, stop, run, algorithm="jacobi"):
    """Largest difference of the robot's X, Y (``run``: {name: values after each step}, or an array
    [step, (X, Y, ...)]) from the project's master's run of ``ssp``."""
    from wcr.cosim import master
    reference = master.simulate(ssp, stop, 0.01, algorithm, record=["robot.X", "robot.Y"])
    columns = [run[n] for n in ("X", "Y")] if isinstance(run, dict) else [run[:, 0], run[:, 1]]
    return max(float(np.max(np.abs(c - reference[f"robot.{n}"][1:len(c) + 1]))) for c, n in zip(columns, "XY"))


def container_rows(fmu, work: Path, reference, case1):
    """FMU Manipulation Toolbox's FMU container: the robot alone (in fmpy and in the C host) and
    the mission's four FMUs in one container (parallel in the C host, sequential in fmpy)."""
    from dataclasses import replace

    from wcr.cosim import mission
    out = []
    name = "FMU container (FMU Manipulation Toolbox 2.0's `fmucontainer`, its C runtime)"
    container = host_runs.robot_container(fmu, work / "container")
    by_fmpy = host_runs.fmpy_reference(container, 1, 0.01, 20.0)
    out.append((f"{name}, the robot alone, run by fmpy", "in-process", case1, "0",
                f"max difference {np.max(np.abs(by_fmpy - reference)):.1e}"))
    ssp = mission.write(build_dir=fmu.parent)
    if host_runs.c_compiler():
        exe = host_runs.compile_c_host(work)
        atexit_file = work / "container_atexit"
        done, outputs = host_runs.run_c_host(exe, container, CASES[1], 0.01, work / "container_c", instances=2,
                                             cycles=3, atexit_file=atexit_file)
        result = ("failed: " + done.stderr.strip().splitlines()[-1]) if outputs is None else \
            f"max difference {np.max(np.abs(outputs - reference)):.1e}"
        out.append((f"{name}, the robot alone, run by the C host", "`env -i PATH=/usr/local/bin:/usr/bin:/bin`",
                    case1 + "; 2 instances side by side, 3 load/unload cycles",
                    f"{done.returncode}" + ("" if atexit_file.exists() else " (host's atexit handler did not run)"),
                    result))
        parallel = host_runs.closed_loop_container(work / "container_parallel", sequential=False)
        done, outputs = host_runs.run_c_host(exe, parallel, replace(CASES[1], stop_time=mission.STOP_TIME), 0.01,
                                             work / "container_parallel_c", inputs=(),
                                             outputs=host_runs.CLOSED_LOOP_OUTPUTS)
        result = "failed" if outputs is None else \
            f"against the project's master (Jacobi): max difference of X, Y {_max_against_master(ssp, mission.STOP_TIME, outputs[0, 0]):.1e}"
        out.append((f"{name}, the mission's four FMUs in one container (parallel mode), run by the C host",
                    "`env -i PATH=/usr/local/bin:/usr/bin:/bin`", "the waypoint mission, 90 s at 10 ms",
                    str(done.returncode), result))
    sequential = host_runs.closed_loop_container(work / "container_sequential", sequential=True)
    by_fmpy = host_runs.fmpy_reference(sequential, 1, 0.01, mission.STOP_TIME, with_inputs=False,
                                       outputs=host_runs.CLOSED_LOOP_OUTPUTS)
    out.append((f"{name}, the mission's four FMUs in one container (sequential mode: the SSD's order), run by fmpy",
                "in-process", "the waypoint mission, 90 s at 10 ms", "0",
                "against the project's master (Gauss-Seidel): max difference of X, Y "
                f"{_max_against_master(ssp, mission.STOP_TIME, by_fmpy, 'gauss-seidel'):.1e}"))
    return out


def rows(fmu, work: Path):
    out = []
    case1 = "Case 1 (20 s, 10 ms steps, inputs from wcr.physics.cases), X, Y, psi, F_N1 at every step"
    references = {path: host_runs.fmpy_reference(fmu, 1, 0.01, 20.0, env=env)
                  for path, env in host_runs.SOLVER_PATHS.items()}
    x20 = references["compiled"][-1, 0]
    out.append(("fmpy 0.3 (Python, `wcr.fmi.runner`)", "in-process", case1, "0", f"reference: X(20 s) = {x20:.12f} m"))
    if host_runs.c_compiler():
        exe = host_runs.compile_c_host(work)
        for path, env in host_runs.SOLVER_PATHS.items():
            done, outputs = host_runs.run_c_host(exe, fmu, CASES[1], 0.01, work / f"c_{path}", instances=2,
                                                 cycles=3, env=env, atexit_file=work / f"atexit_{path}")
            result = ("failed: " + done.stderr.strip().splitlines()[-1]) if outputs is None else \
                f"max difference {np.max(np.abs(outputs - references[path])):.1e}"
            solver = "SciPy's Radau (`WCR_SOLVER=scipy-radau`)" if path == "scipy" else "compiled Radau"
            out.append((f"C host (tests/fmi2_host.c, gcc, fmpy's FMI 2.0 headers), {solver}",
                        "`env -i PATH=/usr/local/bin:/usr/bin:/bin`: no Python variables",
                        case1 + "; 2 instances side by side, 3 load/unload cycles, an atexit handler",
                        f"{done.returncode}" + ("" if (work / f"atexit_{path}").exists() else " (host's atexit handler did not run)"),
                        result))
    if host_runs.ecos_command_line():
        done, ecos = host_runs.run_ecos(fmu, 5.0, 0.01, work / "ecos")
        reference = host_runs.fmpy_reference(fmu, 1, 0.01, 5.0, with_inputs=False)
        result = "failed" if ecos is None else \
            f"max difference {max(np.max(np.abs(ecos[n] - reference[:, j])) for j, n in enumerate(host_runs.OUTPUTS)):.1e} (its CSV has 6 decimals)"
        out.append(("Ecos 0.7 command line (C++, `ecos simulate`, from the ecospy wheel)",
                    "clean environment (`PATH` only)", "5 s at 10 ms with the default inputs (no torque: the robot slides)",
                    str(done.returncode), result))
        from wcr.cosim import mission
        from wcr.fmi.build import ensure_all
        ensure_all(fmu.parent)
        for sweep, stop in ((False, 10.0), (True, 40.0)):
            ssp = mission.write(work / mission.default_path(sweep).name, build_dir=fmu.parent, sweep=sweep)
            done, ecos = host_runs.run_ecos(ssp, stop, 0.01, work / f"ecos_{ssp.stem}", outputs=("X", "Y"),
                                            component="robot", parameter_set=ssp.stem)
            result = "failed" if ecos is None else \
                f"against the project's master (Jacobi): max difference of X, Y {_max_against_master(ssp, stop, ecos):.1e} " \
                "(its CSV has 6 decimals)"
            out.append((f"Ecos 0.7 command line, the {'inspection sweep' if sweep else 'closed-loop'} SSP (robot and "
                        "the three controller FMUs)", "clean environment (`PATH` only)",
                        f"`ecos simulate {ssp.name} --parameterSet {ssp.stem}`, {stop:g} s at 10 ms",
                        str(done.returncode), result))
        done, ecos = host_runs.run_ecos_in_process(fmu, 1, 0.01, 20.0)
        result = "failed: " + done.stderr.strip()[-200:] if ecos is None else \
            f"max difference {np.max(np.abs(ecos - references['compiled'])):.1e}"
        out.append(("Ecos 0.7 in-process (ecospy: Ecos's C++ library in a Python process)", "in-process",
                    case1, str(done.returncode), result))
    if host_runs.container_builder():
        out += container_rows(fmu, work, references["compiled"], case1)
    try:
        ok, diff = libcosim_vs_fmpy(fmu)
        out.append(("OSP libcosim (libcosimpy 0.0.6: libcosim's C++ library in a Python process)", "in-process",
                    "Case 3's inputs as initial values, 5 s at 10 ms, last values", "0" if ok else "simulate_until failed",
                    f"max difference {diff:.1e}"))
    except ImportError:
        pass
    return out


def _checker_row(fmu, work: Path, **run):
    run_ = tools.run_fmucheck(fmu, work, **run)
    found = (f"checker: {run_.checker_errors} errors, {run_.checker_warnings} warnings; "
             f"FMU: {run_.fmu_reported} warnings and errors")
    return run_, found


def external_tool_rows(fmu, work: Path) -> list:
    """(tool, what was run, exit status, result) for each tool of tests/tools.py, or the reason
    it did not run."""
    from wcr.fmi.build import ensure_all
    ensure_all(fmu.parent)
    out = []
    case1 = CASES[1]
    reference = None

    def case1_reference():
        nonlocal reference
        if reference is None:
            reference = host_runs.fmpy_reference(fmu, 1, 0.01, 20.0)
        return reference

    name = "FMU Compliance Checker (`fmuCheck`)"
    if tools.find_tool("fmuCheck") is None:
        out.append((name, "-", "-", "not run: " + tools.why_missing("fmuCheck")))
    else:
        inputs = tools.write_input_csv(case1, work / "case1_ramps.csv", step=0.01)
        run, found = _checker_row(fmu, work / "check_robot", stop=20.0, step=0.01, input_csv=inputs)
        got = np.column_stack([run.result[n][1:] for n in host_runs.OUTPUTS]) if run.result else None
        diff = "no result" if got is None or got.shape != case1_reference().shape else \
            f"max difference from fmpy {np.max(np.abs(got - case1_reference())):.1e}"
        out.append((f"{name}, {tools.version('fmuCheck')}", "`fmuCheck -h 0.01 -s 20 -n 0 -i case1_ramps.csv "
                    "WallClimbingRobot.fmu`: its checks, then Case 1 at 10 ms (the table switches between t - h/2 and "
                    "t - h/4: the checker interpolates at its accumulated times)", str(run.done.returncode),
                    f"{found}; {diff}"))
        for controller in ("MotionController", "WaypointGuide", "AdhesionController"):
            run, found = _checker_row(fmu.parent / f"{controller}.fmu", work / f"check_{controller}",
                                      stop=1.0, step=0.01)
            out.append((name, f"`fmuCheck -h 0.01 -s 1 -n 0 {controller}.fmu`: its checks, then 1 s with the "
                        "default parameters", str(run.done.returncode), found))
    name = "Reference-FMUs' `fmusim`"
    if tools.find_tool("fmusim") is None:
        out.append((name, "-", "-", "not run: " + tools.why_missing("fmusim")))
    else:
        table = tools.write_input_csv(case1, work / "case1_input.csv")
        done, result = tools.run_fmusim(fmu, work / "fmusim", 20.0, 0.01, input_csv=table)
        got = np.column_stack([result[n][1:] for n in host_runs.OUTPUTS]) if result else None
        diff = "no result" if got is None or got.shape != case1_reference().shape else \
            f"max difference from fmpy {np.max(np.abs(got - case1_reference())):.1e}"
        out.append((f"{name}, {tools.version('fmusim')}", "`fmusim --interface-type cs --stop-time 20 "
                    "--output-interval 0.01 --input-file case1_input.csv WallClimbingRobot.fmu` (FMI 2.0 "
                    "co-simulation, the examples' input file)", str(done.returncode), diff))
    out += omsimulator_rows(fmu, work)
    return out


def _first_difference(got, reference, tol=1e-6):
    """The time of the first communication point where ``got`` and ``reference`` ([step, signal]
    at t_k = k 10 ms) differ by more than ``tol``, or None."""
    bad = np.flatnonzero(np.any(np.abs(got - reference) > tol, axis=1))
    return None if len(bad) == 0 else (bad[0] + 1) * 0.01


def omsimulator_rows(fmu, work: Path) -> list:
    """OMSimulator on the robot alone (against fmpy) and on both missions' SSPs, all of their time
    (against the project's Jacobi master: the robot's X, Y and the guide's waypoint and holding)."""
    from wcr.control.controllers import parse_waypoints
    from wcr.cosim import master, mission
    name = "OMSimulator"
    if tools.find_tool("OMSimulator") is None:
        return [(name, "-", "-", "not run: " + tools.why_missing("OMSimulator"))]
    name = f"OMSimulator, {tools.version('OMSimulator')}"
    out = []
    done, result = tools.run_omsimulator(fmu, work / "oms_robot", 5.0, 0.01,
                                         extra=["--intervals=500", "--tolerance=1e-6"])
    if result is None:
        text = "failed: " + (done.stdout + done.stderr).strip()[-200:]
    else:
        got = tools.at_steps(result, [tools.column(result, "WallClimbingRobot", n) for n in host_runs.OUTPUTS],
                             0.01, 500)
        text = f"max difference from fmpy {np.max(np.abs(got - host_runs.fmpy_reference(fmu, 1, 0.01, 5.0, with_inputs=False))):.1e} " \
            "(its CSV has 12 significant digits)"
    out.append((name, "`OMSimulator WallClimbingRobot.fmu --stopTime=5 --stepSize=0.01 --intervals=500 --tolerance=1e-6`: "
                "the robot alone, default inputs (no torque: it slides); OMSimulator's tolerance reaches the robot's "
                "solver through fmi2SetupExperiment", str(done.returncode), text))
    signals = [("robot", "X"), ("robot", "Y"), ("guide", "waypoint"), ("guide", "holding")]
    for sweep, stop in ((False, mission.STOP_TIME), (True, mission.SWEEP_STOP_TIME)):
        ssp = mission.write(work / mission.default_path(sweep).name, build_dir=fmu.parent, sweep=sweep)
        n = round(stop / 0.01)
        # the whole missions: about 2 s of OMSimulator a simulated second on a loaded machine
        done, result = tools.run_omsimulator(ssp, work / f"oms_{ssp.stem}", stop, 0.01, extra=[f"--intervals={n}"],
                                             timeout=3000)
        what = (f"`OMSimulator {ssp.name} --stopTime={stop:g} --stepSize=0.01 --intervals={n}`: the "
                f"{'inspection sweep' if sweep else 'closed-loop mission'} (robot and the three controller FMUs), "
                "all of it")
        if result is None:
            out.append((name, what, str(done.returncode), "failed: " + (done.stdout + done.stderr).strip()[-200:]))
            continue
        try:
            got = tools.at_steps(result, [tools.column(result, c, s) for c, s in signals], 0.01, n)
        except KeyError as e:
            out.append((name, what, str(done.returncode), f"failed: {e}"))
            continue
        ref = master.simulate(ssp, stop, 0.01, "jacobi", record=[f"{c}.{s}" for c, s in signals])
        reference = np.column_stack([ref[f"{c}.{s}"][1:] for c, s in signals])
        xy = np.max(np.abs(got[:, :2] - reference[:, :2]))
        first = _first_difference(got[:, :2], reference[:, :2])
        guide = _first_difference(got[:, 2:], reference[:, 2:], tol=0.5)
        last = parse_waypoints(mission.SWEEP_WAYPOINTS if sweep else mission.WAYPOINTS)[-1]
        end = float(np.hypot(got[-1, 0] - last[0], got[-1, 1] - last[1]))
        text = (f"against the project's master (Jacobi): max difference of X, Y {xy:.1e}"
                + (f", first above 1e-6 at t = {first:.2f} s" if first is not None else "")
                + (f"; the guide's waypoint/holding first differ at t = {guide:.2f} s" if guide is not None else
                   "; the guide's waypoint and holding equal at every step")
                + f"; {end:.3f} m from the last waypoint at {stop:g} s")
        out.append((name, what, str(done.returncode), text))
    return out


def _write_table(marker: str, header: list, table: list):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in table]
    text = DOC.read_text()
    new = re.sub(rf"(<!-- {marker}:begin -->\n).*?(<!-- {marker}:end -->)",
                 lambda m: m.group(1) + "\n".join(lines) + "\n" + m.group(2), text, flags=re.S)
    if new == text and f"<!-- {marker}:begin -->" not in text:
        raise SystemExit(f"{DOC} has no <!-- {marker}:begin --> marker")
    DOC.write_text(new)
    print("\n".join(lines))


# --- the FMI 3.0 FMU (issue 27): its own block of docs/interop.md (interop-fmi3 markers) -------

def fmi3_rows(work: Path):
    """Runs of WallClimbingRobot-fmi3.fmu: fmpy (ME on CVODE, CS), the Reference-FMUs' fmusim
    (ME, CS), OMSimulator, each against the FMI 2.0 FMU run by fmpy (rtol 1e-10 both)."""
    import subprocess
    import fmpy
    from fmpy.validation import validate_fmu
    from test_fmi3 import TIGHT, case_input
    from wcr.fmi import build
    fmu3 = build.ensure_fmi3(build.BUILD_DIR)
    fmu2 = ensure_robot_fmu()
    out = [("fmpy 0.3 `validate_fmu` (schema and rules)", "in-process", "the FMI 3.0 modelDescription.xml", "0",
            "problems: " + (", ".join(validate_fmu(str(fmu3))) or "none"))]
    reference = {}
    for number, case in CASES.items():
        reference[number] = fmpy.simulate_fmu(str(fmu2), stop_time=case.stop_time, output_interval=0.01,
                                              input=case_input(case), output=["X", "Y"],
                                              start_values={"rtol": TIGHT, "psi_start": case.psi0})

    def worst(number, run):
        ref = reference[number]
        return max(float(np.max(np.abs(np.interp(ref["time"], run["time"], run[n]) - ref[n]))) for n in ("X", "Y"))

    me = [worst(n, fmpy.simulate_fmu(str(fmu3), fmi_type="ModelExchange", stop_time=c.stop_time, output_interval=0.01,
                                     input=case_input(c), output=["X", "Y"], start_values={"psi_start": c.psi0},
                                     relative_tolerance=TIGHT)) for n, c in CASES.items()]
    out.append(("fmpy 0.3, model exchange (its CVODE, rtol 1e-10)", "in-process", "Cases 1-3, 20 s, X, Y every 10 ms",
                "0", "max difference from the FMI 2.0 FMU: " + ", ".join(f"Case {n} {d:.1e} m" for n, d in zip(CASES, me))))
    cs = worst(1, fmpy.simulate_fmu(str(fmu3), fmi_type="CoSimulation", stop_time=20.0, output_interval=0.01,
                                    input=case_input(CASES[1]), output=["X", "Y"], start_values={"rtol": TIGHT}))
    out.append(("fmpy 0.3, co-simulation", "in-process", "Case 1, 20 s at 10 ms", "0",
                f"max difference from the FMI 2.0 FMU {cs:.1e} m"))
    env = dict(tools.CLEAN_ENV)         # `env -i PATH=...`: the FMU brings up its Python itself
    fmusim = tools.find_tool("fmusim")
    if fmusim:
        csv = Path(__file__).resolve().parent.parent / "examples" / "case1_input.csv"
        for interface in ("me", "cs"):
            result = work / f"fmusim_{interface}.csv"
            done = subprocess.run([fmusim, "--interface-type", interface, "--solver", "cvode", "--tolerance", str(TIGHT),
                                   "--stop-time", "20", "--output-interval", "0.01", "--input-file", str(csv),
                                   "--output-variable", "X", "--output-variable", "Y", "--output-file", str(result),
                                   str(fmu3)], capture_output=True, text=True, timeout=300, env=env)
            text = "failed" if done.returncode else \
                f"max difference from the FMI 2.0 FMU {worst(1, np.genfromtxt(result, delimiter=',', names=True)):.1e} m"
            out.append((f"Reference-FMUs 0.0.39 `fmusim --interface-type {interface}` (C, built from source)"
                        + (", CVODE rtol 1e-10" if interface == "me" else ""),
                        "none but PATH (`env -i`)",
                        "Case 1 from examples/case1_input.csv, 20 s, 10 ms", str(done.returncode), text))
    oms = tools.find_tool("OMSimulator")
    if oms:
        ref = fmpy.simulate_fmu(str(fmu2), stop_time=2.0, output_interval=0.01, output=["X", "Y"])
        for mode in ("cs", "me"):
            result = work / f"oms_{mode}.csv"
            done = subprocess.run([oms, f"--mode={mode}", "--stopTime=2", "--intervals=200", f"--resultFile={result}",
                                   str(fmu3)], capture_output=True, text=True, timeout=300, env=env, cwd=work)
            if done.returncode == 0:
                run = np.genfromtxt(result, delimiter=",", names=True)
                text = f"max difference of X, Y from the FMI 2.0 FMU {max(abs(run[n][-1] - ref[n][-1]) for n in ('X', 'Y')):.1e} m (last values)"
            else:
                lines = [line for line in (done.stdout + done.stderr).splitlines() if line.startswith("error")]
                text = "failed: " + (lines[0].replace("|", "/") if lines else "exit status " + str(done.returncode))
            out.append((f"OMSimulator (built from source), `--mode={mode}`", "none but PATH (`env -i`)",
                        "default inputs (no torque: the robot slides), 2 s", str(done.returncode), text))
    out.extend(fmi3_probe_rows())
    return out


#: The scenarios of tests/fmi3_probe.c (the C master of tests/test_fmi3_guard.py).
PROBE_SCENARIOS = ("run", "setter_refused", "freed_handle", "wrong_state", "token", "state_reuse", "state_garbage",
                   "state_freed", "serialize_sizes", "deserialize_bad", "python_exception", "not_implemented",
                   "scheduled_execution", "null_instance", "null_arguments", "values_count", "latin1_string",
                   "bad_name", "no_logger", "odd_resources", "model_exchange", "threads", "reload")


def fmi3_probe_rows():
    """tests/fmi3_probe.c's scenarios through the guard and on pythonfmu3's binary alone: how
    each process ended."""
    import signal
    import test_fmi3_guard as guard_tests

    def ending(r):
        rc = r["rc"]
        if rc == "hang":
            return "hung (killed after 20 s)"
        return f"{signal.Signals(-rc).name}" if isinstance(rc, int) and rc < 0 else f"exit {rc}"

    rows = []
    for guarded in (True, False):
        ends = {name: ending(guard_tests.run(name, guarded=guarded, timeout=20)) for name in PROBE_SCENARIOS}
        clean = [n for n, e in ends.items() if e == "exit 0"]
        others = ", ".join(f"{n}: {e}" for n, e in ends.items() if e != "exit 0")
        rows.append(("C master tests/fmi3_probe.c (gcc, fmpy's FMI 3.0 headers), "
                     + ("through the guard (fmu_src/fmi3_guard.c)" if guarded else "pythonfmu3 0.3.4's binary alone"),
                     "none but PATH (`env -i`)", f"{len(PROBE_SCENARIOS)} scenarios of hostile or careless calls, "
                     "one process each", "0" if not others else "see result",
                     f"{len(clean)} of {len(ends)} ended with exit 0" + (f"; {others}" if others else "")))
    growth = {g: guard_tests.run("state_reuse_memory", guarded=g).get("growth_kb") for g in (True, False)}
    rows.append(("C master tests/fmi3_probe.c, `fmi3GetFMUState` into the same state 5000 times",
                 "none but PATH (`env -i`)", "resident memory before and after (after 500 calls to settle)", "0",
                 f"through the guard {growth[True]} KB; pythonfmu3's binary alone {growth[False]} KB"))
    return rows


def fmi3_guide_rows(work: Path):
    """Runs of WaypointGuide-fmi3.fmu with its waypoints as the Float64 array waypoint_table:
    fmpy (validation; a closed loop against the FMI 2.0 guide given them as the String) and the
    Reference-FMUs' fmusim (co-simulation, no environment; a table with a NaN)."""
    import json
    import subprocess
    import fmpy
    from fmpy.validation import validate_fmu
    from test_fmi3_guide import LOOP, POINTS, run_child
    from wcr.fmi import build
    fmu3 = build.ensure_fmi3(build.BUILD_DIR, build.FMI3_GUIDE)
    spec = next(s for s in build.FMUS if s.model_name == "WaypointGuide")
    fmu2 = build.BUILD_DIR / f"{spec.model_name}.fmu"
    fmu2 = fmu2 if build.is_current(fmu2) else build.build(spec, build.BUILD_DIR)
    text = "; ".join(f"{x!r},{y!r},{t!r}" for x, y, t in POINTS)
    out = [("fmpy 0.3 `validate_fmu` (schema and rules)", "in-process", "the guide's FMI 3.0 modelDescription.xml",
            "0", "problems: " + (", ".join(validate_fmu(str(fmu3))) or "none"))]
    r = run_child(LOOP, fmu2, fmu3, json.dumps(POINTS))
    worst = max(abs(a - b) for r2, r3 in zip(r["fmi2"], r["fmi3"]) for a, b in zip(r2[:3], r3[:3]))
    same = sum(r2[3:] == r3[3:] for r2, r3 in zip(r["fmi2"], r["fmi3"]))
    out.append(("fmpy 0.3, co-simulation, `waypoint_table` set (3 rows)", "child process",
                f"closed loop with a kinematic robot, {len(r['fmi3'])} steps of 50 ms",
                "0", f"max difference of v_cmd, psi_cmd, manoeuvre from the FMI 2.0 guide given the String "
                     f"{worst:.1e}; waypoint and flags equal in {same} of {len(r['fmi3'])} steps"))
    fmusim = tools.find_tool("fmusim")
    if fmusim:
        table = " ".join(repr(float(x)) for p in POINTS for x in p) + " 0" * (96 - 3 * len(POINTS))
        inputs = {"X": 0.1, "Y": -0.05, "psi": 0.2}
        starts = [a for n, v in inputs.items() for a in ("--start-value", n, repr(v))]
        result = work / "fmusim_guide.csv"
        done = subprocess.run([fmusim, "--interface-type", "cs", "--stop-time", "10", "--output-interval", "0.05",
                               "--start-value", "waypoint_table", table, "--start-value", "waypoint_rows",
                               str(len(POINTS)), *starts, "--output-file", str(result), str(fmu3)],
                              env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=300)
        if done.returncode == 0:
            got = np.genfromtxt(result, delimiter=",", names=True)
            ref = fmpy.simulate_fmu(str(fmu2), stop_time=10.0, output_interval=0.05,
                                    start_values={"waypoints": text, **inputs},
                                    output=["v_cmd", "psi_cmd", "manoeuvre"])
            n = min(len(got), len(ref))
            diff = max(float(np.max(np.abs(got[k][:n] - ref[k][:n]))) for k in ("v_cmd", "psi_cmd", "manoeuvre"))
            text_result = (f"max difference of v_cmd, psi_cmd, manoeuvre from the FMI 2.0 guide (fmpy, the "
                           f"String) {diff:.1e} over {n} rows")
        else:
            text_result = "failed: " + (done.stderr.strip().splitlines() or ["(no message)"])[-1]
        out.append(("Reference-FMUs 0.0.39 `fmusim --interface-type cs` (C, built from source)",
                    "none but PATH (`env -i`)", "`--start-value waypoint_table` (96 values), `waypoint_rows` 3, "
                    "constant inputs, 10 s at 50 ms", str(done.returncode), text_result))
        bad = subprocess.run([fmusim, "--interface-type", "cs", "--stop-time", "1", "--start-value", "waypoint_table",
                              table.replace("0.6", "nan", 1), "--output-file", str(work / "bad.csv"), str(fmu3)],
                             env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=300)
        said = " ".join(line.strip() for line in (bad.stdout + bad.stderr).splitlines() if "refused" in line)
        out.append(("Reference-FMUs 0.0.39 `fmusim --interface-type cs`", "none but PATH (`env -i`)",
                    "`waypoint_table` with a NaN", str(bad.returncode), f"refused: {said[:200] or '(no message)'}"))
    return out


def main_fmi3():
    with tempfile.TemporaryDirectory(prefix="wcr_interop3_") as tmp:
        _write_table("interop-fmi3", ["host", "environment", "what was run", "exit status", "result"],
                     fmi3_rows(Path(tmp)))


def main():
    fmu = ensure_robot_fmu()
    with tempfile.TemporaryDirectory(prefix="wcr_interop_") as tmp:
        if "--external" not in sys.argv[1:]:
            _write_table("interop", ["host", "environment", "what was run", "exit status", "result against fmpy"],
                         rows(fmu, Path(tmp)))
        _write_table("external-tools", ["tool", "what was run", "exit status", "result"],
                     external_tool_rows(fmu, Path(tmp)))


def main_fmi3_guide():
    with tempfile.TemporaryDirectory(prefix="wcr_interop3g_") as tmp:
        _write_table("interop-fmi3-guide", ["host", "environment", "what was run", "exit status", "result"],
                     fmi3_guide_rows(Path(tmp)))


if __name__ == "__main__":
    if "--fmi3-guide" in sys.argv[1:]:
        main_fmi3_guide()
    elif "--fmi3" in sys.argv[1:]:
        main_fmi3()
    else:
        main()
