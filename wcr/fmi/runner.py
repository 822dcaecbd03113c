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
import re
from pathlib import Path

import numpy as np

from .. import stack_defects
from ..control.controllers import NOT_FINITE_PATTERN, NUMBER_PATTERN
from ..physics.cases import Case
from ..physics.parameters import INPUT_NAMES

from .archive import MAX_XML, unpack_fmu_file
from .build import BUILD_DIR
from .code_cache import remove_at_exit
from .variables import article

ROBOT_FMU = BUILD_DIR / "WallClimbingRobot.fmu"


class Interrupts:
    """Ctrl-C while a Python-hosted FMU runs is raised inside the FMU's own callback, which must
    catch it (it may not leak into the master) and so reports it as a refused call: the run
    would end as a refusal. :func:`watch` installs a SIGINT handler that also records the
    interrupt, and :func:`simulate_fmu` turns a run that saw one into KeyboardInterrupt."""
    seen = False

    @classmethod
    def watch(cls) -> None:
        """Record every SIGINT (and raise KeyboardInterrupt, as Python does) from now on."""
        import signal
        import threading
        if threading.current_thread() is not threading.main_thread():
            return

        def handler(signum, frame):
            cls.seen = True
            raise KeyboardInterrupt

        signal.signal(signal.SIGINT, handler)

    @classmethod
    def check(cls) -> None:
        """KeyboardInterrupt if an interrupt was recorded (even if something swallowed it)."""
        if cls.seen:
            raise KeyboardInterrupt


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
    # only the switches before the stop time: a case cut short (stop_time before a switch) gave
    # a table whose last time went backwards (fmpy interpolates such a table without a word)
    for t in (t for t in case.switch_times() if t < case.stop_time):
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
    stderr, and whether the build compiles the model: see build_notice)."""
    import sys

    from .build import FMUS, build, build_lock, is_current
    if is_current(Path(path)):
        return Path(path)
    with build_lock(Path(path).parent):        # another process may be building it: once
        if not is_current(Path(path)):
            compiling = build_notice()
            print(f"building {path}" + (f": {compiling}" if compiling else " (a few seconds: its compiled "
                  "model is kept from an earlier build)"), file=sys.stderr, flush=True)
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


#: An FMI 2.0 modelIdentifier: a C name (fmpy loads binaries/<platform>/<modelIdentifier>.so, and
#: joins an absolute or '../' identifier to that folder as written).
_C_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*", re.ASCII)


def model_identifier_problem(identifier, members=None) -> str | None:
    """Why the co-simulation ``identifier`` of a model description names no binary of the FMU,
    or None: it must be a C name (FMI 2.0), so that the library loaded is
    binaries/<platform>/<identifier>.so of the FMU itself, never a file elsewhere that an absolute
    or '../' identifier would name; with ``members`` (the FMU's member names) that binary must be
    one of them. The workaround of fmpy's unchecked join (wcr.stack_defects, fmpy section)."""
    import fmpy
    from fmpy import sharedLibraryExtension
    if not isinstance(identifier, str) or not _C_NAME.fullmatch(identifier):
        return (f"its modelIdentifier {identifier!r} is not a C name (FMI 2.0), so it names no binary inside "
                f"the FMU: refused")
    library = f"binaries/{fmpy.platform}/{identifier}{sharedLibraryExtension}"
    if members is not None and library not in members:
        return f"it has no binary for this platform ({library})"
    return None


def check_fmu(fmu: Path) -> None:
    """ValueError, in one line, unless ``fmu`` is an FMI 2.0 co-simulation FMU with a binary for
    this platform whose modelDescription.xml parses without a DTD (no entities): what a user
    brings to ``wcr simulate --fmu`` is checked before fmpy reads or loads any of it."""
    import zipfile

    from lxml import etree
    where = f"{fmu}"
    try:
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
            info = z.getinfo("modelDescription.xml")
            if info.file_size > MAX_XML:
                raise ValueError(f"{where}: its modelDescription.xml is larger than "
                                 f"{MAX_XML // 2 ** 20} MiB: refused")
            with z.open(info) as f:
                data = f.read(MAX_XML + 1)
    except KeyError:
        raise ValueError(f"{where}: not an FMU (a zip archive without modelDescription.xml)") from None
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError, NotImplementedError) as exc:
        raise ValueError(f"{where}: not an FMU that can be read ({' '.join(str(exc).split())})") from None
    if len(data) > MAX_XML:
        raise ValueError(f"{where}: its modelDescription.xml is larger than {MAX_XML // 2 ** 20} MiB")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False)
    try:
        root = etree.fromstring(data, parser)
    except (etree.XMLSyntaxError, ValueError) as exc:
        raise ValueError(f"{where}: its modelDescription.xml is not well-formed XML "
                         f"({' '.join(str(exc).split())})") from None
    docinfo = root.getroottree().docinfo
    if docinfo.doctype or docinfo.internalDTD is not None:
        raise ValueError(f"{where}: its modelDescription.xml has a document type declaration (<!DOCTYPE ...>, "
                         f"which entity bombs and external entities need and FMI files do not use): refused")
    if root.tag != "fmiModelDescription" or root.get("fmiVersion") != "2.0":
        raise ValueError(f"{where}: not an FMI 2.0 FMU (its modelDescription.xml: <{root.tag}> with fmiVersion "
                         f"{root.get('fmiVersion')!r})")
    cs = root.find("CoSimulation")
    if cs is None:
        raise ValueError(f"{where}: not a co-simulation FMU (its modelDescription.xml has no <CoSimulation>)")
    problem = model_identifier_problem(cs.get("modelIdentifier"), names)
    if problem:
        raise ValueError(f"{where}: {problem}")


