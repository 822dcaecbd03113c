"""Running the robot FMU in other FMI hosts as their users would, with no environment set up:
a C host (tests/fmi2_host.c), Ecos's C++ command line, and fmpy in a child process as the
reference. Used by tests/test_hosts.py and by tests/interop_table.py (docs/interop.md)."""
from __future__ import annotations

import csv
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np

from wcr.fmi.build import c_compiler, fmi2_headers

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
C_HOST_SOURCE = HERE / "fmi2_host.c"
#: A clean environment whose PATH starts with another Python (Debian's /usr/bin/python3 here).
CLEAN_ENV = {"PATH": "/usr/local/bin:/usr/bin:/bin"}
INPUTS = ("u_r1", "u_r2", "u_r3", "u_r4", "F_a")
OUTPUTS = ("X", "Y", "psi", "F_N1")
SOLVER_PATHS = {"compiled": {}, "scipy": {"WCR_SOLVER": "scipy-radau"}}


def compile_c_host(dest: Path) -> Path:
    """tests/fmi2_host.c compiled with the C compiler and fmpy's FMI 2.0 headers the build uses."""
    headers = fmi2_headers()
    if headers is None:
        raise FileNotFoundError("fmpy ships no FMI 2.0 headers (its c-code folder)")
    exe = Path(dest) / "fmi2_host"
    subprocess.run([c_compiler(), "-O1", "-o", str(exe), str(C_HOST_SOURCE), f"-I{headers}", "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe


def value_references(fmu: Path) -> dict:
    from fmpy import read_model_description
    return {v.name: v.valueReference for v in read_model_description(str(fmu)).modelVariables}


def write_steps(case, step: float, path: Path, inputs=INPUTS) -> int:
    """One row per communication step (t, h, inputs at t), on fmpy's grid t_k = k h: the steps
    fmpy.simulate_fmu makes for the case's input table (with ``inputs=()`` only t and h)."""
    n = round(case.stop_time / step)
    with open(path, "w") as f:
        f.write(",".join(("t", "h") + tuple(inputs)) + "\n")
        for k in range(n):
            t, t_next = k * step, (k + 1) * step
            values = case.inputs_at(t)[:len(inputs)] if inputs else ()
            f.write(",".join(repr(float(x)) for x in (t, t_next - t, *values)) + "\n")
    return n


def run_c_host(exe: Path, fmu: Path, case, step: float, workdir: Path, instances: int = 1,
               cycles: int = 1, env: dict | None = None, atexit_file: Path | None = None,
               stop_time: float | None = None, inputs=INPUTS, outputs=OUTPUTS, copies: int = 1):
    """(completed process, outputs as an array [cycle, instance, step, output]) of the C host
    running ``fmu`` (unpacked into ``workdir``) through ``case`` (the case's ``inputs`` set before
    every step; none with ``inputs=()``); with ``copies`` > 1 the FMU is unpacked into that many
    folders and cycle k runs copy k modulo ``copies``."""
    from fmpy import extract
    workdir = Path(workdir)
    folders = [workdir / ("unpacked" if k == 0 else f"unpacked{k}") for k in range(copies)]
    for unpacked in folders:
        if not unpacked.exists():
            extract(str(fmu), str(unpacked))
    if stop_time is not None:
        from dataclasses import replace
        case = replace(case, stop_time=stop_time)
    n = write_steps(case, step, workdir / "steps.csv", inputs)
    vr = value_references(fmu)
    out = workdir / "out.csv"
    args = [str(exe), ",".join(str(f) for f in folders), Path(fmu).stem, str(workdir / "steps.csv"), str(out),
            ",".join(str(vr[n]) for n in inputs), ",".join(str(vr[n]) for n in outputs),
            str(instances), str(cycles)] + ([str(atexit_file)] if atexit_file else [])
    done = subprocess.run(args, env={**CLEAN_ENV, **(env or {})}, capture_output=True, text=True,
                          timeout=300, cwd=workdir)
    if done.returncode != 0 or not out.exists():
        return done, None
    rows = np.loadtxt(out, delimiter=",", ndmin=2)
    return done, rows[:, 3:].reshape(cycles, n, instances, len(outputs)).transpose(0, 2, 1, 3)


FMPY_CHILD = """
import json, sys
import numpy as np
from wcr.fmi import runner
from wcr.physics.cases import CASES
fmu, case, step, stop = sys.argv[1], CASES[int(sys.argv[2])], float(sys.argv[3]), float(sys.argv[4])
inputs = runner.case_input(case) if sys.argv[5] == "case" else None
if inputs is not None:      # the columns the FMU has (a container may expose the paper's five only)
    from fmpy import read_model_description
    from numpy.lib.recfunctions import repack_fields
    have = {v.name for v in read_model_description(fmu).modelVariables if v.causality == "input"}
    inputs = repack_fields(inputs[["time", *[n for n in inputs.dtype.names[1:] if n in have]]])
r = runner.simulate_fmu(fmu, stop, step, input=inputs)
print(json.dumps({name: r[name][1:].tolist() for name in sys.argv[6].split(",")}))
"""


def fmpy_reference(fmu: Path, case_number: int, step: float, stop_time: float, env: dict | None = None,
                   with_inputs: bool = True, outputs=OUTPUTS) -> np.ndarray:
    """fmpy's outputs at every communication point after the start ([step, output]), computed in a
    child process with ``env`` added (the solver path)."""
    import json
    done = subprocess.run([sys.executable, "-c", FMPY_CHILD, str(fmu), str(case_number), repr(step),
                           repr(stop_time), "case" if with_inputs else "none", ",".join(outputs)],
                          env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})},
                          capture_output=True, text=True, timeout=300, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return np.array([result[name] for name in outputs]).T


