"""Benchmarks: the FMU against what a user would otherwise pick, in one process and one run.

    python benchmarks/run.py [--repeat 7] [--quick] [--write-docs]

For each of the paper's cases (20 s): the FMU through fmpy.simulate_fmu at 1, 10 and 100 ms
communication steps; the wcr core alone at the same steps; idiomatic SciPy (solve_ivp Radau,
rtol 1e-6, NumPy right-hand side); the paper's setting (solve_ivp RK45, rtol 1e-4); and the
overhead floors at 1 ms, the pose recorded: a do-nothing FMU written directly on pythonfmu's
Fmi2Slave with the robot's variables (benchmarks/plain_null_slave.py, built here: the floor of
any pythonfmu FMU) and the adapter's twin of it (fmu_src/wcr_null_slave.py: the same table on
TableSlave, the C guard, the self-loading binary); their difference is the adapter's own cost.
At 10 ms, all outputs recorded, the plain floor and a do-nothing FMU written in C with the robot's
variables (benchmarks/c_null_fmu.c, compiled here against fmpy's FMI 2.0 headers; skipped, with
the reason, where there is no C compiler): fmpy's own floor for any FMU of that interface.
Each controller FMU is measured against a plain floor with its own variables. Times are medians of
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
from wcr.fmi.build import FMUS, NULL_FMU, build  # noqa: E402
from wcr.fmi.runner import case_input, ensure_robot_fmu  # noqa: E402
from wcr.solver.simulation import column, simulate_case  # noqa: E402
from wcr.solver.solvers import default_solver  # noqa: E402

INTERVALS = (0.001, 0.01, 0.1)
FLOOR_INTERVAL = 0.001           # the do-nothing FMU runs at the shortest step only
#: At 1 ms the FMUs compared with the floors record the pose only (issue 28's measurement): with
#: all 36 outputs recorded, pythonfmu's own getReal (a Python call per value) would dominate the
#: plain floor and hide what a step costs.
POSE = ["X", "Y", "psi"]
TARGETS = {  # name: (description, limit)
    "fmu100_vs_scipy": ("FMU at 100 ms / idiomatic SciPy", 0.15),
    "fmu10_vs_scipy": ("FMU at 10 ms / idiomatic SciPy", 0.3),
    "fmu1_vs_plain": ("FMU at 1 ms / plain pythonfmu do-nothing FMU at 1 ms (pose recorded)", 1.3),
    "fmu1_vs_floor": ("FMU at 1 ms / adapter's do-nothing twin at 1 ms (pose recorded)", 1.25),
    "fmu100_vs_paper": ("FMU at 100 ms / paper's RK45 setting", 0.01),
}
#: Ratios printed with the targets' but without a target of their own: what bounds one. At 10 ms
#: fmpy's loop (input interpolation, recording all outputs) is most of the FMU's time; the plain
#: do-nothing FMU under the same loop says how low any pythonfmu FMU can go there, the C
#: do-nothing FMU (benchmarks/c_null_fmu.c, the robot's variables) how low any FMU can go.
INFO = {  # name: description
    "plain10_vs_scipy": "plain pythonfmu do-nothing FMU at 10 ms / idiomatic SciPy (all outputs recorded)",
    "fmu10_vs_plain10": "FMU at 10 ms / plain pythonfmu do-nothing FMU at 10 ms",
    "c10_vs_scipy": "C do-nothing FMU at 10 ms / idiomatic SciPy (all outputs recorded)",
    "fmu10_vs_c10": "FMU at 10 ms / C do-nothing FMU at 10 ms",
}
CONTROLLER_TARGET = 1.5     # each controller FMU per 1 ms step / plain do-nothing FMU with its variables
#: The project's master (wcr.cosim.master, Jacobi) / OSP libcosim on the same SSP: the waypoint
#: mission (robot and three controller FMUs) at a 1 ms step, MASTER_STOP s simulated, in rounds
#: that alternate the two.
MASTER_TARGET = 0.5
MASTER_STOP = 10.0
MASTER_STEP = 0.001
START_TARGETS = {  # name: (description, limit); Case 1 at 10 ms through the fmpy command line
    "first_run_s": ("first run on empty caches, new process [s]", 3.0),
    "new_process_vs_floor": ("new process / do-nothing FMU's new process", 1.5),
    "ecos_step_vs_floor": ("per step at 1 ms in Ecos, nothing read between steps / plain pythonfmu do-nothing FMU's", 1.5),
    "ecos_read_step_vs_floor": ("per step at 1 ms in Ecos, its CSV writer reading X, Y, psi at every step / "
                                "plain pythonfmu do-nothing FMU's", 1.5),
}


PLAIN_SCRIPT = ROOT / "benchmarks" / "plain_null_slave.py"
C_SOURCE = ROOT / "benchmarks" / "c_null_fmu.c"
_DEFAULT_START = {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}


def plain_null_fmu(variables, model_name: str, dest: Path) -> Path:
    """Build the floor: a do-nothing FMU on plain pythonfmu (benchmarks/plain_null_slave.py) with
    ``variables`` (a variable table of wcr/fmi/variables.py, value references in its order),
    named ``model_name``, into the folder ``dest``; returns the FMU's path."""
    import subprocess
    rows = tuple((v.name, v.type, v.causality, v.variability,
                  v.start if v.start is not None else _DEFAULT_START[v.type]) for v in variables)
    script = PLAIN_SCRIPT.read_text()
    for old, new in (("\nVARIABLES = ()\n", f"\nVARIABLES = {rows!r}\n"),
                     ("class WallClimbingRobotPlain(", f"class {model_name}(")):
        if old not in script:
            raise RuntimeError(f"{PLAIN_SCRIPT} must contain {old.strip()!r}")
        script = script.replace(old, new)
    # one module name per FMU: pythonfmu imports the slave's module by its name, once per process
    staged = Path(tempfile.mkdtemp(prefix="wcr_plain_")) / f"plain_{model_name.lower()}.py"
    staged.write_text(script)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(staged), "-d", str(dest)],
                   check=True, capture_output=True)
    return Path(dest) / f"{model_name}.fmu"


