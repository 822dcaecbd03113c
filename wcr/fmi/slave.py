"""A pythonfmu slave whose variables come from a variable table (see variables.py).

It supplies what every FMU of this project needs and pythonfmu leaves out: registration from the
table, fast value access checked against each variable's declared type and causality, FMI 2.0's
state machine, whole-state save and data-only serialisation (state_format.py), and the mapping of
errors to FMI statuses with a readable ``message`` output.

What pythonfmu 0.7.0 lets a slave do (read from its sources and measured; docs/reliability.md):
* doStep returning False is reported as fmi2Discard, and from then on the C layer answers
  fmi2GetBooleanStatus(fmi2Terminated) with true for good (Python cannot reset it).
* Any Python exception (BaseException included) leaving a callback becomes fmi2Fatal, and
  pythonfmu's clean-up then releases the instance's Python objects a second time at
  fmi2FreeInstance, which corrupts the heap. So no callback here lets anything out.
* Every other call returns fmi2OK unless an exception escapes: getters, setters, setupExperiment,
  enter/exitInitializationMode, terminate and the FMU-state calls cannot signal an error. The
  FMU's binary is therefore a guard in front of pythonfmu's (fmu_src/fmi2_guard.c,
  stack_defects.fmi2_guard): a refusal is reported to it and that call returns fmi2Error (doStep
  fmi2Discard), the message logged whether or not logging is on, and kept in the String output
  ``message``. Without the guard (a build without a C compiler) a refusal outside doStep is
  logged with status Error, kept in ``message``, and the next doStep is refused with it
  (Discard), so no master can miss it.
* A getter's returned list is converted by C code that does not check for errors: it must hold
  exactly one value of the right Python type per value reference (a str encodable as UTF-8, an
  int within a C int), or the host gets a Python error set, fmi2Fatal or a crash.
* The log message reaches the master's logger as its printf format: every '%' is doubled.
"""
from __future__ import annotations

import itertools
import math
import operator
import re
import weakref
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability

from .. import stack_defects
from .._version import __version__
from ..solver import state_fields
from ..solver.state_fields import StateError
from . import state_format
from .variables import range_refusal
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

_TYPES = {"Real": Real, "Boolean": Boolean, "Integer": Integer, "String": String}
_KIND = {"Real": float, "Boolean": bool, "Integer": int, "String": str}
_GETTER = {float: "getReal", int: "getInteger", bool: "getBoolean", str: "getString"}
_SETTER = {float: "setReal", int: "setInteger", bool: "setBoolean", str: "setString"}

# FMI 2.0 co-simulation states (the standard's Figure 8, "slaveInitialized" being STEPPING).
INSTANTIATED, INITIALISING, STEPPING, TERMINATED, ERROR = (
    "instantiated", "initialisation mode", "stepping", "terminated", "error")
PHASES = (INSTANTIATED, INITIALISING, STEPPING, TERMINATED, ERROR)

#: Relative resolution of time used to match a master's communication point with the FMU's
#: time: a few ulps, plus a millionth of the step (masters that compute t = k h differ by
#: round-off from the FMU's t + h).
TIME_ULPS = 1e-15
STEP_FRACTION = 1e-6
#: Longest text a String variable takes (a hostile master cannot make the FMU hold megabytes).
MAX_STRING = 1 << 16
INT32 = (-(1 << 31), (1 << 31) - 1)
_LE = operator.le
_INF = math.inf


def _reader(names, kind):
    """A function returning the values of attributes ``names`` of a slave as a list of ``kind``.
    Reals are returned as stored (floats already); the other types are converted, as
    pythonfmu's C conversions require."""
    if not names:                  # nvr = 0: FMI 2.0 allows it (attrgetter takes one name or more)
        return lambda slave: []
    getter = operator.attrgetter(*names)
    if len(names) == 1:
        return (lambda slave: [getter(slave)]) if kind is float else (lambda slave: [kind(getter(slave))])
    if kind is float:
        return lambda slave: list(getter(slave))
    return lambda slave: list(map(kind, getter(slave)))


def _vr_text(vr) -> str:
    """pythonfmu hands value references over as C ints: 0xFFFFFFFF arrives as -1."""
    return str(vr % (1 << 32)) if isinstance(vr, int) else repr(vr)


def verbatim(text: str) -> str:
    """``text`` as a printf format that prints it unchanged (FMI loggers take a format)."""
    return text.replace("%", "%%")


