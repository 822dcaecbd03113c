"""What the FMI 3.0 slaves share (pythonfmu3): the adapter of a variable table, with refusals and
checked getters and setters by value reference. The robot's slave (fmi3_slave.py) and the waypoint
guide's (fmi3_guide.py) build on it; it imports nothing of the model or the solver, so that the
guide's FMU carries neither (nor the robot's compiled model).
"""
from __future__ import annotations

import math
import threading

from pythonfmu3 import Fmi3Status, Fmi3StepResult
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Variability
from pythonfmu3.variables import Boolean, Float64, Int32, String

from .. import stack_defects

_KINDS = {float: Float64, bool: Boolean, str: String, int: Int32}


def typed_accessors(kind, unknown):
    """A slave's ``get_<type>`` and ``set_<type>`` of the Python type ``kind`` (float, bool, str,
    int), by value reference (Table3Adapter._get and _set); ``unknown``: a refused get's value."""
    def get_values(self, vrs):
        return self._get(vrs, kind, unknown)

    def set_values(self, vrs, values):
        self._set(vrs, values, kind)
    return get_values, set_values


class Table3Adapter:
    """What the FMI 3.0 slaves share (the robot's and the guide's): variables registered from
    their table, refusals (``message``, the guard), and the getters and setters by value
    reference, each checked, a Float64 array's elements counted in the values (FMI 3.0)."""

    _TABLE: dict = {}
    #: Held by a set from its snapshot to its end: a host that calls one instance from two
    #: threads (which FMI leaves undefined) must not have a refused set's "all or nothing" undo
    #: a valid set another thread made meanwhile (2 of 40 runs of test_fmi3_guard's two-thread
    #: scenario ended with the valid torque lost). One lock for all instances: they share the GIL.
    _set_lock = threading.RLock()

    # --- registration from the table --------------------------------------------------------

    def _getter(self, name):
        return lambda: self._values[name]

    def _setter(self, name):
        return lambda value: self._set_value(name, value)

    def _register(self, v):
        if not hasattr(self, "_vr"):
            self._vr = {}
        options = dict(causality=getattr(Fmi3Causality, v.causality),
                       variability=getattr(Fmi3Variability, v.variability),
                       description=v.description, getter=self._getter(v.name),
                       setter=None if v.causality == "output" else self._setter(v.name))
        if v.initial is not None:
            options["initial"] = getattr(Fmi3Initial, v.initial)
        if v.type == "Real":
            var = Float64(v.name, unit=v.unit, **options)
        elif v.type == "Boolean":
            var = Boolean(v.name, **options)
        elif v.type == "Integer":
            var = Int32(v.name, **options)
        else:
            var = String(v.name, **options)
        self.register_variable(var)
        self._vr[v.name] = var.value_reference

    # --- refusals ---------------------------------------------------------------------------

    def _refuse(self, text, status=Fmi3Status.error):
        """Refuse the current call: ``message`` says why; through the guard the call returns
        ``status`` (Error; Discard for a step), else the next doStep is refused with it."""
        self._values["message"] = text
        self._refusals += 1
        line = f"{self.instance_name}: {text}"      # FMI 3.0's logger takes no format: verbatim
        try:
            if self._guard is not None and self._guard.refuse(int(status), line):
                return
        except BaseException:
            pass
        self._pending = text
        self.log(line, Fmi3Status.error)

    # Getters and setters by value reference, each checked (pythonfmu3's raise on an unknown
    # reference or a variable of another type, and call a missing setter: fmi3Fatal).

    @staticmethod
    def _size(var):
        """How many values ``var`` takes in a getter's or setter's array (1: a scalar)."""
        dimensions = getattr(var, "dimensions", None) or ()
        size = 1
        for d in dimensions:
            size *= int(d.start)
        return size

    def _get(self, vrs, kind, unknown):
        try:
            if kind is float:
                reason = self._fresh()
                if reason is not None:
                    self._refuse(f"get refused: {reason}")
            out = []
            for vr in vrs:
                var = self.vars.get(vr)
                if var is None or not isinstance(var, _KINDS[kind]):
                    self._refuse(f"get refused: value reference {vr} is no {_KINDS[kind].__name__} variable")
                    out.append(unknown)
                elif self._size(var) > 1:
                    out.extend(kind(x) for x in var.getter())
                else:
                    out.append(kind(var.getter()))
            return out
        except BaseException:
            return [unknown] * sum(self._size(self.vars[vr]) if vr in self.vars else 1 for vr in vrs)

    def _set(self, vrs, values, kind):
        try:
            sizes = []
            for vr in vrs:
                var = self.vars.get(vr)
                if var is None or not isinstance(var, _KINDS[kind]) or var.setter is None:
                    return self._refuse(f"set refused: value reference {vr} is no settable "
                                        f"{_KINDS[kind].__name__} variable (nothing of this call was applied)")
                sizes.append(self._size(var))
            values = list(values)
            if len(values) != sum(sizes):
                return self._refuse(f"set refused: {len(values)} values for variables of {sum(sizes)} elements "
                                    "(nothing of this call was applied)")
            with self._set_lock:
                before, refusals = dict(self._values), self._refusals
                offset = 0
                for vr, size in zip(vrs, sizes):
                    value = values[offset] if size == 1 else values[offset:offset + size]
                    offset += size
                    self.vars[vr].setter(value)
                    if self._refusals != refusals:
                        self._values = dict(before, message=self._values["message"])    # all or nothing
                        self._evaluated = None
                        return
        except BaseException:
            pass

    get_float64, set_float64 = typed_accessors(float, math.nan)
    get_boolean, set_boolean = typed_accessors(bool, False)
    get_string, set_string = typed_accessors(str, "")

    def _fresh(self):
        """None if the Float64 values may be read now, else why not (the robot: its model)."""
        return None

    # --- what both slaves do alike ----------------------------------------------------------

    def _attach_guard(self):
        """At instantiation: the FMU's C guard, where its binary is one (stack_defects.fmi3_guard),
        and the interpreter's end at exit registered (P15)."""
        try:
            self._guard = stack_defects.fmi3_guard(self.resources, type(self).__name__)
            stack_defects.fmi3_end_interpreter_before_extensions(self.resources, type(self).__name__)
        except BaseException:
            self._guard = None

    def enter_initialization_mode(self):
        try:
            self._phase = "initialisation"
        except BaseException:
            pass

    def terminate(self):
        self._phase = "terminated"

    def _step_refusal(self, step_size):
        """Why a doStep of ``step_size`` cannot be made (the refusal kept for it, not running, or
        a step size that is no finite non-negative number), or None."""
        if self._pending is not None:
            reason, self._pending = self._pending, None
            return reason
        if self._phase != "running" or not 0.0 <= step_size < math.inf:
            return f"not running or step size {step_size}"
        return None

    def _refused_step(self, current_time, reason):
        """Refuse the doStep at ``current_time`` (Discard: nothing changed) and keep no refusal
        for the next one."""
        self._refuse(f"doStep at t = {current_time:.9g} s refused: {reason}", Fmi3Status.discard)
        self._pending = None
        return Fmi3StepResult(status=Fmi3Status.discard)