def c_null_fmu(spec, dest: Path):
    """Build the C floor: a do-nothing FMU written in C (benchmarks/c_null_fmu.c) with the
    variables of ``spec`` (an FmuSpec of wcr/fmi/build.py; value reference = index in its table,
    as pythonfmu numbers them), named ``<model>C``, compiled with the system's C compiler against
    fmpy's FMI 2.0 headers into the folder ``dest``. Its modelDescription.xml is written from the
    same table and completed by the robot's own build step (build.complete_model_description:
    units, ranges, ModelStructure, DefaultExperiment), so it describes the interface as the
    robot's does. Returns (the FMU's path, None), or (None, why it could not be built)."""
    import dataclasses
    import json
    import subprocess
    import zipfile
    from xml.sax.saxutils import quoteattr
    from wcr.fmi.build import c_compiler, complete_model_description, fmi2_headers
    cc, headers = c_compiler(), fmi2_headers()
    if cc is None or headers is None:
        return None, "no C compiler (cc or gcc) or no FMI 2.0 headers (fmpy's c-code)"
    name = f"{spec.model_name}C"
    work = Path(tempfile.mkdtemp(prefix="wcr_cnull_", dir=dest))
    variables = spec.variables
    starts = [v.start if v.start is not None else _DEFAULT_START[v.type] for v in variables]
    reals = ", ".join(repr(float(s)) if v.type == "Real" else "0.0" for v, s in zip(variables, starts))
    booleans = ", ".join(str(int(bool(s))) if v.type == "Boolean" else "0" for v, s in zip(variables, starts))
    # a JSON string of ASCII text is a valid C string literal
    strings = ", ".join(json.dumps(str(s), ensure_ascii=True) if v.type == "String" else '""'
                        for v, s in zip(variables, starts))
    (work / "variables.h").write_text(
        f"#define N_VARIABLES {len(variables)}\n"
        f"static const double START_REAL[N_VARIABLES] = {{{reals}}};\n"
        f"static const int START_BOOLEAN[N_VARIABLES] = {{{booleans}}};\n"
        f"static const char *const START_STRING[N_VARIABLES] = {{{strings}}};\n")
    library = work / f"{name}.so"
    try:
        subprocess.run([cc, "-shared", "-fPIC", "-O2", f"-I{headers}", f"-I{work}", "-o", str(library),
                        str(C_SOURCE)], check=True, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f"{C_SOURCE.name} did not compile: {getattr(exc, 'stderr', '') or exc}"

    def start_attribute(v, s):
        if v.initial == "calculated":
            return ""
        text = ("true" if s else "false") if v.type == "Boolean" else s if v.type == "String" else repr(s)
        return f" start={quoteattr(str(text))}"
    scalars = "\n".join(
        f'    <ScalarVariable name={quoteattr(v.name)} valueReference="{vr}" description={quoteattr(v.description)} '
        f'causality="{v.causality}" variability="{v.variability}"'
        + (f' initial="{v.initial}"' if v.initial else "")
        + f"><{v.type}{start_attribute(v, s)}/></ScalarVariable>"
        for vr, (v, s) in enumerate(zip(variables, starts)))
    xml = (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{name}" '
           f'guid="{{c-null-{name}}}" description="A do-nothing FMU in C with the variables of {spec.model_name}: '
           f'a benchmark floor" generationTool="wcr benchmarks/run.py" variableNamingConvention="structured" '
           f'numberOfEventIndicators="0">\n  <CoSimulation modelIdentifier="{name}" '
           f'canHandleVariableCommunicationStepSize="true"/>\n  <ModelVariables>\n{scalars}\n  </ModelVariables>\n'
           f'  <ModelStructure/>\n</fmiModelDescription>\n')
    fmu = Path(dest) / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_STORED) as z:
        z.writestr("modelDescription.xml", xml)
        z.write(library, f"binaries/linux64/{name}.so")
    complete_model_description(fmu, dataclasses.replace(spec, model_name=name))
    return fmu, None


FIXED_PARTS = ("parse", "unpack", "instantiate", "free", "delete")


def fixed_costs(fmus: dict, repeat: int) -> dict:
    """fmpy.simulate_fmu's cost per run that does not depend on the run's length, for each FMU of
    ``fmus`` ({label: path}), as simulate_fmu makes it: parsing and validating
    modelDescription.xml, unpacking (resources and binaries), instantiating, freeing the
    instance, deleting the folder; in ``repeat`` rounds (each FMU once per round, after one run
    that loads it). {label: {part: best seconds over the rounds, "total": best total}}."""
    import shutil
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    def once(path):
        t = [time.perf_counter()]
        md = read_model_description(path, validate=True)
        t.append(time.perf_counter())
        folder = extract(path, include=lambda n: n.startswith(("resources", "binaries/")))
        t.append(time.perf_counter())
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="fixed")
        fmu.instantiate()
        t.append(time.perf_counter())
        fmu.freeInstance()
        t.append(time.perf_counter())
        shutil.rmtree(folder, ignore_errors=True)
        t.append(time.perf_counter())
        return [b - a for a, b in zip(t, t[1:])]
    for path in fmus.values():
        once(path)
    times = {label: [] for label in fmus}
    for _ in range(repeat):
        for label, path in fmus.items():
            times[label].append(once(path))
    return {label: {**{part: min(run[i] for run in runs) for i, part in enumerate(FIXED_PARTS)},
                    "total": min(sum(run) for run in runs)} for label, runs in times.items()}


CALL_KINDS = ("setReal", "doStep", "getReal", "step")