def unpack(fmu: Path):
    """(folder, model description) of an FMU, checked (:func:`check_fmu`, ValueError), unpacked once
    per file version and reused, so repeated runs load one copy of its binary; the folder's path
    is one pythonfmu can read from its file URI (stack_defects.uri_safe_temporary_folder).

    Every FMU, ours or a user's, is unpacked by the rule of wcr.fmi.archive (as an SSP's FMUs are):
    only its modelDescription.xml, this platform's binaries and its resources, each member checked
    (relative name, no link) and inflated under caps on its size and compression ratio; a refusal
    is a ValueError in one line, and nothing runs (fmpy's extract wrote every member, uncapped)."""
    import atexit
    import shutil

    from fmpy import read_model_description

    key = str(Path(fmu).resolve())
    mtime = Path(fmu).stat().st_mtime_ns
    cached = _unpacked.get(key)
    if cached is None or cached[0] != mtime:
        check_fmu(Path(key))
        try:
            md = read_model_description(key)
        except Exception as exc:   # fmpy's own: schema errors over several lines, KeyErrors
            said = " ".join(str(exc).split()) or type(exc).__name__
            raise ValueError(f"{fmu}: its modelDescription.xml cannot be read ({said[:300]})") from None
        folder = stack_defects.uri_safe_temporary_folder("wcr_fmu_")
        atexit.register(remove_at_exit, folder)
        try:
            unpack_fmu_file(Path(key), Path(folder))
        except BaseException:
            shutil.rmtree(folder, True)
            raise
        cached = _unpacked[key] = (mtime, folder, md)
    return cached[1], cached[2]