def _utf8(text: str) -> str:
    """``text`` as pythonfmu can encode it (strict UTF-8: no lone surrogates)."""
    return text if text.isascii() else text.encode("utf-8", "replace").decode("utf-8")


_guids: dict = {}


def _model_guid(resources) -> str:
    """The GUID in the modelDescription.xml next to ``resources`` ('' if it cannot be read)."""
    key = str(resources)
    if key not in _guids:
        guid = ""
        try:
            head = (Path(resources).parent / "modelDescription.xml").read_bytes()[:4096]
            found = re.search(rb'\sguid="([^"]{1,100})"', head)
            guid = found.group(1).decode("ascii", "replace") if found else ""
        except (OSError, TypeError, ValueError):
            pass
        _guids[key] = guid
    return _guids[key]


class _TablePlan:
    """What constructing a slave of one variable table repeats (TableSlave.__init__), worked out
    once per table: the start values to set, pythonfmu's variable objects (shared: see there),
    and the lookups by value reference and name (1.25 -> 0.5 ms of a robot slave's construction
    measured)."""
    __slots__ = ("variables", "starts", "registered", "names", "kinds", "fixed", "outputs", "by_name")

    def __init__(self, variables):
        self.variables = variables              # kept: the cache is keyed by its id
        self.starts, self.registered = [], []
        self.names, self.kinds, fixed, outputs = {}, {}, set(), set()
        for vr, v in enumerate(variables):
            # without a start value: the type's zero (an Integer or Boolean output kept as 0.0 made
            # the FMU's own state before initialisation one that setFMUstate refused)
            self.starts.append((v.name, v.start if v.start is not None else _KIND[v.type]()))
            options = {"causality": getattr(Fmi2Causality, v.causality),
                       "variability": getattr(Fmi2Variability, v.variability),
                       "description": v.description}
            if v.initial is not None:
                options["initial"] = getattr(Fmi2Initial, v.initial)
            if v.start is not None and v.initial != "calculated":
                options["start"] = v.start
            var = _TYPES[v.type](v.name, getter=_no_accessor, setter=_no_accessor, **options)
            var.value_reference = vr                # as Fmi2Slave.register_variable numbers them
            self.registered.append((vr, var))
            self.names[vr] = v.name
            self.kinds[vr] = _KIND[v.type]
            if v.variability in ("fixed", "constant"):
                fixed.add(vr)
            if v.causality == "output":
                outputs.add(vr)
        self.fixed, self.outputs = frozenset(fixed), frozenset(outputs)
        self.by_name = {v.name: v for v in variables}


def _no_accessor(*args):
    raise RuntimeError("pythonfmu's variable accessors are not used: TableSlave answers every "
                       "getter, setter and FMU state itself")


_plans: dict = {}


def _table_plan(variables) -> _TablePlan:
    plan = _plans.get(id(variables))
    if plan is None or plan.variables is not variables:
        plan = _plans[id(variables)] = _TablePlan(variables)
    return plan


class Refusal(Exception):
    """A request the FMU refuses; the message is for the user."""


class FmuState:
    """What fmi2GetFMUstate hands out and fmi2DeSerializeFMUstate makes: plain fields (see
    state_format.py) of one FMU, or the reason bytes were refused (``refusal``)."""
    __slots__ = ("identity", "fields", "refusal", "encoded", "owner", "trusted", "__weakref__")

    def __init__(self, identity, fields=None, refusal=None, owner=None):
        self.identity, self.fields, self.refusal, self.encoded = identity, fields, refusal, None
        self.owner = owner
        self.trusted = False            # made by getFMUstate in this process (not read from bytes)


