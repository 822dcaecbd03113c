"""A pythonfmu slave whose variables come from a variable table (see variables.py).

It supplies what every FMU of this project needs and pythonfmu leaves out: registration from the
table, fast value access, refusal of fixed parameters after initialisation, whole-state save and
serialisation, and the mapping of errors to FMI statuses with a readable ``message`` output.

Error mapping, within what pythonfmu 0.7.0 can do (measured):
* doStep returning False is reported as fmi2Discard with fmi2Terminated: FMI's "cannot go on".
* Any Python exception becomes fmi2Fatal, and pythonfmu's clean-up then releases the instance's
  Python objects a second time at fmi2FreeInstance, which corrupts the heap (a fuzz test crashed
  the host this way). So no callback here ever raises.
* Other calls can only return fmi2OK. A refusal outside doStep (invalid parameters at
  exitInitializationMode, an unknown value reference, a fixed parameter set after
  initialisation) is therefore logged with status Error, kept in the String output ``message``,
  and the next doStep is refused with it (Discard), so no master can miss it.
"""
from __future__ import annotations

import math
import operator
import pickle
import sys
import traceback

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability

from .. import stack_defects
from .._version import __version__
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

_TYPES = {"Real": Real, "Boolean": Boolean, "Integer": Integer, "String": String}


def _reader(names, kind):
    """A function returning the values of attributes ``names`` of a slave as a list of ``kind``.
    Reals are returned as stored (pythonfmu's binary reads them with PyFloat_AsDouble, which takes
    any number); the other types are converted, as their FMI types require."""
    getter = operator.attrgetter(*names)
    if len(names) == 1:
        return (lambda slave: [getter(slave)]) if kind is float else (lambda slave: [kind(getter(slave))])
    if kind is float:
        return lambda slave: list(getter(slave))
    return lambda slave: list(map(kind, getter(slave)))


class Refusal(Exception):
    """A request the FMU refuses; the message is for the user."""


