"""Running the built FMUs through fmpy: the paper's cases as fmpy inputs, and early ends reported.

fmpy.simulate_fmu treats an FMU's refusal of doStep (fmi2Discard + terminated) as the end of the
run and returns the results so far without a word, and raises FMICallException for a refused
setter or initialisation (fmi2Error, returned at the call by the FMU's guard); :func:`simulate_fmu`
turns both into :class:`EarlyEnd`, carrying the FMU's own message and the partial result.
"""
from __future__ import annotations

import csv
import difflib
import math
from pathlib import Path

import numpy as np

from .. import stack_defects
from ..physics.cases import Case
from ..physics.parameters import INPUT_NAMES

from .build import BUILD_DIR

ROBOT_FMU = BUILD_DIR / "WallClimbingRobot.fmu"


class EarlyEnd(RuntimeError):
    """The FMU refused to go on before the stop time."""

    def __init__(self, message: str, result: np.ndarray):
        super().__init__(message)
        self.result = result


def case_input(case: Case) -> np.ndarray:
    """The case's inputs as an fmpy input table: a row at each switching time for the old value and
    another for the new one, which fmpy reads as a step (the later value applies from that time)."""
    times = [0.0]
    rows = [case.inputs_at(0.0)]
    for t in case.switch_times():
        times += [t, t]
        rows += [case.inputs_at(t - 1e-9 * max(1.0, t)), case.inputs_at(t)]
    times.append(case.stop_time)
    rows.append(case.inputs_at(case.stop_time))
    dtype = [("time", np.float64)] + [(name, np.float64) for name in INPUT_NAMES]
    return np.array([(t, *u) for t, u in zip(times, rows)], dtype=dtype)


def write_input_csv(case: Case, path: Path) -> None:
    table = case_input(case)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(table.dtype.names)
        for row in table:
            w.writerow([repr(float(v)) for v in row])


def ensure_robot_fmu(path: Path = ROBOT_FMU) -> Path:
    """The robot FMU, built first if it is missing or was built from other wcr code (saying so on
    stderr: a build that compiles the model ahead of time takes about 20 s)."""
    import sys

    from .build import FMUS, build, is_current
    if not is_current(Path(path)):
        print(f"building {path} (with its model compiled ahead of time: about 20 s when the code "
              "changed, a few seconds otherwise)", file=sys.stderr, flush=True)
        build(FMUS[0], Path(path).parent)
    return Path(path)


_messages: list = []          # error messages logged by the FMU during the current run
_unpacked: dict = {}          # FMU file -> (modification time, unpacked folder, model description)


def _log(component, instance_name, status, category, message):
    # called directly, not through fmpy's proxy: the text is the format string the FMU passed,
    # with each % doubled (stack_defects.process_wide_callbacks)
    if status >= 3:  # fmi2Error, fmi2Fatal
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        _messages.append(text.replace("%%", "%"))


def logging_callbacks():
    """fmi2CallbackFunctions that collect the FMU's error messages, made once per process (see
    wcr.stack_defects.process_wide_callbacks)."""
    return stack_defects.process_wide_callbacks(_log)


def unpack(fmu: Path):
    """(folder, model description) of an FMU, unpacked once per file version and reused, so
    repeated runs load one copy of its binary; the folder's path is one pythonfmu can read from
    its file URI (stack_defects.uri_safe_temporary_folder)."""
    import atexit
    import shutil

    from fmpy import extract, read_model_description

    key = str(Path(fmu).resolve())
    mtime = Path(fmu).stat().st_mtime_ns
    cached = _unpacked.get(key)
    if cached is None or cached[0] != mtime:
        folder = extract(key, stack_defects.uri_safe_temporary_folder("wcr_fmu_"))
        atexit.register(shutil.rmtree, folder, True)
        cached = _unpacked[key] = (mtime, folder, read_model_description(key))
    return cached[1], cached[2]