def ecos_command_line() -> Path | None:
    """Ecos's C++ command line from the ecospy wheel (which ships it without its executable bit)."""
    try:
        import importlib.util
        spec = importlib.util.find_spec("ecospy")
    except ImportError:
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    exe = Path(list(spec.submodule_search_locations)[0]) / "binaries" / "ecos"
    return exe if exe.exists() else None


def run_ecos(fmu: Path, stop_time: float, step: float, workdir: Path, outputs=OUTPUTS, component: str | None = None,
             parameter_set: str | None = None):
    """(completed process, {output name: values at every step}) of ``ecos simulate`` on ``fmu`` (an
    FMU or an SSP: then the columns of ``component``, with ``parameter_set`` the SSP's parameter
    set of that name applied), run with a clean environment. Ecos writes 6 decimals."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    exe = workdir / "ecos"
    shutil.copy2(ecos_command_line(), exe)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    done = subprocess.run([str(exe), "simulate", "--path", str(fmu), "--stopTime", repr(stop_time),
                           "--stepSize", repr(step), "--noParallel"]
                          + (["--parameterSet", parameter_set] if parameter_set else []), env=dict(CLEAN_ENV), cwd=workdir,
                          capture_output=True, text=True, timeout=300)
    out = workdir / f"{Path(fmu).stem}.csv"
    if done.returncode != 0 or not out.exists():
        return done, None
    with open(out) as f:
        rows = list(csv.reader(f))
    columns = {h.strip().split("::")[-1].split("[")[0]: i for i, h in enumerate(rows[0])
               if component is None or h.strip().startswith(f"{component}::")}
    return done, {name: np.array([float(row[columns[name]]) for row in rows[2:]]) for name in outputs}


ECOS_IN_PROCESS_CHILD = """
import json, sys
from ecospy import EcosSimulation, EcosSimulationStructure
from wcr.physics.cases import CASES
fmu, case, step, stop = sys.argv[1], CASES[int(sys.argv[2])], float(sys.argv[3]), float(sys.argv[4])
inputs, outputs = sys.argv[5].split(","), sys.argv[6].split(",")
rows = []
with EcosSimulationStructure() as structure:
    structure.add_model("robot", fmu)
    with EcosSimulation(structure=structure, step_size=step) as sim:
        sim.init()
        for k in range(round(stop / step)):
            for name, value in zip(inputs, case.inputs_at(k * step)):
                sim.set_real(f"robot::{name}", value)
            sim.step()
            rows.append([sim.get_real(f"robot::{name}") for name in outputs])
        sim.terminate()