class TableSlave(Fmi2Slave):
    """Base of the project's slaves. Subclasses set ``variables`` and implement ``initialize``
    (after parameters are set), ``step(t, h)`` and the core-state hooks."""

    variables: tuple = ()
    version = __version__           # written to modelDescription.xml: the wcr that built the FMU

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        stack_defects.balance_loader_namespace_reference(cls.__module__)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.instance_name = _utf8(str(self.instance_name))
        self._guard = stack_defects.fmi2_guard(self.resources, self.modelName)
        if not stack_defects.release_static_interpreter_reference(self.resources, self.modelName):
            stack_defects.end_interpreter_before_extensions(self.resources, self.modelName)
        plan = _table_plan(self.variables)
        for name, value in plan.starts:
            setattr(self, name, value)
        # pythonfmu's variable objects, registered (not only for to_xml: with none registered,
        # tried for speed, pythonfmu 0.7.0's binary segfaulted after an exception left do_step
        # before its try; tests: the C12 interrupt scenarios), shared by the instances of the
        # table: their accessors are never used (this class answers every getter and setter,
        # and the FMU states, itself), so none refers to an instance
        self.vars.update(plan.registered)
        # the table's facts, shared by the instances of one table (never changed)
        self._names, self._kinds, self._fixed, self._outputs, self._by_name = (
            plan.names, plan.kinds, plan.fixed, plan.outputs, plan.by_name)
        self._readers = {}              # (type, value references) -> function reading their values
        self._writers = {}              # (type, value references) -> their write plan, or None
        self._set_phase(INSTANTIATED)
        self._pending = None            # a refusal outside doStep, reported by the next doStep
        self._error = None              # why the FMU is in the error state
        self._explicit = set()          # names the master set before initialisation
        self._master_tolerance = None   # from fmi2SetupExperiment, if given
        self._guid = _model_guid(self.resources)
        self.time = 0.0
        # pythonfmu's C layer calls _get_log_queue after every callback (each doStep, getReal,
        # setReal...) and empties the list it returns in place: a C callable returning that same
        # list spares a Python call each time (0.05-0.1 us a call measured).
        self._get_log_queue = itertools.repeat(self.log_queue).__next__
        if self._guard is None or not self._guard.python_objects(self):
            # without the guard's references an fmi2Fatal of pythonfmu's frees a slave nothing
            # else holds inside the call (C14 in stack_defects.fmi2_guard): one of its own (a
            # cycle the collector frees after fmi2FreeInstance), as pythonfmu's accessors gave it
            self._itself = self

    # --- the state machine and refusals ----------------------------------------------------

    def _out_of_order(self, call, allowed):
        """Refuse ``call`` unless the FMU is in one of the phases ``allowed``; True if refused."""
        if self._phase in allowed:
            return False
        hint = {INSTANTIATED: "call fmi2EnterInitializationMode first",
                INITIALISING: "call fmi2ExitInitializationMode first",
                STEPPING: "the FMU is initialised already (fmi2Reset starts over)",
                TERMINATED: "the FMU was terminated (fmi2Reset starts over)",
                ERROR: f"the FMU is in the error state since: {self._error}"}[self._phase]
        self._refuse(f"{call} refused: the FMU is in {self._phase}: {hint}", pending=True)
        return True

    def _set_phase(self, phase):
        self._phase = phase
        if self._guard is not None:          # for fmi2GetBooleanStatus(fmi2Terminated)
            self._guard.phase(phase is ERROR or phase is TERMINATED)

    def _refuse(self, text, pending=False, status=Fmi2Status.error):
        """Refuse the current call with ``text``: through the guard, that call returns ``status``
        (fmi2Error; fmi2Discard for doStep); without it a ``pending`` refusal is kept for the
        next doStep."""
        self.message = text
        line = f"{self.instance_name}: {text}"
        if self._guard is not None and self._guard.refuse(status, line):
            return
        if pending:
            self._pending = text
        self.log(line, Fmi2Status.error)

    def _failed(self, call, exc):
        """A refusal for exception ``exc`` raised inside ``call`` (never raises)."""
        try:
            self._refuse(f"{call} refused: {_reason(exc)}", pending=True)
        except BaseException:
            pass

    def log(self, msg, status=Fmi2Status.ok, category=None, debug=None):
        """Queue ``msg`` for the master's logger, verbatim (its '%' escaped for printf)."""
        super().log(verbatim(_utf8(str(msg))), status, category)

    # --- initialisation -------------------------------------------------------------------

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if self._out_of_order("setupExperiment", (INSTANTIATED,)):
                return
            if not (isinstance(start_time, float) and math.isfinite(start_time)):
                raise Refusal(f"startTime = {start_time}: it must be finite (it stays {self.time!r} s)")
            if tolerance is not None and not (isinstance(tolerance, float) and math.isfinite(tolerance)):
                raise Refusal(f"tolerance = {tolerance}: it must be finite")
            self.time = start_time
            self._master_tolerance = tolerance
        except BaseException as exc:
            self._failed("setupExperiment", exc)

    def enter_initialization_mode(self):
        try:
            if not self._out_of_order("enterInitializationMode", (INSTANTIATED,)):
                self._set_phase(INITIALISING)
        except BaseException as exc:
            self._failed("enterInitializationMode", exc)

    def exit_initialization_mode(self):
        try:
            if self._out_of_order("exitInitializationMode", (INITIALISING,)):
                return
            try:
                self.initialize()
            except BaseException as exc:
                self._error = f"initialisation refused: {_reason(exc)}"
                self._set_phase(ERROR)
                self._refuse(self._error)
                return
            self._set_phase(STEPPING)
            stack_defects.end_interpreter_before_extensions(self.resources, self.modelName)
        except BaseException as exc:
            self._failed("exitInitializationMode", exc)

    def terminate(self):
        try:
            if not self._out_of_order("terminate", (STEPPING, ERROR)):
                self._set_phase(TERMINATED)
        except BaseException as exc:
            self._failed("terminate", exc)

    # --- values ------------------------------------------------------------------------------

    _UNKNOWN = {float: math.nan, int: 0, bool: False, str: ""}

    #: Distinct value-reference lists whose readers are kept (a master asks for a few, each step).
    READERS_KEPT = 64

    def _get(self, vrs, kind):
        try:
            key = (kind, tuple(vrs))
            read = self._readers.get(key)
            if read is None:
                bad = self._bad_read(vrs, kind)
                if bad is not None:
                    self._refuse(bad, pending=True)
                    return self._read_each(vrs, kind)
                read = self._make_reader([self._names[vr] for vr in vrs], kind)
                if len(self._readers) < self.READERS_KEPT:
                    self._readers[key] = read
            values = read(self)
            if kind is str:
                values = [_utf8(v) for v in values]
            return values
        except BaseException as exc:
            self._failed(_GETTER[kind], exc)
            return [self._UNKNOWN[kind]] * _length(vrs)

    def _make_reader(self, names, kind):
        """A function of the slave returning the values of variables ``names`` as a list of
        ``kind`` (subclasses that keep values elsewhere than in attributes override it)."""
        return _reader(names, kind)

    def _bad_read(self, vrs, kind):
        """Why reading ``vrs`` as ``kind`` is refused (the first wrong reference), or None."""
        for vr in vrs:
            declared = self._kinds.get(vr)
            if declared is None:
                return (f"{_GETTER[kind]} refused: no variable has value reference {_vr_text(vr)} "
                        f"(returned {self._UNKNOWN[kind]!r})")
            if declared is not kind:
                name = self._names[vr]
                return (f"{_GETTER[kind]} refused: {name} (value reference {vr}) is a "
                        f"{self._by_name[name].type}, not {_GETTER[kind][3:]} (returned "
                        f"{self._UNKNOWN[kind]!r})")
        return None

    def _read_each(self, vrs, kind):
        out = []
        for vr in vrs:
            if self._kinds.get(vr) is kind:
                value = kind(getattr(self, self._names[vr]))
                out.append(_utf8(value) if kind is str else value)
            else:
                out.append(self._UNKNOWN[kind])
        return out

    def _set(self, vrs, values, kind):
        """Set ``values`` of ``vrs``: all of them, or (if any is refused) none."""
        call = _SETTER[kind]
        try:
            if self._phase is STEPPING:
                # What masters do at every step: the same references as before, each value within
                # bounds that _bad_write would accept (see _write_plan); anything else is judged
                # value by value below.
                key = (kind, tuple(vrs))
                plan = self._writers.get(key)
                if plan is not None:
                    names, lows, highs = plan
                    values = list(map(kind, values))
                    if (len(values) == len(names) and all(map(_LE, lows, values))
                            and all(map(_LE, values, highs))):
                        self.__dict__.update(zip(names, values))
                        return
                elif key not in self._writers and len(self._writers) < self.READERS_KEPT:
                    self._writers[key] = self._write_plan(kind, vrs)
            if self._out_of_order(call, (INSTANTIATED, INITIALISING, STEPPING)):
                return
            changes = []
            for vr, value in zip(vrs, values):
                refusal = self._bad_write(call, kind, vr, value)
                if refusal is not None:
                    more = len(vrs) - 1
                    self._refuse(refusal + (f" (nothing of this call of {len(vrs)} values was applied)"
                                            if more else ""), pending=True)
                    return
                changes.append((self._names[vr], kind(value)))
            for name, value in changes:
                setattr(self, name, value)
                if self._phase is not STEPPING:
                    self._explicit.add(name)
            if changes and self._phase is not STEPPING:
                try:
                    self.initial_outputs()
                except BaseException:
                    # Judged at exitInitializationMode, not here; an interrupt in this refresh of
                    # derived outputs must not make the applied values look refused.
                    pass
        except BaseException as exc:
            self._failed(call, exc)

    def _write_plan(self, kind, vrs):
        """How values of ``vrs`` may be set while stepping without asking _bad_write: (names, lows,
        highs) such that _bad_write accepts every value v with lows[i] <= v <= highs[i] at
        position i, or None where only _bad_write can tell (a reference it refuses whatever the
        value, a text, an input without input_bounds, an attribute that is not a plain one)."""
        if kind is str or type(self).__setattr__ is not object.__setattr__:
            return None
        names, lows, highs = [], [], []
        for vr in vrs:
            name = self._names.get(vr) if isinstance(vr, int) else None
            if (name is None or self._kinds[vr] is not kind or vr in self._outputs or vr in self._fixed
                    or hasattr(type(self), name)):
                return None
            low, high = -math.inf, math.inf         # NaN is outside: judged by _bad_write
            if self._guard is not None and self._by_name[name].causality == "input":
                bounds = self.input_bounds(name)
                if bounds is None:
                    return None
                low, high = bounds
            names.append(name)
            lows.append(low)
            highs.append(high)
        return tuple(names), lows, highs

    def _bad_write(self, call, kind, vr, value):
        """Why setting ``value`` on value reference ``vr`` is refused, or None."""
        name = self._names.get(vr)
        if name is None:
            return f"{call} refused: no variable has value reference {_vr_text(vr)}: the value was ignored"
        if self._kinds[vr] is not kind:
            return f"{call} refused: {name} is a {self._by_name[name].type}, not {call[3:]}: the value was ignored"
        if vr in self._outputs:
            return f"{call} refused: {name} is an output: only the FMU sets it (the value was ignored)"
        if self._phase is STEPPING and vr in self._fixed:
            return (f"{call} refused: {name} is a fixed parameter: it cannot be changed after "
                    f"initialisation (it stays {getattr(self, name)!r})")
        if kind is str and len(value) > MAX_STRING:
            return f"{call} refused: {name}: a text of {len(value)} characters (at most {MAX_STRING}): the value was ignored"
        if self._guard is not None and self._phase is STEPPING and self._by_name[name].causality == "input":
            # through the guard the setter can refuse it at once; without it the input is judged
            # at the next doStep, as before (the refusal then names the doStep)
            try:
                self.check_input(name, kind(value))
            except (Refusal, ValueError) as exc:
                kept = getattr(self, name)
                try:                      # say what it keeps only if that is a value it accepts
                    self.check_input(name, kept)
                    stays = f": {name} stays {kept:.6g}"
                except (Refusal, ValueError):
                    stays = ""
                return f"{call} refused: {exc} (the value was ignored{stays})"
        return None

    def get_real(self, vrs):
        return self._get(vrs, float)

    def get_integer(self, vrs):
        return self._get(vrs, int)

    def get_boolean(self, vrs):
        return self._get(vrs, bool)

    def get_string(self, vrs):
        return self._get(vrs, str)

    def set_real(self, vrs, values):
        self._set(vrs, values, float)

    def set_integer(self, vrs, values):
        self._set(vrs, values, int)

    def set_boolean(self, vrs, values):
        self._set(vrs, values, bool)

    def set_string(self, vrs, values):
        self._set(vrs, values, str)

    # --- stepping ----------------------------------------------------------------------------

    def do_step(self, current_time, step_size):
        try:
            t = self.time
            if (self._phase is STEPPING and self._pending is None and 0.0 <= step_size < _INF
                    and (current_time == t
                         or abs(current_time - t) <= STEP_FRACTION * step_size + TIME_ULPS * abs(t))
                    and (t + step_size != t or step_size == 0.0)):
                self.step(current_time, step_size)
                self.message = ""
                return True
            return self._refuse_step(current_time, step_size)
        except BaseException as exc:
            self._step_failed(current_time, exc)
            return False

    def _refuse_step(self, current_time, step_size):
        """Refuse a doStep that may not run (the checks of do_step's first test, spelt out)."""
        try:
            t = self.time
            if self._guard is not None and self._guard.interrupted():
                # the guard's second forwarding of a doStep whose first was interrupted before
                # this code began (stack_defects.Guard.interrupted): refused, nothing changed
                reason = ("interrupted (an exception raised as the call began: a Ctrl-C, a signal "
                          "handler's) before the call completed: nothing of it was applied")
            elif self._pending is not None:
                reason, self._pending = self._pending, None
            elif self._phase is not STEPPING:
                if self._phase is ERROR:
                    reason = f"the FMU is in the error state since: {self._error}"
                else:
                    reason = {INSTANTIATED: "the FMU is not initialised (call fmi2EnterInitializationMode "
                                            "and fmi2ExitInitializationMode first)",
                              INITIALISING: "the FMU is in initialisation mode (call "
                                            "fmi2ExitInitializationMode first)",
                              TERMINATED: "the FMU was terminated (fmi2Reset starts over)"}[self._phase]
            elif not 0.0 <= step_size < math.inf:
                reason = f"communication step size {step_size} s: it must be finite and not negative"
            elif t + step_size == t and step_size > 0:
                reason = (f"communication step size {step_size:g} s is below the resolution of time at "
                          f"t = {t:.9g} s: time would not move")
            else:
                reason = (f"doStep from t = {current_time!r} s, but the FMU is at t = {t!r} s: steps must "
                          "follow each other in time (restore a saved FMU state to go back)")
            self._refuse(f"doStep at t = {current_time:.9g} s refused: {reason}", status=Fmi2Status.discard)
        except BaseException as exc:
            self._failed("doStep", exc)
        return False

    def _step_failed(self, current_time, exc):
        if not isinstance(exc, (Refusal, ValueError, ArithmeticError, RuntimeError)):
            try:                        # interrupted half-way (KeyboardInterrupt, SystemExit...)
                self.abandon_step()
            except BaseException:
                pass
        try:
            self._refuse(f"doStep at t = {current_time:.9g} s refused: {_reason(exc)}",
                         status=Fmi2Status.discard)
        except BaseException:
            pass

    # --- FMU state ---------------------------------------------------------------------------

    @classmethod
    def _identity(cls) -> str:
        """The FMU a state belongs to: the private package (wcr version and code digest) and the
        model."""
        return f"{__name__.split('.')[0]}/{cls.__name__}"

    def _fields(self) -> dict:
        fields = {"fmu.identity": self._identity(), "fmu.guid": self._guid, "fmu.phase": self._phase,
                  "fmu.time": self.time, "fmu.tolerance": self._master_tolerance,
                  "fmu.explicit": "\n".join(sorted(self._explicit)), "fmu.pending": self._pending,
                  "fmu.error": self._error}
        for v in self.variables:
            fields[f"var.{v.name}"] = getattr(self, v.name)
        fields.update({f"core.{k}": v for k, v in self.get_core_state().items()})
        return fields

    def _check_owner(self, fields) -> None:
        """Raise StateError unless ``fields`` are a state of this FMU (model, code and GUID)."""
        identity = state_fields.require(fields, "fmu.identity", str, "text")
        if identity != self._identity():
            raise StateError(f"it is a state of {identity}, not of {self._identity()}")
        guid = state_fields.require(fields, "fmu.guid", str, "text")
        if guid != self._guid:
            raise StateError(f"it was saved by an FMU with GUID {guid!r}, this one's is {self._guid!r}")

    def _check_fields(self, fields) -> None:
        """Raise StateError unless ``fields`` are a state of this FMU that can be applied."""
        f = state_fields
        self._check_owner(fields)
        phase = f.require(fields, "fmu.phase", str, "text")
        if phase not in PHASES:
            raise StateError(f"field fmu.phase = {phase!r}: not an FMI state")
        f.require_float(fields, "fmu.time")
        tolerance = f.require(fields, "fmu.tolerance", (float, type(None)), "a float or none")
        if tolerance is not None:
            f.require_float(fields, "fmu.tolerance")
        explicit = f.require(fields, "fmu.explicit", str, "text")
        unknown = [n for n in explicit.split("\n") if n and n not in self._by_name]
        if unknown:
            raise StateError(f"field fmu.explicit names {unknown[0]!r}, which is no variable")
        for name in ("fmu.pending", "fmu.error"):
            text = f.require(fields, name, (str, type(None)), "text or none")
            if text is not None and len(text) > MAX_STRING:
                raise StateError(f"field {name}: a text of {len(text)} characters")
        # the reason is kept in the error state and after an fmi2Terminate from there
        if (phase == ERROR and fields["fmu.error"] is None) or \
                (fields["fmu.error"] is not None and phase not in (ERROR, TERMINATED)):
            raise StateError("fields fmu.phase and fmu.error disagree")
        for v in self.variables:
            name = f"var.{v.name}"
            if v.type == "Real":
                f.require_float(fields, name, finite=v.causality == "output" and phase == STEPPING)
            elif v.type == "Integer":
                f.require_int(fields, name, *INT32)
            elif v.type == "Boolean":
                f.require(fields, name, bool, "a boolean")
            else:
                text = f.require(fields, name, str, "text")
                if len(text) > MAX_STRING:
                    raise StateError(f"field {name}: a text of {len(text)} characters")
        if phase == STEPPING or (phase == TERMINATED and fields["fmu.error"] is None):
            # past initialisation every parameter passed the checks of exitInitializationMode:
            # the same range checks (the subclass's set_core_state repeats its own rules); an FMU
            # terminated from the error state keeps the reason, and may hold what was refused
            for v in self.variables:
                if v.causality == "parameter" and v.range is not None:
                    reason = range_refusal(v, fields[f"var.{v.name}"])
                    if reason is not None:
                        raise StateError(f"field var.{v.name}: {reason} (an initialised FMU cannot hold it)")
        core = {k[5:]: v for k, v in fields.items() if k.startswith("core.")}
        f.require_names({k: v for k, v in fields.items() if not k.startswith("core.")},
                        [k for k in self._fields_template()])
        self.check_core_state(core, {v.name: fields[f"var.{v.name}"] for v in self.variables}, fields)

    def _fields_template(self):
        return ["fmu.identity", "fmu.guid", "fmu.phase", "fmu.time", "fmu.tolerance", "fmu.explicit",
                "fmu.pending", "fmu.error"] + [f"var.{v.name}" for v in self.variables]

    def _apply(self, fields) -> None:
        self._set_phase(PHASES[PHASES.index(fields["fmu.phase"])])     # the constant itself
        self.time = fields["fmu.time"]
        self._master_tolerance = fields["fmu.tolerance"]
        self._explicit = {n for n in fields["fmu.explicit"].split("\n") if n}
        self._pending = fields["fmu.pending"]
        self._error = fields["fmu.error"]
        for v in self.variables:
            if v.causality != "output":
                setattr(self, v.name, fields[f"var.{v.name}"])
        self.set_core_state({k[5:]: v for k, v in fields.items() if k.startswith("core.")})
        self.restore_outputs({v.name: fields[f"var.{v.name}"] for v in self.variables
                              if v.causality == "output"})

    def _get_fmu_state(self):
        # Kept serialized: one bytes object of about 6 KB. pythonfmu 0.7.0 drops (never frees) the
        # state a master passes in for re-use (docs/reliability.md), so its size is what leaks.
        try:
            state = FmuState(self._identity(), owner=weakref.ref(self))
            state.trusted = True
            fields = self._fields()
            try:
                state.encoded = state_format.encode(fields)
            except StateError:          # LSODA's state: kept in this process only (solvers.InMemoryState)
                state.fields = fields
            return state
        except BaseException as exc:
            self._failed("getFMUstate", exc)
            return FmuState(self._identity(), refusal=f"getFMUstate had failed: {_reason(exc)}")

    def _set_fmu_state(self, state):
        try:
            if not isinstance(state, FmuState):
                other = getattr(state, "identity", None) if type(state).__name__ == "FmuState" else None
                raise Refusal("not an FMU state of this FMU" + (f" (it is one of {other})" if isinstance(other, str) else ""))
            if state.refusal is not None:
                raise Refusal(state.refusal)
            fields = state.fields if state.fields is not None else state_format.decode(state.encoded)
            if state.trusted:           # this process's own snapshot: only whose it is matters
                self._check_owner(fields)
            else:
                self._check_fields(fields)
            before = self._fields()
            try:
                self._apply(fields)
            except BaseException:
                self._apply(before)
                raise
        except BaseException as exc:
            self._failed("setFMUstate", exc)

    @classmethod
    def _fmu_state_to_bytes(cls, state):
        try:
            if not isinstance(state, FmuState) or state.refusal is not None:
                raise Refusal("not an FMU state of this FMU" if not isinstance(state, FmuState) else state.refusal)
            if state.encoded is None:
                state.encoded = state_format.encode(state.fields)
            return state.encoded
        except BaseException as exc:
            owner = state.owner() if isinstance(state, FmuState) and state.owner is not None else None
            if owner is not None:
                owner._failed("serializeFMUstate", exc)
            return b""

    @classmethod
    def _fmu_state_from_bytes(cls, data):
        try:
            fields = state_format.decode(data)
            identity = fields.get("fmu.identity")
            if identity != cls._identity():
                raise StateError(f"it is a state of {identity}, not of {cls._identity()}"
                                 if isinstance(identity, str) else "it carries no FMU identity")
            return FmuState(cls._identity(), fields)
        except BaseException as exc:
            try:
                refusal = f"the serialized state was refused: {_reason(exc)}"
                # through the guard, fmi2DeSerializeFMUstate returns fmi2Error at once (this call
                # names no instance: the guard in a call on this thread takes it)
                stack_defects.guard_refuse_any(Fmi2Status.error, f"deSerializeFMUstate refused: {refusal}")
                return FmuState(cls._identity(), refusal=refusal)
            except BaseException:
                return None

    # --- for subclasses ----------------------------------------------------------------------

    def initialize(self):
        pass

    def check_input(self, name, value):
        """Raise Refusal (or ValueError) if ``value`` is no valid value of input ``name``; called
        when an input is set while stepping through the guard (in initialisation mode a master
        may set inputs that are not ready yet: they are judged at the next doStep). Default: any
        value."""

    def input_bounds(self, name):
        """(low, high) such that check_input accepts every value v of input ``name`` with
        low <= v <= high, or None (then every value set is given to check_input). The
        setter then judges a value with two comparisons; one outside goes to check_input,
        which decides and words the refusal. Default: None."""
        return None

    def initial_outputs(self):
        """Refresh calculated outputs while the master sets values in initialisation mode
        (masters such as libcosim read them to initialise their connections)."""

    def step(self, t, h):
        raise NotImplementedError

    def abandon_step(self):
        """Undo whatever a step interrupted by an exception changed (default: nothing)."""

    def get_core_state(self) -> dict:
        """The subclass's own state as plain fields (see state_format.py)."""
        return {}

    def check_core_state(self, core: dict, values: dict, fields: dict) -> None:
        """Raise StateError unless ``core`` (the subclass's fields) can be applied together with
        the variable ``values`` of the same state."""
        state_fields.require_names(core, ())

    def set_core_state(self, core: dict) -> None:
        pass

    def restore_outputs(self, saved: dict) -> None:
        """Set the outputs after set_core_state restored the core: those the core determines are
        computed from it, and a saved value (``saved``: name -> value from the state) that
        differs from it is refused (StateError: the state was edited); the others must lie
        within what the FMU's laws can produce. Default (no output derived): the saved values."""
        for name, value in saved.items():
            setattr(self, name, value)