def per_call(fmus: dict, repeat: int, calls: int = 400) -> dict:
    """CPU time per call through fmpy's FMU2Slave (ctypes), as fmpy.simulate_fmu makes them at a
    10 ms step, for each FMU of ``fmus`` ({label: path}) after its initialisation: setReal of the
    five inputs the table sets (Case 1's values, unchanged), doStep of 10 ms, getReal of every Real
    output (what the recorder reads), and the three in a row ("step": setReal, doStep, getReal,
    as at each step of a run). ``calls`` of each per round, ``repeat`` rounds, each FMU once per
    round; the CPU time of this thread (time.thread_time: on shared cores less disturbed than
    wall time by other processes). {label: {kind: median seconds per call}}."""
    import shutil
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    u = list(CASES[1].inputs_at(0.0)[:5])
    slaves = {}
    for label, path in fmus.items():
        md = read_model_description(path)
        folder = extract(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=label)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        by_name = {v.name: v.valueReference for v in md.modelVariables}
        inputs = [by_name[name] for name in ("u_r1", "u_r2", "u_r3", "u_r4", "F_a")]
        outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        slaves[label] = [fmu, inputs, outputs, 0.0, folder]
    times = {label: {kind: [] for kind in CALL_KINDS} for label in fmus}
    try:
        for _ in range(repeat):
            for label, entry in slaves.items():
                fmu, inputs, outputs, t, _ = entry
                t0 = time.thread_time()
                for _ in range(calls):
                    fmu.setReal(inputs, u)
                t1 = time.thread_time()
                for _ in range(calls):
                    fmu.doStep(t, 0.01)
                    t += 0.01
                t2 = time.thread_time()
                for _ in range(calls):
                    fmu.getReal(outputs)
                t3 = time.thread_time()
                for _ in range(calls):
                    fmu.setReal(inputs, u)
                    fmu.doStep(t, 0.01)
                    t += 0.01
                    fmu.getReal(outputs)
                t4 = time.thread_time()
                entry[3] = t
                for kind, (a, b) in zip(CALL_KINDS, ((t0, t1), (t1, t2), (t2, t3), (t3, t4))):
                    times[label][kind].append((b - a) / calls)
    finally:
        for fmu, _, _, _, folder in slaves.values():
            fmu.terminate()
            fmu.freeInstance()
            shutil.rmtree(folder, ignore_errors=True)
    return {label: {kind: statistics.median(v) for kind, v in kinds.items()} for label, kinds in times.items()}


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


def paired_difference(times, a, b):
    """Median over the rounds of a's time minus b's time in the same round."""
    return statistics.median(x - y for x, y in zip(times[a], times[b]))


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
import os, statistics, sys, tempfile, time
from ecospy import EcosSimulation, EcosSimulationStructure
steps, repeat = int(sys.argv[1]), int(sys.argv[2])
# robot, null, plain: nothing read between steps; robot_read, plain_read: Ecos's CSV writer (C++)
# reads the pose at every step, as a master that records or connects it does
names = ("robot", "null", "plain", "robot_read", "plain_read")
fmus = dict(zip(names, sys.argv[3:6] + [sys.argv[3], sys.argv[5]]))
out = tempfile.mkdtemp(prefix="wcr_bench_ecos_")
sims = {}
for name in names:
    structure = EcosSimulationStructure()
    structure.add_model("m", fmus[name])
    sims[name] = sim = EcosSimulation(structure=structure, step_size=0.001)
    for variable, value in zip(("u_r1", "u_r2", "u_r3", "u_r4", "F_a"), sys.argv[6:11]):
        sim.set_real("m::" + variable, float(value))
    if name.endswith("_read"):
        sim.add_csv_writer(os.path.join(out, name + ".csv"), identifiers=["m::X", "m::Y", "m::psi"])
    sim.init()
    sim.step(10)
times = {name: [] for name in names}
for _ in range(repeat):
    for name in names:
        t0 = time.perf_counter()
        sims[name].step(steps)
        times[name].append((time.perf_counter() - t0) / steps)