def load_and_instantiate(folder, md, instance_name: str, logging: bool = True):
    """fmpy's FMU2Slave of the unpacked FMU in ``folder``, loaded and instantiated with the
    process-wide callbacks; a binary that cannot be loaded or an fmi2Instantiate that returns NULL
    is a ValueError of one line with the FMU's own reason where it logged one (the guard says why
    it could not load pythonfmu's binary; fmpy only "Failed to instantiate model")."""
    from fmpy.fmi2 import FMU2Slave
    start = len(_messages)
    try:
        slave = FMU2Slave(guid=md.guid, unzipDirectory=str(folder),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
    except Exception as exc:        # fmpy's OSError or Exception for a missing or foreign binary
        raise ValueError(f"cannot be loaded: {' '.join(str(exc).split()) or type(exc).__name__}") from None
    try:
        slave.instantiate(callbacks=logging_callbacks(), loggingOn=logging)
    except Exception as exc:
        said = [" ".join(m.split()) for m in _messages[start:] if m.strip()]
        reason = said[-1] if said else (" ".join(str(exc).split()) or type(exc).__name__)
        try:
            slave.freeLibrary()
        except Exception:
            pass
        raise ValueError(f"could not be instantiated: {reason}") from None
    return slave


def instantiate(fmu: Path, instance_name: str = "instance", logging: bool = True):
    """An fmpy FMU2Slave of ``fmu`` (unpacked once, see unpack) with the process-wide callbacks
    (see logging_callbacks); with ``logging`` its error messages are collected. ValueError of one
    line (naming the FMU and its reason) where it cannot be loaded or instantiated."""
    folder, md = unpack(fmu)
    try:
        slave = load_and_instantiate(folder, md, instance_name, logging)
    except ValueError as exc:
        raise ValueError(f"{fmu}: {exc}") from None
    return slave, folder, md


def _completed_table(md, table: np.ndarray, start_values: dict) -> np.ndarray:
    """``table`` with a constant column for each Real input it leaves out, at its start value
    (given, else the model description's): fmpy sets the same, but printed "Warning: missing input
    for variable ..." on stdout for each, although such columns are optional (the external force
    F_dX, F_dY of the robot)."""
    missing = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"
               and v.name not in table.dtype.names]
    if not missing:
        return table
    out = np.zeros(len(table), dtype=table.dtype.descr + [(v.name, np.float64) for v in missing])
    for name in table.dtype.names:
        out[name] = table[name]
    for v in missing:
        given = start_values.get(v.name)
        out[v.name] = float(given) if given is not None else float(v.start or 0.0)
    return out


def simulate_fmu(fmu: Path, stop_time: float, output_interval: float, input: np.ndarray | None = None,
             start_values: dict | None = None, start_time: float = 0.0, **options) -> np.ndarray:
    """fmpy.simulate_fmu, but an early end raises EarlyEnd with the FMU's message, and a request
    fmpy would loop on or ignore (a step that is not positive, a stop time not after the start, a
    start value for no variable) raises ValueError saying which, before anything runs."""
    import fmpy

    from fmpy.fmi1 import FMICallException

    md = unpack(fmu)[1]
    check_request(md, stop_time, output_interval, start_values or {}, start_time)
    if input is not None:
        check_input_table(md, input)
        input = _completed_table(md, input, start_values or {})
    slave, folder, md = instantiate(fmu, Path(fmu).stem)
    del _messages[:]
    recorders, step_finished = [], options.pop("step_finished", None)

    def keep_recorder(time, recorder):
        Interrupts.check()
        if not recorders:
            recorders.append(recorder)
        return step_finished(time, recorder) if step_finished is not None else True

    try:
        result = fmpy.simulate_fmu(folder, start_time=start_time, stop_time=stop_time,
                                   output_interval=output_interval, input=input,
                                   start_values=start_values or {}, model_description=md,
                                   fmu_instance=slave, step_finished=keep_recorder, **options)
    except FMICallException as exc:
        Interrupts.check()                # an interrupt the FMU's callback caught
        # refused at the call (the FMU's guard returns fmi2Error: a refused setter or
        # initialisation): the results so far, and the FMU's message
        text = _messages[-1] if _messages else f"{exc}"
        partial = recorders[0].result() if recorders else None
        raise EarlyEnd(f"{Path(fmu).name} refused {exc.function[4:]} at t = "
                       f"{partial['time'][-1] if partial is not None and len(partial) else start_time:.9g} s: "
                       f"{text}", partial) from None
    finally:
        slave.freeInstance()
    Interrupts.check()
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
            causality = variables[name].causality
            raise ValueError(f"{name} is {article(causality)} {causality} of "
                             f"{md.modelName}: only parameters and inputs take start values{hint}")
        raise ValueError(f"{md.modelName} has no variable {name!r}{hint}")
    for name, value in start_values.items():
        problem = start_value_type_problem(md, name, value) or start_value_range_problem(md, name, value)
        if problem:
            raise ValueError(f"start value {name} = {value!r}: {problem}")


