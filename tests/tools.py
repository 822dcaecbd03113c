"""Finding and running FMI tools nobody here wrote, built from source outside the repository
(docs/interop.md says how): the FMU Compliance Checker (``fmuCheck``), the Reference-FMUs'
``fmusim`` and ``OMSimulator``. Each is looked for in its environment variable, then on PATH, then
in /work/tools/bin (``$WCR_TOOLS_DIR/bin``); tests that need one skip with :func:`why_missing`.
Every tool runs in a child process with a clean environment (``PATH`` only), as a user's shell
would start it. Used by tests/test_external_tools.py and tests/interop_table.py."""
from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: name -> (environment variable, names of the executable to look for)
TOOLS = {"fmuCheck": ("WCR_FMUCHECK", ("fmuCheck", "fmuCheck.linux64")),
         "fmusim": ("WCR_FMUSIM", ("fmusim",)),
         "OMSimulator": ("WCR_OMSIMULATOR", ("OMSimulator",))}
CLEAN_ENV = {"PATH": "/usr/local/bin:/usr/bin:/bin"}
TIMEOUT = 300


def tools_dir() -> Path:
    return Path(os.environ.get("WCR_TOOLS_DIR", "/work/tools")) / "bin"


def _executable(path) -> Path | None:
    p = Path(path)
    return p.resolve() if p.is_file() and os.access(p, os.X_OK) else None


def find_tool(name: str) -> Path | None:
    """The executable of tool ``name`` (a key of TOOLS): $WCR_<TOOL> if set (and nothing else
    then: a variable that names no executable finds nothing), else PATH, else tools_dir()."""
    variable, names = TOOLS[name]
    if os.environ.get(variable):
        return _executable(os.environ[variable])
    for exe in names:
        found = shutil.which(exe)
        if found:
            return _executable(found)
    for exe in names:
        found = _executable(tools_dir() / exe)
        if found:
            return found
    return None


def why_missing(name: str) -> str:
    variable, names = TOOLS[name]
    if os.environ.get(variable):
        return f"{variable}={os.environ[variable]} is not an executable file"
    return (f"{name} is not installed: not in ${variable}, on PATH ({', '.join(names)}) or in {tools_dir()} "
            "(docs/interop.md says how to build it from source)")


def version(name: str) -> str:
    """The tool's own version line (what it prints for --version, or its banner)."""
    exe = find_tool(name)
    if exe is None:
        return "not installed"
    args = {"fmuCheck": [], "fmusim": ["--version"], "OMSimulator": ["--version"]}[name]
    done = subprocess.run([str(exe), *args], capture_output=True, text=True, env=dict(CLEAN_ENV), timeout=60)
    lines = (done.stdout + done.stderr).strip().splitlines()
    return re.sub(r"\s*build date:.*", "", lines[0].strip()) if lines else "?"


def _run(args, cwd: Path, env: dict | None = None, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True,
                          env={**CLEAN_ENV, **(env or {})}, timeout=timeout)