class TableSlave(Fmi2Slave):
    """Base of the project's slaves. Subclasses set ``variables`` and implement ``initialize``
    (after parameters are set), ``step(t, h)`` and ``get_core_state``/``set_core_state``."""

    variables: tuple = ()
    version = __version__           # written to modelDescription.xml: the wcr that built the FMU

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        stack_defects.balance_loader_namespace_reference(cls.__module__)

    def __init__(self, **kwargs):
        stack_defects.install_exit_guard()
        super().__init__(**kwargs)
        stack_defects.pin_own_binary(self.resources, self.modelName)
        self._names = {}
        self._fixed = set()
        for vr, v in enumerate(self.variables):
            setattr(self, v.name, v.start if v.start is not None else 0.0)
            options = {"causality": getattr(Fmi2Causality, v.causality),
                       "variability": getattr(Fmi2Variability, v.variability),
                       "description": v.description}
            if v.initial is not None:
                options["initial"] = getattr(Fmi2Initial, v.initial)
            if v.start is not None and v.initial != "calculated":
                options["start"] = v.start
            self.register_variable(_TYPES[v.type](v.name, **options))
            self._names[vr] = v.name
            if v.variability in ("fixed", "constant"):
                self._fixed.add(vr)
        self._readers = {}              # (type, value references) -> function reading their values
        self._initialized = False
        self._pending = None            # a refusal outside doStep, reported by the next doStep
        self._explicit = set()          # names the master set before initialisation
        self._master_tolerance = None   # from fmi2SetupExperiment, if given
        self.time = 0.0

    # --- initialisation -------------------------------------------------------------------

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.time = float(start_time)
        self._master_tolerance = tolerance

    def exit_initialization_mode(self):
        try:
            self.initialize()
            self._initialized = True
        except Exception as exc:
            self._refuse(f"initialisation refused: {exc}")

    # --- values ------------------------------------------------------------------------------

    _UNKNOWN = {float: math.nan, int: 0, bool: False, str: ""}

    #: Distinct value-reference lists whose readers are kept (a master asks for a few, each step).
    READERS_KEPT = 64

    def _get(self, vrs, kind):
        key = (kind, tuple(vrs))
        read = self._readers.get(key)
        if read is None:
            names = self._names
            unknown = [vr for vr in vrs if vr not in names]
            if unknown:
                self._refuse(f"no variable has value reference {unknown[0]} (returned "
                             f"{self._UNKNOWN[kind]!r})", pending=True)
                return [kind(getattr(self, names[vr])) if vr in names else self._UNKNOWN[kind]
                        for vr in vrs]
            read = _reader([names[vr] for vr in vrs], kind)
            if len(self._readers) < self.READERS_KEPT:
                self._readers[key] = read
        return read(self)

    def _set(self, vrs, values, kind):
        for vr, value in zip(vrs, values):
            name = self._names.get(vr)
            if name is None:
                self._refuse(f"no variable has value reference {vr}: the value was ignored", pending=True)
                continue
            if self._initialized and vr in self._fixed:
                self._refuse(f"{name} is a fixed parameter: it cannot be changed after initialisation "
                             f"(it stays {getattr(self, name)!r})", pending=True)
                continue
            setattr(self, name, kind(value))
            if not self._initialized:
                self._explicit.add(name)
                try:
                    self.initial_outputs()
                except Exception:
                    pass              # judged at exitInitializationMode, not here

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
            if self._pending is not None:
                pending, self._pending = self._pending, None
                raise Refusal(pending)
            if not self._initialized:
                raise Refusal(self.message or "doStep before the end of initialisation")
            if not (math.isfinite(step_size) and step_size >= 0):
                raise Refusal(f"communication step size {step_size} s: it must be finite and not negative")
            if abs(current_time - self.time) > 1e-9 * max(1.0, abs(self.time)):
                raise Refusal(f"doStep from t = {current_time:.9g} s, but the FMU is at t = {self.time:.9g} s: "
                              "steps must follow each other in time (restore a saved FMU state to go back)")
            self.step(self.time, step_size)
        except Exception as exc:
            detail = "" if isinstance(exc, (Refusal, ValueError, ArithmeticError, RuntimeError)) else \
                "\n" + traceback.format_exc()
            self._refuse(f"doStep at t = {current_time:.9g} s refused: {exc}{detail}")
            return False
        self.message = ""
        return True

    def _refuse(self, text, pending=False):
        self.message = text
        if pending:
            self._pending = text
        self.log(f"{self.instance_name}: {text}", Fmi2Status.error)

    # --- FMU state ---------------------------------------------------------------------------

    def _get_fmu_state(self):
        try:
            values = {v.name: getattr(self, v.name) for v in self.variables}
            return {"format": "wcr-fmu-state-1", "values": values, "time": self.time,
                    "initialized": self._initialized, "explicit": set(self._explicit),
                    "tolerance": self._master_tolerance, "core": self.get_core_state()}
        except Exception as exc:
            self._refuse(f"getFMUstate failed: {exc}", pending=True)
            return None

    def _set_fmu_state(self, state):
        try:
            if not isinstance(state, dict) or state.get("format") != "wcr-fmu-state-1":
                raise Refusal("not an FMU state of this FMU")
            for name, value in state["values"].items():
                setattr(self, name, value)
            self.time = state["time"]
            self._initialized = state["initialized"]
            self._explicit = set(state["explicit"])
            self._master_tolerance = state["tolerance"]
            self.set_core_state(state["core"])
            self._pending = None
        except Exception as exc:
            self._refuse(f"setFMUstate refused: {exc}", pending=True)

    # The FMU state is this FMU's own pickle: restore only states it serialised itself.
    @staticmethod
    def _fmu_state_to_bytes(state):
        try:
            return pickle.dumps(state, protocol=4)
        except Exception:
            return b""

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return pickle.loads(bytes(data))
        except Exception:
            return None

    # --- for subclasses ----------------------------------------------------------------------

    def initialize(self):
        pass

    def initial_outputs(self):
        """Refresh calculated outputs while the master sets values in initialisation mode
        (masters such as libcosim read them to initialise their connections)."""

    def step(self, t, h):
        raise NotImplementedError

    def get_core_state(self):
        return None

    def set_core_state(self, state):
        pass