def start_value_range_problem(md, name: str, value) -> str | None:
    """Why ``value`` cannot be the start value of the Real ``name`` of ``md`` (not a finite number, or
    outside the range its modelDescription.xml declares: the FMU would refuse it once the run has
    begun), or None."""
    v = next((v for v in md.modelVariables if v.name == name), None)
    if v is None or v.type != "Real" or isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if not math.isfinite(value):
        return "it must be a finite number"
    low, high = (float(b) if b not in (None, "") else None for b in (v.min, v.max))
    if (low is not None and value < low) or (high is not None and value > high):
        unit = f" {v.unit}" if getattr(v, "unit", None) else ""
        return (f"outside the range of {name}, [{_number(low) if low is not None else '-inf'}, "
                f"{_number(high) if high is not None else 'inf'}]{unit}, that {md.modelName} declares")
    return None


def start_value_type_problem(md, name: str, value) -> str | None:
    """Why ``value`` is no start value of the variable ``name`` of its type, or None: a number for
    a Boolean (fmpy takes 2 as true without a word), true/false for a Real or an Integer, a number
    that is not whole for an Integer (fmpy truncates 2.7 to 2)."""
    v = next((v for v in md.modelVariables if v.name == name), None)
    if v is None or v.type == "String":
        return None
    if (v.type == "Boolean") != isinstance(value, bool):
        wanted = "true or false" if v.type == "Boolean" else "a number" + (f" in {v.unit}" if getattr(v, "unit", None) else "")
        return f"{name} is a {v.type} {v.causality} of {md.modelName}: give {wanted}"
    if v.type in ("Integer", "Enumeration") and not (isinstance(value, (int, float)) and math.isfinite(value)
                                                     and value == int(value)):
        return f"{name} is an {v.type} {v.causality} of {md.modelName}: give a whole number"
    return None


def _number(value: float) -> str:
    return f"{value:.6g}"


def _row(k: int, file: bool) -> str:
    """Where row ``k`` (0-based, after the header) of an input table is, for a message."""
    return f"row {k + 1} (line {k + 2})" if file else f"row {k + 1}"