def instantiate(fmu: Path, instance_name: str = "instance", logging: bool = True):
    """An fmpy FMU2Slave of ``fmu`` (unpacked once, see unpack) with the process-wide callbacks
    (see logging_callbacks); with ``logging`` its error messages are collected."""
    from fmpy.fmi2 import FMU2Slave

    folder, md = unpack(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
    slave.instantiate(callbacks=logging_callbacks(), loggingOn=logging)
    return slave, folder, md


def simulate_fmu(fmu: Path, stop_time: float, output_interval: float, input: np.ndarray | None = None,
             start_values: dict | None = None, start_time: float = 0.0, **options) -> np.ndarray:
    """fmpy.simulate_fmu, but an early end raises EarlyEnd with the FMU's message, and a request
    fmpy would loop on or ignore (a step that is not positive, a stop time not after the start, a
    start value for no variable) raises ValueError saying which, before anything runs."""
    import fmpy

    from fmpy.fmi1 import FMICallException

    check_request(unpack(fmu)[1], stop_time, output_interval, start_values or {}, start_time)
    slave, folder, md = instantiate(fmu, Path(fmu).stem)
    del _messages[:]
    recorders, step_finished = [], options.pop("step_finished", None)

    def keep_recorder(time, recorder):
        if not recorders:
            recorders.append(recorder)
        return step_finished(time, recorder) if step_finished is not None else True

    try:
        result = fmpy.simulate_fmu(folder, start_time=start_time, stop_time=stop_time,
                                   output_interval=output_interval, input=input,
                                   start_values=start_values or {}, model_description=md,
                                   fmu_instance=slave, step_finished=keep_recorder, **options)
    except FMICallException as exc:
        # refused at the call (the FMU's guard returns fmi2Error: a refused setter or
        # initialisation): the results so far, and the FMU's message
        text = _messages[-1] if _messages else f"{exc}"
        partial = recorders[0].result() if recorders else None
        raise EarlyEnd(f"{Path(fmu).name} refused {exc.function[4:]} at t = "
                       f"{partial['time'][-1] if partial is not None and len(partial) else start_time:.9g} s: "
                       f"{text}", partial) from None
    finally:
        slave.freeInstance()
    messages = list(_messages)
    if result["time"][-1] < stop_time - 0.5 * output_interval:
        text = messages[-1] if messages else "the FMU stopped without saying why"
        raise EarlyEnd(f"{Path(fmu).name} ended at t = {result['time'][-1]:.9g} s "
                       f"instead of {stop_time:g} s: {text}", result)
    return result


def check_request(md, stop_time: float, output_interval: float, start_values: dict,
                  start_time: float = 0.0) -> None:
    """ValueError, in the user's terms, for a run fmpy.simulate_fmu cannot do as asked: with an
    output interval of 0 it loops without end, a stop time not after the start gives an empty run,
    and an unknown start value ends in a traceback."""
    if not math.isfinite(start_time):
        raise ValueError(f"start time {start_time} s: it must be finite")
    if not (math.isfinite(stop_time) and stop_time > start_time):
        raise ValueError(f"stop time {stop_time:g} s: it must be finite and after the start time "
                         f"({start_time:g} s)")
    if not (math.isfinite(output_interval) and output_interval > 0):
        raise ValueError(f"output interval {output_interval:g} s: the communication step must be "
                         "finite and positive")
    variables = {v.name: v for v in md.modelVariables}
    settable = [n for n, v in variables.items() if v.causality in ("parameter", "input")]
    for name in start_values:
        if name in settable:
            continue
        close = [f"{name}_start"] if f"{name}_start" in settable else \
            difflib.get_close_matches(name, settable, 1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        if name in variables:
            raise ValueError(f"{name} is an {variables[name].causality} of {md.modelName}: only "
                             f"parameters and inputs take start values{hint}")
        raise ValueError(f"{md.modelName} has no variable {name!r}{hint}")


def simulate_fmu_case(case: Case, output_interval: float = 0.01, fmu: Path | None = None,
                  paper_signs: bool = False, rtol: float | None = None, **options) -> np.ndarray:
    """One of the paper's cases through the robot FMU with fmpy."""
    fmu = ensure_robot_fmu() if fmu is None else Path(fmu)
    start_values = {"psi_start": case.psi0}
    if paper_signs:
        start_values["paper_signs"] = True
    if rtol is not None:
        start_values["rtol"] = rtol
    return simulate_fmu(fmu, case.stop_time, output_interval, input=case_input(case),
                    start_values=start_values, **options)


def compile_notice(fmu: Path) -> str | None:
    """The line to print before the robot FMU ``fmu`` first runs on this machine, if it does not
    carry its model compiled ahead of time (build.compile_model: then nothing is compiled) and
    Numba's compiled model is not in the per-user code cache yet (code_cache.py); None otherwise."""
    import importlib.util
    import os

    from .build import _spec_named, carries_compiled_model, private_package_name
    from .code_cache import cache_dir
    if os.environ.get("WCR_NO_NUMBA") or importlib.util.find_spec("numba") is None:
        return None
    try:
        package = private_package_name(_spec_named(Path(fmu).stem))
    except KeyError:                      # not one of this project's FMUs
        return None
    if carries_compiled_model(fmu):
        return None
    cache = cache_dir()
    if cache is not None:
        import hashlib                    # Numba's layout: <folder's name>_<sha1 of its path>
        solver = str(cache / "fmu-code" / package / "solver")
        if any((cache / "numba" / f"solver_{hashlib.sha1(solver.encode()).hexdigest()}").glob("*.nbi")):
            return None
    return "compiling the model for this machine, once: about 15 s"


#: The rule for "not holding": every wheel uses more than this fraction of its friction ...
SLIDING_FRICTION_USE = 0.99
#: ... for at least this long, s.
SLIDING_DURATION = 1.0


def friction_use(result) -> np.ndarray:
    """Per wheel (columns 1-4), the fraction of the available friction its contact uses: the
    robot FMU's outputs S_f1..S_f4 (1 is full sliding friction)."""
    return np.column_stack([np.asarray(result[f"S_f{i}"], dtype=float) for i in range(1, 5)])


def not_holding(result) -> str | None:
    """Why the robot in ``result`` (an FMU result) is not held by the wall, or None if it is.

    The rule: all four wheels use more than SLIDING_FRICTION_USE of their friction (S_fi; they
    slide: at k_s = 90 s/m a slip speed above 0.71 m/s) for SLIDING_DURATION or longer. The paper's three
    cases stay below 0.96 at the wheel that uses least (measured); with F_a = 5 N every wheel is
    at 1.00 from the start."""
    t = np.asarray(result["time"], dtype=float)
    if len(t) < 2:
        return None
    sliding = friction_use(result).min(axis=1) > SLIDING_FRICTION_USE
    start = None
    for k, flag in enumerate(sliding):
        if flag and start is None:
            start = k
        elif not flag:
            start = None
        if start is not None and t[k] - t[start] >= SLIDING_DURATION:
            X = np.asarray(result["X"], dtype=float)
            v = np.gradient(X, t)
            return (f"the robot is not holding: from t = {t[start]:.3g} s every wheel slides at full "
                    f"friction; at t = {t[-1]:.3g} s it moves at {abs(v[-1]):.3g} m/s "
                    f"{'down' if v[-1] < 0 else 'up'} the wall (X = {X[-1]:.4g} m): more adhesion "
                    "force F_a (or less payload) is needed")
    return None