def same_value(a, b) -> bool:
    """``a`` and ``b`` are the same value, bit for bit where they are floats (NaN equals NaN)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b) or (a != a and b != b)
    return type(a) is type(b) and a == b


def require_derived(name: str, saved, computed) -> None:
    """Refuse a restored output ``name`` whose saved value is not the one its core gives."""
    if not same_value(saved, computed):
        raise StateError(f"field var.{name} = {saved!r}, but the state's own core gives {computed!r}: "
                         "an output is computed by the FMU, not restored (the state was edited)")


def _length(vrs) -> int:
    try:
        return len(vrs)
    except BaseException:
        return 0


def _reason(exc: BaseException) -> str:
    """The user's words for why a call failed with ``exc``."""
    if isinstance(exc, (Refusal, ValueError, ArithmeticError, RuntimeError)):
        text = str(exc)
        if isinstance(exc, ZeroDivisionError):
            text = f"a computation divided by zero ({text}): some parameter is too small or too large"
        elif isinstance(exc, OverflowError):
            text = f"a computation overflowed ({text}): some parameter or input is too large"
        return text
    if isinstance(exc, (KeyboardInterrupt, SystemExit, GeneratorExit)):
        return (f"interrupted ({type(exc).__name__}) before the call completed: nothing of it was "
                "applied")
    return f"internal error {type(exc).__name__}: {exc}"