print(" ".join(",".join(repr(t) for t in times[name]) for name in names), flush=True)
import shutil
shutil.rmtree(out, ignore_errors=True)
os._exit(0)
"""


def ecos_per_step(robot: str, null: str, plain: str, repeat: int, steps: int = 5000):
    """Seconds per 1 ms step of each FMU in Ecos (in process, a child of its own), in rounds:
    (robot's times, the adapter twin's, the plain floor's, and the robot's and the plain floor's
    with Ecos's CSV writer reading X, Y, psi at every step), or None where ecospy cannot be
    loaded."""
    import subprocess
    u = CASES[1].inputs_at(0.0)
    done = subprocess.run([sys.executable, "-c", _ECOS, str(steps), str(repeat), robot, null, plain,
                           *map(repr, u)], capture_output=True, text=True)
    if done.returncode != 0:
        print(f"Ecos not measured: {done.stderr.strip().splitlines()[-1:]}")
        return None
    return tuple([float(t) for t in column.split(",")] for column in done.stdout.split())


def starts(robot: str, null: str, plain: str, repeat: int) -> dict:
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
    ecos = ecos_per_step(robot, null, plain, repeat)
    row = {"first_s": statistics.median(times["first"]), "first_max": max(times["first"]),
           "first_min": min(times["first"]),
           "robot_s": statistics.median(times["robot"]), "null_s": statistics.median(times["null"]),
           "ratios": {"first_run_s": max(times["first"]),
                      "new_process_vs_floor": paired_ratio(times, "robot", "null")}}
    row["spread"] = {"first_run_s": (min(times["first"]), max(times["first"])),
                     "new_process_vs_floor": _ratio_range(times, "robot", "null")}
    if ecos is not None:
        times["ecos_robot"], times["ecos_null"], times["ecos_plain"], times["ecos_robot_read"], \
            times["ecos_plain_read"] = ecos
        row["ecos_robot_read_us"] = statistics.median(ecos[3]) * 1e6
        row["ecos_plain_read_us"] = statistics.median(ecos[4]) * 1e6
        row["ratios"]["ecos_read_step_vs_floor"] = paired_ratio(times, "ecos_robot_read", "ecos_plain_read")
        row["spread"]["ecos_read_step_vs_floor"] = _ratio_range(times, "ecos_robot_read", "ecos_plain_read")
        row["ecos_robot_us"] = statistics.median(ecos[0]) * 1e6
        row["ecos_null_us"] = statistics.median(ecos[1]) * 1e6
        row["ecos_plain_us"] = statistics.median(ecos[2]) * 1e6
        row["ecos_adapter_us"] = paired_difference(times, "ecos_null", "ecos_plain") * 1e6
        row["ratios"]["ecos_step_vs_floor"] = paired_ratio(times, "ecos_robot", "ecos_plain")
        row["spread"]["ecos_step_vs_floor"] = _ratio_range(times, "ecos_robot", "ecos_plain")
        row["ecos_vs_twin"] = paired_ratio(times, "ecos_robot", "ecos_null")
    print("start: " + ", ".join(f"{k} {v:.4g}" for k, v in row.items() if isinstance(v, float))
          + ", " + ", ".join(f"{k} {v:.3f}" for k, v in row["ratios"].items()), flush=True)
    return row


def _ratio_range(times, a, b):
    ratios = [x / y for x, y in zip(times[a], times[b])]
    return min(ratios), max(ratios)


def floors(folder: Path) -> dict:
    """The do-nothing FMUs, built into ``folder``: the adapter's twin of the robot
    (fmu_src/wcr_null_slave.py), the plain pythonfmu floors with the variables of the robot
    and of each controller (benchmarks/plain_null_slave.py) and the C floor with the robot's
    (benchmarks/c_null_fmu.c; "c" is None where it cannot be built, "c_missing" says why)."""
    out = {"null": str(build(NULL_FMU, folder)),
           "plain": str(plain_null_fmu(NULL_FMU.variables, "WallClimbingRobotPlain", folder))}
    c, out["c_missing"] = c_null_fmu(FMUS[0], folder)
    out["c"] = None if c is None else str(c)
    if c is None:
        print(f"the C do-nothing FMU is not measured: {out['c_missing']}")
    for spec in FMUS[1:]:
        out[spec.model_name] = str(plain_null_fmu(spec.variables, f"{spec.model_name}Plain", folder))
    return out


PARTS = ("start", "controllers", "masters", "cases")


def run(repeat: int, quick: bool, parts=PARTS):
    """The measurements of ``parts`` (all for the docs; fewer to look at one quickly)."""
    robot = str(ensure_robot_fmu())
    built = floors(Path(tempfile.mkdtemp(prefix="wcr_bench_")))
    null, plain, c_floor = built["null"], built["plain"], built["c"]
    launch = starts(robot, null, plain, repeat) if "start" in parts else {"ratios": {}, "spread": {}}
    launch["c_missing"] = built["c_missing"]
    if "controllers" in parts:
        launch["controllers"] = controllers(built, repeat)
    if "masters" in parts:
        launch["masters"] = masters(repeat)
    if "cases" in parts:            # what a run at 10 ms costs besides its steps, and per step
        overheads = {"robot": robot, "plain": plain, **({"c": c_floor} if c_floor is not None else {})}
        launch["fixed"] = fixed_costs(overheads, repeat)
        launch["calls"] = per_call(overheads, repeat)
        for label in overheads:
            print(f"{label}: fixed " + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in launch["fixed"][label].items())
                  + "; per call " + ", ".join(f"{k} {v * 1e6:.2f} us" for k, v in launch["calls"][label].items()),
                  flush=True)
    rows = {}
    for n, case in (CASES.items() if "cases" in parts else ()):
        # The reference comes from SciPy's Radau (not the compiled one being measured).
        ref = simulate_case(case, 0.5, rtol=1e-10, solver="scipy-radau")
        reference = [column(ref, name)[-1] for name in ("X", "Y", "psi")]
        inp = case_input(case)
        start = {"psi_start": case.psi0}
        fmpy.simulate_fmu(robot, stop_time=0.1, output_interval=0.1)     # this process's first load
        fmpy.simulate_fmu(null, stop_time=0.1, output_interval=0.1)
        fmpy.simulate_fmu(plain, stop_time=0.1, output_interval=0.1)
        if c_floor is not None:
            fmpy.simulate_fmu(c_floor, stop_time=0.1, output_interval=0.1)
        functions = {}
        for h in INTERVALS:
            functions[f"fmu_{h}"] = partial(fmpy.simulate_fmu, robot, stop_time=20, output_interval=h,
                                            input=inp, start_values=start)
            if h == FLOOR_INTERVAL:       # right after the FMU it is compared with, the pose recorded
                functions["fmu_pose_0.001"] = partial(fmpy.simulate_fmu, robot, stop_time=20, output=POSE,
                                                      output_interval=h, input=inp, start_values=start)
                functions["floor_0.001"] = partial(fmpy.simulate_fmu, null, stop_time=20, output=POSE,
                                                   output_interval=FLOOR_INTERVAL, input=inp)
                functions["plain_0.001"] = partial(fmpy.simulate_fmu, plain, stop_time=20, output=POSE,
                                                   output_interval=FLOOR_INTERVAL, input=inp)
            if h == 0.01:                 # fmpy's own floor at 10 ms, all outputs recorded (INFO)
                functions["plain_0.01"] = partial(fmpy.simulate_fmu, plain, stop_time=20, output_interval=h,
                                                  input=inp)
                if c_floor is not None:   # any FMU's floor there: the same inputs and start values
                    functions["c_0.01"] = partial(fmpy.simulate_fmu, c_floor, stop_time=20, output_interval=h,
                                                  input=inp, start_values=start)
            functions[f"core_{h}"] = partial(simulate_case, case, h)
        functions["scipy"] = partial(solve_case, case, "Radau", 1e-6)
        times, results = rounds(functions, repeat)
        row = rows[n] = {name: statistics.median(t) for name, t in times.items()}
        pairs = {"fmu100_vs_scipy": ("fmu_0.1", "scipy"), "fmu10_vs_scipy": ("fmu_0.01", "scipy"),
                 "fmu1_vs_plain": ("fmu_pose_0.001", "plain_0.001"),
                 "fmu1_vs_floor": ("fmu_pose_0.001", "floor_0.001")}
        row["ratios"] = {k: paired_ratio(times, a, b) for k, (a, b) in pairs.items()}
        row["spread"] = {k: _ratio_range(times, a, b) for k, (a, b) in pairs.items()}
        info = {"plain10_vs_scipy": ("plain_0.01", "scipy"), "fmu10_vs_plain10": ("fmu_0.01", "plain_0.01")}
        if c_floor is not None:
            info.update(c10_vs_scipy=("c_0.01", "scipy"), fmu10_vs_c10=("fmu_0.01", "c_0.01"))
        row["info"] = {k: paired_ratio(times, a, b) for k, (a, b) in info.items()}
        row["spread"].update({k: _ratio_range(times, a, b) for k, (a, b) in info.items()})
        row["time_range"] = {k: (min(t), max(t)) for k, t in times.items()}
        steps = round(20 / FLOOR_INTERVAL)          # the adapter's own cost, and the robot's, per step
        row["adapter_us"] = paired_difference(times, "floor_0.001", "plain_0.001") / steps * 1e6
        row["robot_over_plain_us"] = paired_difference(times, "fmu_pose_0.001", "plain_0.001") / steps * 1e6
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
              + ", " + ", ".join(f"{k} {v:.3f}" for k, v in {**row["ratios"], **row["info"]}.items()), flush=True)
    return rows, launch


def run_libcosim(ssp, stop_time: float, step: float) -> None:
    """The SSP in OSP libcosim (libcosimpy, in process), as a user runs it: from_ssp_file,
    a last-value observer, simulate_until."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=int(round(step * 1e9)))
    execution.add_observer(CosimObserver.create_last_value())
    if not execution.simulate_until(int(round(stop_time * 1e9))):
        raise RuntimeError("libcosim stopped early (see its log)")


def masters(repeat: int, stop: float = MASTER_STOP, step: float = MASTER_STEP) -> dict | None:
    """The project's master against libcosim on the waypoint mission's SSP (issue 26): wall time
    of each, in rounds alternating the two, the master recording the mission's signals
    (mission.RECORD) with Jacobi (libcosim's algorithm) and with Gauss-Seidel; then the master's
    own time per step, all but the FMUs' calls (benchmarks/master_step.py). None where
    libcosimpy cannot be imported."""
    try:
        import libcosimpy  # noqa: F401
    except ImportError as exc:
        print(f"master vs libcosim not measured: {exc}")
        return None
    import master_step
    from wcr.cosim import master, mission
    ssp = mission.write()
    record = list(mission.RECORD)
    functions = {"master": partial(master.simulate, ssp, stop, step, "jacobi", record=record),
                 "master_gs": partial(master.simulate, ssp, stop, step, "gauss-seidel", record=record),
                 "libcosim": partial(run_libcosim, ssp, stop, step)}
    for name, fn in (("master", master.simulate), ("libcosim", run_libcosim)):   # loaded once
        fn(ssp, 0.1, step)
    times, _ = rounds(functions, repeat)
    out = {"stop": stop, "step": step, "rounds": repeat,
           "ratio": paired_ratio(times, "master", "libcosim"),
           "spread": _ratio_range(times, "master", "libcosim"),
           "ratio_gs": paired_ratio(times, "master_gs", "libcosim"),
           "spread_gs": _ratio_range(times, "master_gs", "libcosim"),
           **{f"{name}_s": statistics.median(t) for name, t in times.items()}}
    steps = round(3.0 / step)
    for algorithm, key in (("jacobi", "own"), ("gauss-seidel", "own_gs")):
        best = min((master_step.measure(ssp, steps, step, algorithm) for _ in range(3)), key=lambda r: r[2] - r[3])
        wall, inside, cpu, cpu_inside, calls = best
        out[key] = {"wall_us": wall * 1e6, "own_wall_us": (wall - inside) * 1e6, "cpu_us": cpu * 1e6,
                    "own_cpu_us": (cpu - cpu_inside) * 1e6, "calls": calls}
    print("masters: " + ", ".join(f"{k} {v:.4g}" for k, v in out.items() if isinstance(v, float)), flush=True)
    return out


def controller_input(variables, stop):
    """An input table that sets a new value of every Real input of ``variables`` at each step:
    each one ramps from 0 to 0.01 within its range (the measured normal forces from 10 to 20 N):
    the guide then starts at the pose (0, 0, 0), from which its mission can be driven (from a
    pose it cannot drive from it refuses the first step and the run ends there)."""
    import numpy as np
    inputs = [v for v in variables if v.causality == "input" and v.type == "Real"]
    t = np.linspace(0.0, stop, 11)
    table = np.zeros(len(t), dtype=[("time", np.float64)] + [(v.name, np.float64) for v in inputs])
    table["time"] = t
    for v in inputs:
        low, high = (10.0, 20.0) if v.name.startswith("F_N") else (max(v.range[0], 0.0), min(v.range[1], 0.01))
        table[v.name] = np.linspace(low, high, len(t))
    return table


def controllers(built: dict, repeat: int, stop: float = 10.0) -> dict:
    """Each controller FMU against the plain do-nothing FMU with its variables: fmpy.simulate_fmu,
    10 s at 1 ms, all outputs recorded, every input new at each step (controller_input); in
    rounds. {model: (ratio, (low, high), controller's us per step, floor's us per step)}."""
    from wcr.fmi.build import BUILD_DIR, is_current
    out = {}
    for spec in FMUS[1:]:
        fmu = BUILD_DIR / f"{spec.model_name}.fmu"
        if not is_current(fmu):
            build(spec, BUILD_DIR)
        inp = controller_input(spec.variables, stop)
        functions = {name: partial(fmpy.simulate_fmu, str(path), stop_time=stop, output_interval=0.001, input=inp)
                     for name, path in (("fmu", fmu), ("plain", built[spec.model_name]))}
        for fn in functions.values():
            fn()                                    # loaded once before the rounds
        times, _ = rounds(functions, repeat)
        steps = round(stop / 0.001)
        out[spec.model_name] = (paired_ratio(times, "fmu", "plain"), _ratio_range(times, "fmu", "plain"),
                                statistics.median(times["fmu"]) / steps * 1e6,
                                statistics.median(times["plain"]) / steps * 1e6)
        print(f"{spec.model_name}: {out[spec.model_name][0]:.3f} of its plain floor", flush=True)
    return out


def ratios(rows):
    return {n: r["ratios"] for n, r in rows.items()}


def table(rows, rat, start, load, repeat):
    """The text of a full run for docs/performance.md: the cases (between their own markers, which
    `--only cases --write-docs` rewrites alone) and the other parts."""
    return ("<!-- benchmark-cases:begin -->\n" + cases_table(rows, rat, start, load, repeat)
            + "\n<!-- benchmark-cases:end -->\n\n" + other_tables(start))


def cases_table(rows, rat, start, load, repeat):
    """The paper's cases: times, errors, ratios and floors, with the run's load and the case
    targets missed."""
    lines = [f"Solver: {default_solver()}. Load average before and after the run: {load} (2 cores, "
             f"shared), {repeat} rounds. Times in seconds (median of the rounds, after one run that loads the "
             "compiled model); ratios are medians of the ratios within each round of runs, with "
             "their range over the rounds; pose error in m against SciPy's Radau at rtol 1e-10.", "",
             "| case | FMU 1 ms | FMU 10 ms | FMU 100 ms | core 1 ms | core 100 ms | FMU 1 ms, pose | adapter twin 1 ms, pose | plain pythonfmu 1 ms, pose | plain pythonfmu 10 ms | C do-nothing 10 ms | SciPy Radau 1e-6 | paper RK45 1e-4 (steps) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for n, r in rows.items():
        paper = f"{r['paper']:.2f} ({r['paper_steps']})" if "paper" in r else "-"
        c10 = f"{r['c_0.01']:.3f}" if "c_0.01" in r else "-"
        lines.append(f"| {n} | {r['fmu_0.001']:.3f} | {r['fmu_0.01']:.3f} | {r['fmu_0.1']:.3f} | {r['core_0.001']:.3f} | "
                     f"{r['core_0.1']:.3f} | {r['fmu_pose_0.001']:.3f} | {r['floor_0.001']:.3f} | {r['plain_0.001']:.3f} | "
                     f"{r['plain_0.01']:.3f} | {c10} | {r['scipy']:.3f} ({r['scipy_steps']} steps) | {paper} |")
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
    for key, label in INFO.items():
        cells = [f"{rows[n]['info'][key]:.3f} ({rows[n]['spread'][key][0]:.3f}-{rows[n]['spread'][key][1]:.3f})"
                 if key in rows[n].get("info", {}) else "-" for n in rows]
        lines.append(f"| {label} | - | " + " | ".join(cells) + " |")
    lines += ["", "Floors: *plain pythonfmu* is a do-nothing FMU written directly on pythonfmu's Fmi2Slave "
              "with the robot's variables (`benchmarks/plain_null_slave.py`, built by the benchmark): "
              "what any pythonfmu FMU costs under the master. The *adapter twin* "
              "(`fmu_src/wcr_null_slave.py`) is the same do-nothing model on this project's adapter "
              "(TableSlave, the C guard, the self-loading binary). At 1 ms the FMU and both floors "
              "record X, Y and psi. The adapter's own cost per 1 ms step (twin minus plain, median of "
              "the rounds' differences): " + ", ".join(f"case {n} {r['adapter_us']:.2f} us" for n, r in rows.items())
              + (f"; in Ecos {start['ecos_adapter_us']:.2f} us" if "ecos_adapter_us" in start else "")
              + ". The robot's cost over the plain floor per 1 ms step: "
              + ", ".join(f"case {n} {r['robot_over_plain_us']:.2f} us" for n, r in rows.items()) + "."]
    lines += ["", "At 10 ms (all outputs recorded, the same inputs): the *C do-nothing FMU* "
              "(`benchmarks/c_null_fmu.c`, built by the benchmark) has the robot's variables and "
              "modelDescription.xml (written from the same table by the robot's build step: units, ranges, "
              "ModelStructure) and no Python at all: fmpy's own cost per "
              "run and per step (unpacking, parsing, its loop, ctypes, recording) with any FMU of this "
              "interface, in any language. *C do-nothing FMU at 10 ms / idiomatic SciPy* is then the "
              "lowest ratio any FMU can reach under fmpy.simulate_fmu here, and *FMU at 10 ms / C "
              "do-nothing FMU at 10 ms* what the robot (pythonfmu, its Python, its physics, its "
              "packaging) costs on top of it."
              + ("" if start.get("c_missing") is None else f" Not measured in this run: {start['c_missing']}.")]
    lines += ["", *overhead_lines(start, repeat)]
    missed = missed_targets(rat, {"ratios": {}})
    lines += ["", "Case targets missed in this run: " + ("; ".join(missed) if missed else "none") + "."]
    return "\n".join(lines)


def overhead_lines(start, repeat) -> list:
    """The table of fixed_costs and per_call (in ``start``)."""
    if "fixed" not in start:
        return []
    names = {"robot": "the robot FMU", "plain": "plain pythonfmu do-nothing", "c": "C do-nothing"}
    lines = ["What fmpy.simulate_fmu costs besides the steps, per run (`fixed_costs`: parsing and validating "
             "modelDescription.xml, unpacking, instantiating, freeing, deleting the folder; in process, the "
             f"best of {repeat} alternating rounds, wall time), and per call at a 10 ms step (`per_call`: "
             "through fmpy's ctypes layer, Case 1's five inputs set unchanged, all Real outputs read; CPU time "
             f"of the thread, median of {repeat} rounds of 400 calls each):", "",
             "| FMU | parse [ms] | unpack [ms] | instantiate [ms] | free [ms] | delete [ms] | per run [ms] | "
             "setReal [us] | doStep [us] | getReal [us] | a step: setReal, doStep, getReal [us] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, fixed in start["fixed"].items():
        calls = start["calls"][label]
        lines.append(f"| {names[label]} | " + " | ".join(f"{fixed[p] * 1e3:.2f}" for p in (*FIXED_PARTS, "total"))
                     + " | " + " | ".join(f"{calls[k] * 1e6:.2f}" for k in CALL_KINDS) + " |")
    return lines


def other_tables(start):
    """The start, the controllers and the masters."""
    lines = ["As a user meets it, Case 1 at 10 ms through the `fmpy simulate` command line, each run "
              f"a new process (the do-nothing FMU: {start['null_s']:.2f} s; the robot's with warm caches: "
              f"{start['robot_s']:.2f} s; on empty caches: {start['first_s']:.2f} s, "
              f"{start['first_min']:.2f}-{start['first_max']:.2f} s), and per step at 1 ms in Ecos "
              "(in process) " + (f"(the robot {start['ecos_robot_us']:.2f} us, the plain floor "
                                 f"{start['ecos_plain_us']:.2f} us, the adapter twin {start['ecos_null_us']:.2f} us; "
                                 f"the robot / the twin {start['ecos_vs_twin']:.3f}; with Ecos's CSV writer "
                                 f"reading X, Y, psi at every step the robot {start['ecos_robot_read_us']:.2f} us "
                                 f"and the plain floor {start['ecos_plain_read_us']:.2f} us. Without reads most "
                                 "of the robot's steps only move time and the guard makes them in C; a read "
                                 "makes the FMU catch up in Python)"
                                 if "ecos_robot_us" in start else "(not measured: ecospy missing)") + ":", "",
              "| measure | target | value (range over the rounds) |", "|---|---|---|"]
    for key, (label, limit) in START_TARGETS.items():
        v = start["ratios"].get(key)
        low, high = start["spread"].get(key, (None, None))
        value = "-" if v is None else f"{v:.3f} {_verdict(v, limit)} ({low:.3f}-{high:.3f})"
        lines.append(f"| {label} | <= {limit} | {value} |")
    lines.append("")
    lines.append("The first run's target holds for its slowest round; the ratios are medians.")
    lines += ["", "The controller FMUs per 1 ms step in fmpy (simulate_fmu, 10 s, all outputs recorded, every "
              "input ramped so that each step sets new values) against a plain pythonfmu do-nothing FMU "
              "with the same variables:", "",
              "| FMU | target | FMU / plain floor (range) | FMU us per step | floor us per step |", "|---|---|---|---|---|"]
    for model, (ratio, (low, high), us, floor_us) in start.get("controllers", {}).items():
        lines.append(f"| {model} | <= {CONTROLLER_TARGET} | {ratio:.3f} {_verdict(ratio, CONTROLLER_TARGET)} "
                     f"({low:.3f}-{high:.3f}) | {us:.1f} | {floor_us:.1f} |")
    lines += ["", *master_lines(start.get("masters"))]
    missed = missed_targets({}, start)
    lines += ["", "Other targets missed in this run: " + ("; ".join(missed) if missed else "none") + "."]
    return "\n".join(lines)


def master_lines(m) -> list:
    """The table of the project's master against libcosim (masters())."""
    if m is None:
        return ["The project's master against OSP libcosim: not measured (libcosimpy missing)."]
    own, own_gs = m["own"], m["own_gs"]
    return [f"The project's master (`wcr.cosim.master`) against OSP libcosim (libcosimpy, in process) on the "
            f"same SSP: the waypoint mission (robot and three controller FMUs), {m['stop']:g} s simulated at a "
            f"{1000 * m['step']:g} ms step, {m['rounds']} rounds alternating the two (the master recording the "
            "mission's signals; libcosim with a last-value observer); wall times are medians, the ratio the "
            "median of the rounds' ratios (range):", "",
            "| measure | target | value (range over the rounds) |", "|---|---|---|",
            f"| master (Jacobi) / libcosim, wall time | <= {MASTER_TARGET} | {m['ratio']:.3f} "
            f"{_verdict(m['ratio'], MASTER_TARGET)} ({m['spread'][0]:.3f}-{m['spread'][1]:.3f}) |",
            f"| master (Gauss-Seidel) / libcosim, wall time | - | {m['ratio_gs']:.3f} "
            f"({m['spread_gs'][0]:.3f}-{m['spread_gs'][1]:.3f}) |", "",
            f"Wall times: the master {m['master_s']:.2f} s (Jacobi), {m['master_gs_s']:.2f} s (Gauss-Seidel), "
            f"libcosim {m['libcosim_s']:.2f} s. The master's own time per step, all but the FMUs' calls "
            f"(`benchmarks/master_step.py`'s measurement, 3 s at {1000 * m['step']:g} ms, best of 3; an upper "
            f"bound: its timing wrappers count as the master's): Jacobi {own['own_wall_us']:.0f} us wall "
            f"({own['own_cpu_us']:.0f} us CPU) of {own['wall_us']:.0f} us per step, Gauss-Seidel "
            f"{own_gs['own_wall_us']:.0f} us wall ({own_gs['own_cpu_us']:.0f} us CPU) of {own_gs['wall_us']:.0f} us; "
            f"{own['calls']:.0f} FMU calls per step."]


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
        if len(cells) >= 9 and cells[0].isdigit():      # case, FMU 1 / 10 / 100 ms, ...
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


def write_readme(doc_path: Path, readme: Path, names=None) -> None:
    """Write the README's blocks (``names``, or all) from docs/performance.md (python
    benchmarks/run.py --readme)."""
    for name, text in readme_blocks(doc_path.read_text()).items():
        if names is None or name in names:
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
    labels = ["FMU 1 ms", "FMU 10 ms", "FMU 100 ms", "core 100 ms", "FMU 1 ms pose", "twin 1 ms pose",
              "plain 1 ms pose", "SciPy Radau", "RK45 1e-4"]
    keys = ["fmu_0.001", "fmu_0.01", "fmu_0.1", "core_0.1", "fmu_pose_0.001", "floor_0.001", "plain_0.001",
            "scipy", "paper"]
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
             "fmu1_vs_floor": "FMU 1 ms /\nadapter twin", "fmu1_vs_plain": "FMU 1 ms /\nplain pythonfmu",
             "fmu100_vs_paper": "FMU 100 ms /\nRK45 1e-4",
             "new_process_vs_floor": "new process /\ndo-nothing's", "ecos_step_vs_floor": "Ecos step /\nplain pythonfmu",
             "ecos_read_step_vs_floor": "Ecos step, pose read /\nplain pythonfmu"}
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


def missed_targets(rat, start) -> list:
    """Each target missed in this run, in one line."""
    missed = [f"case {n}: {TARGETS[k][0]} = {rat[n][k]:.3f} > {TARGETS[k][1]}"
              for n in rat for k, v in rat[n].items() if v > TARGETS[k][1]]
    missed += [f"{START_TARGETS[k][0]} = {v:.3f} > {START_TARGETS[k][1]}"
               for k, v in start["ratios"].items() if v > START_TARGETS[k][1]]
    missed += [f"{model} per 1 ms step / its plain floor = {r[0]:.3f} > {CONTROLLER_TARGET}"
               for model, r in start.get("controllers", {}).items() if r[0] > CONTROLLER_TARGET]
    m = start.get("masters")
    if m is not None and m["ratio"] > MASTER_TARGET:
        missed.append(f"the master / libcosim on the mission at 1 ms = {m['ratio']:.3f} > {MASTER_TARGET}")
    return missed


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=7, help="rounds of runs (default 7)")
    parser.add_argument("--quick", action="store_true", help="skip the (slow) RK45 runs")
    parser.add_argument("--write-docs", action="store_true",
                        help="write the tables into docs/performance.md and the figure docs/performance.png")
    parser.add_argument("--readme", action="store_true",
                        help="only write the README's numbers from the latest run in docs/performance.md")
    parser.add_argument("--only", nargs="+", choices=PARTS, default=PARTS,
                        help="measure only these parts (printed, not written to the docs, except "
                             "--only cases: with --write-docs it rewrites the cases' tables alone and "
                             "the README's speed numbers, not the figure)")
    args = parser.parse_args(argv)
    if args.write_docs and tuple(args.only) not in (PARTS, ("cases",)):
        parser.error("--write-docs needs every part (no --only) or --only cases")
    if args.readme:
        write_readme(ROOT / "docs" / "performance.md", ROOT / "README.md")
        return 0
    before = loadavg()
    rows, start = run(args.repeat, args.quick, tuple(args.only))
    load = f"{before} / {loadavg()}"
    rat = ratios(rows)
    if tuple(args.only) == PARTS:
        text = table(rows, rat, start, load, args.repeat)
    elif tuple(args.only) == ("cases",):
        text = cases_table(rows, rat, start, load, args.repeat)
    else:                           # a part: its numbers as measured, no tables
        text = f"Load average before and after: {load}; {args.repeat} rounds.\n" + "\n".join(
            [f"case {n}: " + ", ".join(f"{k} {v:.3f}" for k, v in {**r, **rows[n]["info"]}.items())
             for n, r in rat.items()]
            + [f"{k}: {v:.3f}" for k, v in start["ratios"].items()]
            + [f"{model}: {r[0]:.3f} of its plain floor ({r[1][0]:.3f}-{r[1][1]:.3f})"
               for model, r in start.get("controllers", {}).items()]
            + (master_lines(start["masters"]) if "masters" in start else []))
    missed = missed_targets(rat, start)
    if tuple(args.only) not in (PARTS, ("cases",)):       # the tables say what they missed
        text += "\n\nMissed in this run: " + ("; ".join(missed) if missed else "none") + "."
    print(text)
    if args.write_docs and tuple(args.only) == PARTS:
        write_between(ROOT / "docs" / "performance.md", "benchmark", "\n" + text + "\n")
        write_readme(ROOT / "docs" / "performance.md", ROOT / "README.md")
        plot(rows, start, ROOT / "docs" / "performance.png", load, args.repeat)
    elif args.write_docs:
        write_between(ROOT / "docs" / "performance.md", "benchmark-cases", "\n" + text + "\n")
        write_readme(ROOT / "docs" / "performance.md", ROOT / "README.md", ("benchmark-speed",))
        print("docs/performance.md: the cases' tables rewritten; the other parts and the figure "
              "are those of the last full run")
    for line in missed:
        print(f"target missed: {line}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