def check_input_table(md, table: np.ndarray, source: str = "the input table", file: bool = False,
                      ranges: bool = False) -> None:
    """ValueError, in one line in the user's terms, for an input table fmpy would apply wrongly
    without a word: a column that names no input (fmpy leaves that input at its start value; the
    message names the nearest input), a first column that is not time, times that are not finite
    or go backwards, values that are not finite; with ``ranges`` also values outside the input's
    range (else the FMU refuses them when they are set, with its own reason)."""
    names = table.dtype.names
    if not names or names[0] != "time":
        first = names[0] if names else ""
        raise ValueError(f"{source}: the first column must be time, in s (it is {first!r})")
    if len(table) == 0:
        raise ValueError(f"{source}: no rows (a header and at least one row of values are needed)")
    variables = {v.name: v for v in md.modelVariables}
    inputs = [n for n, v in variables.items() if v.causality == "input"]
    for name in names[1:]:
        if name in inputs:
            continue
        if name in variables:
            causality = variables[name].causality
            raise ValueError(f"{source}: column {name!r}: {name} is {article(causality)} "
                             f"{causality} of {md.modelName}, not an input (its inputs: {', '.join(inputs)})")
        bare = name.strip()
        close = [bare] if bare in inputs else \
            [n for n in inputs if n.lower() == bare.lower().replace(" ", "_")] or \
            [n for n in inputs if n.lower().replace("_", "") == bare.lower().replace("_", "")] or \
            difflib.get_close_matches(bare, inputs, 1, 0.5)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ValueError(f"{source}: column {name!r} is no input of {md.modelName}{hint}: fmpy would "
                         f"leave it at its start value (the inputs: {', '.join(inputs)})")
    time = np.asarray(table["time"], dtype=float)
    for name in names:
        column = np.asarray(table[name], dtype=float)
        if column.ndim != 1:
            raise ValueError(f"{source}: column {name!r} holds several numbers per row (one is needed)")
        bad = np.flatnonzero(~np.isfinite(column))
        if len(bad):
            raise ValueError(f"{source}: {name} = {column[bad[0]]} at {_row(int(bad[0]), file)}: "
                             "every value must be a finite number")
    for name in names[1:]:           # fmpy truncates 2.7 to 2 for an Integer, takes 2 as true
        v = variables[name]
        column = np.asarray(table[name], dtype=float)
        wrong = (np.flatnonzero(column != np.trunc(column)) if v.type in ("Integer", "Enumeration") else
                 np.flatnonzero((column != 0) & (column != 1)) if v.type == "Boolean" else ())
        if len(wrong):
            k = int(wrong[0])
            wanted = "a whole number" if v.type != "Boolean" else "0 or 1"
            raise ValueError(f"{source}: {name} = {_number(column[k])} at {_row(k, file)}: {name} is {article(v.type)} "
                             f"{v.type} input of {md.modelName}: give {wanted}")
    back = np.flatnonzero(np.diff(time) < 0)
    if len(back):
        k = int(back[0]) + 1
        raise ValueError(f"{source}: the time goes backwards at {_row(k, file)}: t = {_number(time[k])} s "
                         f"after t = {_number(time[k - 1])} s (times must not decrease; a repeated time "
                         "is a step)")
    for name in names[1:] if ranges else ():
        v = variables[name]
        column = np.asarray(table[name], dtype=float)
        unit = f" {v.unit}" if v.unit else ""
        for bound, outside, word in ((v.min, column < float(v.min) if v.min is not None else None, "below"),
                                     (v.max, column > float(v.max) if v.max is not None else None, "above")):
            if outside is not None and outside.any():
                k = int(np.flatnonzero(outside)[0])
                raise ValueError(f"{source}: {name} = {_number(column[k])}{unit} at {_row(k, file)} (t = "
                                 f"{_number(time[k])} s) is {word} its range, {_number(float(v.min))} to "
                                 f"{_number(float(v.max))}{unit}")


#: A number as an input table writes it (ASCII digits, an optional exponent; inf and nan, which
#: check_input_table refuses by name): float() alone also takes '1_5' (15) and digits of other
#: scripts ('１５').
_NUMBER = re.compile(rf"\s*(?:{NUMBER_PATTERN}|{NOT_FINITE_PATTERN})\s*", re.IGNORECASE | re.ASCII)


#: The largest input table read (bytes of its CSV file): about 460,000 rows of time and the
#: seven inputs written with repr (7.7 minutes at 1 ms); a table is held as text, then as rows.
MAX_INPUT_TABLE_BYTES = 64 << 20