print(json.dumps(rows))
"""


def run_ecos_in_process(fmu: Path, case_number: int, step: float, stop_time: float):
    """(completed process, outputs [step, output]) of the FMU run by Ecos's library (ecospy) in a
    Python child process, the inputs set before every step as fmpy sets them."""
    import json
    done = subprocess.run([sys.executable, "-c", ECOS_IN_PROCESS_CHILD, str(fmu), str(case_number), repr(step),
                           repr(stop_time), ",".join(INPUTS), ",".join(OUTPUTS)],
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True,
                          timeout=300)
    if done.returncode != 0:
        return done, None
    return done, np.array(json.loads(done.stdout.strip().splitlines()[-1]))


# --- FMU Manipulation Toolbox's FMU container (a C runtime that loads and steps embedded FMUs)

CONTAINER_SOURCE = "FMU Manipulation Toolbox 2.0's `fmucontainer` (its C runtime `container.so`)"


def container_builder() -> list | None:
    """The command that runs ``fmucontainer`` (FMU Manipulation Toolbox), or None."""
    import importlib.util
    if importlib.util.find_spec("fmu_manipulation_toolbox") is None:
        return None
    return [sys.executable, "-m", "fmu_manipulation_toolbox.cli.fmucontainer"]


def build_container(name: str, description: dict, fmus, workdir: Path) -> Path:
    """Build the container FMU ``workdir/<name>.fmu`` from ``description`` (fmucontainer's JSON:
    "fmu", "link", "input", "output", "start", ...) over ``fmus`` (copied into ``workdir``)."""
    import json
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    for fmu in fmus:
        shutil.copy2(fmu, workdir / Path(fmu).name)
    spec = workdir / f"{name}.json"
    spec.write_text(json.dumps({"name": f"{name}.fmu", "auto_input": False, "auto_output": False,
                                "auto_link": False, **description}, indent=1))
    done = subprocess.run(container_builder() + ["-container", spec.name, "-fmu-directory", "."], cwd=workdir,
                          capture_output=True, text=True, timeout=300)
    if done.returncode != 0 or not (workdir / f"{name}.fmu").exists():
        raise RuntimeError(f"fmucontainer failed ({done.returncode}):\n{(done.stdout + done.stderr)[-3000:]}")
    return workdir / f"{name}.fmu"


def robot_container(fmu: Path, workdir: Path, step: float = 0.01) -> Path:
    """The robot FMU alone in a container whose inputs and outputs carry the robot's names."""
    name = Path(fmu).name
    return build_container("RobotContainer", {
        "step_size": step, "fmu": [name],
        "input": [[n, name, n] for n in INPUTS], "output": [[name, n, n] for n in OUTPUTS]}, [fmu], workdir)


#: What the closed-loop container exposes: the robot's pose and the guide's "done".
CLOSED_LOOP_OUTPUTS = ("robot.X", "robot.Y", "robot.psi")


def closed_loop_container(workdir: Path, sequential: bool, step: float = 0.01, sweep: bool = False) -> Path:
    """The mission's four FMUs (wcr.cosim.mission: the same connections and parameter values as
    its SSP) in one container; ``sequential``: fmucontainer steps them in the order of the list
    (the SSD's), each seeing the outputs of those before (Gauss-Seidel); otherwise all from the
    outputs of the step before (Jacobi). fmucontainer splits a String start value at spaces
    ("Start value missmatch for string which is dimension 1"), so the waypoints go without the
    spaces after their semicolons (the guide reads both)."""
    from wcr.cosim import mission
    components = mission.components(waypoints=mission.SWEEP_WAYPOINTS if sweep else mission.WAYPOINTS)
    files = {c.name: Path(c.fmu).name for c in components}
    starts = [[files[c.name], k, v.replace("; ", ";") if isinstance(v, str) else
               str(v) if isinstance(v, int) and not isinstance(v, bool) else repr(float(v))]
              for c in components for k, v in c.parameters.items()]
    return build_container(f"closed_loop_{'sequential' if sequential else 'parallel'}", {
        "step_size": step, "sequential": sequential, "fmu": list(files.values()),
        "link": [[files[a], ac, files[b], bc] for a, ac, b, bc in mission.CONNECTIONS],
        "start": starts,
        "output": [[files[s.split(".")[0]], s.split(".")[1], s] for s in CLOSED_LOOP_OUTPUTS]},
        [c.fmu for c in components], workdir)