def read_csv(path: Path) -> dict:
    """{column: values} of a CSV result (the header's quotes removed; String columns skipped)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    out = {}
    for j, name in enumerate(h.strip().strip('"') for h in rows[0]):
        try:
            out[name] = np.array([float(r[j]) for r in rows[1:]])
        except ValueError:
            continue
    return out


def write_input_csv(case, path: Path, step: float | None = None) -> Path:
    """The case's inputs as a CSV table (time, u_r1..u_r4, F_a). Without ``step`` a switch is two
    rows at its time (old value, then new: the examples' case1_input.csv), for a tool that applies
    the later row at a repeated time, as fmpy does. With ``step`` = h, for a tool that interpolates
    linearly at its own (accumulated, so slightly early) communication times: the old value's last
    row at t - h/2 and the new value's first at t - h/4, so that any time within h/4 of the grid
    t_k = k h sees the value fmpy applies at t_k (the later segment from the switch on)."""
    from wcr.fmi.runner import INPUT_NAMES
    times, rows = [0.0], [case.inputs_at(0.0)]
    for t in case.switch_times():
        times += [t - step / 2, t - step / 4] if step else [t, t]
        rows += [case.inputs_at(t - 1e-9 * max(1.0, t)), case.inputs_at(t)]
    times.append(case.stop_time)
    rows.append(case.inputs_at(case.stop_time))
    with open(path, "w") as f:
        f.write(",".join(("time",) + tuple(INPUT_NAMES)) + "\n")
        for t, u in zip(times, rows):
            f.write(",".join(repr(float(x)) for x in (t, *u)) + "\n")
    return Path(path)


# --- FMU Compliance Checker --------------------------------------------------------------------

@dataclass
class CheckerRun:
    done: subprocess.CompletedProcess
    checker_errors: int | None        # "Checker reported: N Error(s)"
    checker_warnings: int | None      # "Checker reported: N Warning(s)"
    fmu_reported: int | None          # "FMU reported: N warning(s) and error(s)"
    result: dict | None               # {column: values at t = 0 and after every step}

    @property
    def log(self) -> str:
        return self.done.stdout + self.done.stderr

    def clean(self) -> bool:
        return self.done.returncode == 0 and self.checker_errors == 0 and self.checker_warnings == 0 \
            and self.fmu_reported == 0


def _count(pattern: str, text: str) -> int | None:
    m = re.search(pattern, text)
    return int(m.group(1)) if m else None


def run_fmucheck(fmu: Path, workdir: Path, stop: float | None = None, step: float | None = None,
                 input_csv: Path | None = None, log_level: int = 4) -> CheckerRun:
    """``fmuCheck`` on ``fmu``: its checks of the model description and of the calls, then its
    co-simulation to ``stop`` with communication step ``step`` (an output row at every step),
    inputs from ``input_csv`` (linearly interpolated at each step's start)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    out = workdir / "fmucheck_result.csv"
    args = [find_tool("fmuCheck"), "-l", log_level, "-t", workdir, "-o", out]
    if stop is not None:
        args += ["-s", repr(stop)]
    if step is not None:
        args += ["-h", repr(step), "-n", "0"]
    if input_csv is not None:
        args += ["-i", input_csv]
    done = _run(args + [fmu], workdir)
    text = done.stdout + done.stderr
    return CheckerRun(done, _count(r"Checker reported:\s*(?:\d+ Warning\(s\)\s*)?(\d+) Error\(s\)", text),
                      _count(r"Checker reported:\s*(\d+) Warning\(s\)", text),
                      _count(r"FMU reported:\s*(\d+) warning\(s\) and error\(s\)", text),
                      read_csv(out) if out.exists() and out.stat().st_size else None)


# --- Reference-FMUs' fmusim ----------------------------------------------------------------------

def run_fmusim(fmu: Path, workdir: Path, stop: float, step: float, input_csv: Path | None = None,
               interface: str = "cs", extra=()):
    """(completed process, {column: values at t = 0 and every output point}) of ``fmusim`` on
    ``fmu`` with interface ``interface`` ("cs" or "me"), output interval ``step`` (in CS the
    communication step), inputs from ``input_csv`` (at a repeated time the later row applies)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    out = workdir / "fmusim_result.csv"
    args = [find_tool("fmusim"), "--interface-type", interface, "--stop-time", repr(stop),
            "--output-interval", repr(step), "--output-file", out, *extra]
    if input_csv is not None:
        args += ["--input-file", input_csv]
    done = _run(args + [fmu], workdir)
    return done, (read_csv(out) if done.returncode == 0 and out.exists() else None)


# --- OMSimulator ---------------------------------------------------------------------------------

def run_omsimulator(path: Path, workdir: Path, stop: float, step: float, extra=(), timeout: float = TIMEOUT):
    """(completed process, {signal: values}) of ``OMSimulator`` on ``path`` (an FMU or an SSP),
    with a CSV result file; signal names as OMSimulator writes them (``model.root.robot.X``)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    out = workdir / "oms_result.csv"
    args = [find_tool("OMSimulator"), path, f"--stopTime={stop!r}", f"--stepSize={step!r}",
            f"--resultFile={out}", f"--tempDir={workdir / 'oms_temp'}", *extra]
    done = _run(args, workdir, timeout=timeout)
    return done, (read_csv(out) if done.returncode == 0 and out.exists() else None)


def column(result: dict, component: str, name: str) -> str:
    """The column of ``component.name`` in an OMSimulator result, whatever the model's and root
    system's names before it (``model.root.robot.X``); a lone FMU's columns are its bare names."""
    matches = [k for k in result if k.endswith(f".{component}.{name}") or k == f"{component}.{name}"]
    if not matches and name in result:
        matches = [name]
    if len(matches) != 1:
        raise KeyError(f"{component}.{name}: {len(matches)} columns match in {sorted(result)[:12]}...")
    return matches[0]


def at_steps(result: dict, columns, step: float, n: int) -> np.ndarray:
    """[k - 1, column] of ``result`` at the communication points t_k = k ``step``, k = 1..n (the
    last row of a time written twice, as OMSimulator writes an event's time); NaN where a point
    is missing."""
    time = result["time"]
    out = np.full((n, len(columns)), np.nan)
    k = np.rint(time / step).astype(int)
    on_grid = np.abs(time - k * step) < 1e-9 * max(1.0, step)
    for row in np.flatnonzero(on_grid & (k >= 1) & (k <= n)):
        out[k[row] - 1] = [result[c][row] for c in columns]
    return out