def _table_bytes(path: Path, source: str) -> bytes:
    """The bytes of the regular file ``path``, at most :data:`MAX_INPUT_TABLE_BYTES`, from one
    open file (the one checked is the one read): a FIFO, a device or a folder is refused, never
    waited on or read without end."""
    import os
    import stat
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise ValueError(f"{source}: cannot be read ({exc.strerror or exc})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):      # a folder too: before a file object is made of it
            raise ValueError(f"{source}: not a regular file (an input table is a CSV file)")
        if info.st_size > MAX_INPUT_TABLE_BYTES:
            raise ValueError(f"{source}: {info.st_size} bytes, more than an input table may take "
                             f"({MAX_INPUT_TABLE_BYTES}): resample it to fewer rows")
        f = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with f:
        try:
            data = f.read(MAX_INPUT_TABLE_BYTES + 1)
        except OSError as exc:
            raise ValueError(f"{source}: cannot be read ({exc.strerror or exc})") from None
    if len(data) > MAX_INPUT_TABLE_BYTES:      # grew after its size was read
        raise ValueError(f"{source}: more than {MAX_INPUT_TABLE_BYTES} bytes, more than an input table "
                         "may take: resample it to fewer rows")
    return data


def read_input_table(path: Path, md) -> np.ndarray:
    """The input table in the CSV file ``path`` (fmpy's format: a header line naming time and
    the inputs, a line of numbers per row), checked by :func:`check_input_table`; ValueError in
    one line for a file that is not such a table (or larger than :data:`MAX_INPUT_TABLE_BYTES`)."""
    path = Path(path)
    source = str(path)
    data = _table_bytes(path, source)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{source}: not an input table (a CSV text file with a time column and a "
                         f"column per input): byte {exc.start} is not UTF-8 text") from None
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ValueError(f"{source}: empty (an input table needs a header line, e.g. "
                         f"time,{','.join(n for n in INPUT_NAMES)}, and a line of numbers per row)")
    for number, line in enumerate(lines, start=1):
        if line.lstrip().startswith("#"):
            shown = line.strip() if len(line.strip()) <= 30 else line.strip()[:30] + "..."
            raise ValueError(f"{source}: line {number} is a comment ({shown!r}): an input table has "
                             "none (a header line, then a line of numbers per row): remove it")
    for sep, name in ((";", "';'"), ("\t", "tabs")):
        if "," not in lines[0] and sep in lines[0]:   # a spreadsheet's export: one column 'time;u_r1;...'
            raise ValueError(f"{source}: the header line separates its columns by {name}: an input table is "
                             "comma-separated, as fmpy reads it (time,u_r1,...)")
    names = [n.strip('"') for n in lines[0].rstrip().split(",")]
    if len(lines) < 2:
        raise ValueError(f"{source}: a header and no rows (at least one line of numbers is needed)")
    if "" in (n.strip() for n in names):
        raise ValueError(f"{source}: column {[n.strip() for n in names].index('') + 1} of the header "
                         "line has no name")
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise ValueError(f"{source}: the column {twice!r} appears twice")
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        fields = line.rstrip().split(",")
        if len(fields) != len(names):
            raise ValueError(f"{source}: line {number} has {len(fields)} values and the header "
                             f"{len(names)} names")
        row = []
        for name, literal in zip(names, fields):
            try:
                if not _NUMBER.fullmatch(literal):      # float() also takes 1_5 and other digits
                    raise ValueError(literal)
                row.append(float(literal))
            except ValueError:
                shown = literal if len(literal) <= 20 else literal[:20] + "..."
                raise ValueError(f"{source}: not an input table: line {number}, column {name!r}: "
                                 f"{shown!r} is not a number") from None
        rows.append(tuple(row))
    table = np.array(rows, dtype=[(n, np.float64) for n in names])
    check_input_table(md, table, source, file=True, ranges=True)
    return table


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

    from .build import _spec_named, carries_compiled_model, private_package_name, sources_archive_name
    from .code_cache import cache_dir
    if os.environ.get("WCR_NO_NUMBA") or importlib.util.find_spec("numba") is None:
        return None
    try:
        package = private_package_name(_spec_named(Path(fmu).stem))
    except KeyError:                      # not one of this project's FMUs
        return None
    if carries_compiled_model(fmu):
        return None
    import zipfile
    try:             # an FMU without its code (its package, packed or not) runs nothing: it is refused
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
    except (OSError, zipfile.BadZipFile):
        return None
    if sources_archive_name(package) not in names and not any(n.startswith(f"resources/{package}/") for n in names):
        return None
    cache = cache_dir()
    if cache is not None:
        import hashlib                    # Numba's layout: <folder's name>_<sha1 of its path>
        solver = str(cache / "fmu-code" / package / "solver")
        if any((cache / "numba" / f"solver_{hashlib.sha1(solver.encode()).hexdigest()}").glob("*.nbi")):
            return None
    return "compiling the model for this machine, once: about 15 s"


def build_notice() -> str | None:
    """The line to print before a build that will compile the robot's model ahead of time (it
    is not kept from an earlier build of the same code: build.compile_model); None otherwise."""
    import importlib.util

    from .build import c_compiler, kept_compiled_model
    if importlib.util.find_spec("numba") is None or c_compiler() is None:
        return None
    if kept_compiled_model().is_file():
        return None
    return ("compiling the robot's model ahead of time into its FMU (once per version of the code; "
            "about 20 s on a quiet machine, minutes on a busy one)")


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
