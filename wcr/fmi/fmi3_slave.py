"""The WallClimbingRobot as an FMI 3.0 FMU (pythonfmu3): co-simulation and model exchange in one
slave, over the same variable table (variables.ROBOT_VARIABLES) as the FMI 2.0 FMU.

* Co-simulation: doStep advances the same Integrator (solver/integrator.py) as the FMI 2.0 FMU.
* Model exchange: the host's solver integrates the 10 states; the derivatives and every output
  come from Model.evaluate (physics/model.py), which solves the normal forces' algebraic loop
  (Eqs. 1-4) inside the call, as the co-simulation step does. Event indicators: F_N1..F_N4 (a
  wheel lifts off where one crosses 0) and, for the paper's signs, ``sliding_margin`` (the
  divergence limit minus the largest lateral slip). At such an event the FMU asks the host to
  terminate (updateDiscreteStates: terminateSimulation) and says why in ``message``: the model
  is void beyond it, as the co-simulation FMU refuses the step.

What pythonfmu3 0.3.4 lets a slave do (read from its sources; wcr/stack_defects.py, pythonfmu3_*):
an exception leaving any callback is reported as fmi3Fatal (handle_py_exception), so no callback
here lets one out; only doStep can return a status (Fmi3StepResult.status). A refused call
changes nothing, keeps the reason in ``message`` and reports it to the FMU's C guard
(fmu_src/fmi3_guard.c, stack_defects.fmi3_guard), so that the call itself returns fmi3Error (a
refused doStep fmi3Discard). Without the guard (pythonfmu3's binary alone) the reason is logged
with status Error and the next doStep is refused with it (Discard).
"""
from __future__ import annotations

import math
import threading

from pythonfmu3 import Fmi3SlaveBase, Fmi3Status, Fmi3StepResult, ModelExchange, CoSimulation
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Variability
from pythonfmu3.variables import Boolean, Float64, Int32, String

from .. import stack_defects
from .._version import __version__
from ..physics.model import OUTPUT_NAMES, Model
from ..physics.parameters import INPUT_NAMES, PARAMETERS, Parameters, STATE_NAMES, WHEELS
from ..solver.integrator import Integrator, PAPER_SLIDING_LIMIT, check_input
from . import state_format
from .variables import ROBOT_VARIABLES, range_refusal

#: The derivative's unit of each state unit.
DERIVATIVE_UNITS = {"m": "m/s", "rad": "rad/s", "m/s": "m/s2", "rad/s": "rad/s2"}
#: Extra units the FMI 3.0 FMU declares beside variables.UNITS (its derivatives).
EXTRA_UNITS = {"rad/s2": {"rad": 1, "s": -2}}
#: Nominal magnitudes of the states for the host's error control (ME): metres of travel, a radian
#: of heading, the speeds of the paper's cases (<= 1 m/s), wheel speeds of tens of rad/s.
NOMINALS = {"X": 1.0, "Y": 1.0, "psi": 1.0, "v_x": 0.1, "v_y": 0.1, "omega": 0.1,
            "omega_r1": 10.0, "omega_r2": 10.0, "omega_r3": 10.0, "omega_r4": 10.0}
MARGIN = "sliding_margin"
_F_N = tuple(f"F_N{i}" for i in range(1, 5))
_STARTS = tuple(f"{n}_start" for n in STATE_NAMES)
_TABLE = {v.name: v for v in ROBOT_VARIABLES}
_KINDS = {float: Float64, bool: Boolean, str: String, int: Int32}


def derivative_name(state: str) -> str:
    return f"der({state})"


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


class Robot3Slave(Table3Adapter, Fmi3SlaveBase, ModelExchange, CoSimulation):
    """Both FMI 3.0 interfaces of the robot (a host instantiates one of them)."""

    _TABLE = _TABLE

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.version = __version__
        self.description = ("Four-wheeled wall-climbing robot (Chokshi & Mehta), wcr " + __version__ +
                            ", FMI 3.0: co-simulation and model exchange")
        self.time = 0.0
        self._values = {}
        for v in ROBOT_VARIABLES:
            self._values[v.name] = v.start if v.start is not None else (0.0 if v.type == "Real" else "")
            self._register(v)
        # FMI 3.0 requires the independent variable (after the table: value references 0..n-1
        # are the table's, as in the FMI 2.0 FMU)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, unit="s",
                                       description="Simulation time", getter=lambda: self.time, setter=None))
        self._vr["time"] = len(self.vars) - 1
        for name in STATE_NAMES:
            state = _TABLE[name]
            self._values[derivative_name(name)] = 0.0
            self.register_variable(Float64(
                derivative_name(name), causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                initial=Fmi3Initial.calculated, description=f"Time derivative of {name}",
                unit=DERIVATIVE_UNITS[state.unit], derivative=self._vr[name],
                getter=self._getter(derivative_name(name)), setter=None))
            self._vr[derivative_name(name)] = len(self.vars) - 1
        self._values[MARGIN] = PAPER_SLIDING_LIMIT
        self.register_variable(Float64(
            MARGIN, causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
            initial=Fmi3Initial.calculated, unit="m/s", getter=self._getter(MARGIN), setter=None,
            description=f"Paper's signs only: {PAPER_SLIDING_LIMIT:g} m/s minus the largest lateral "
                        "slip (event indicator: the variant diverges where it reaches 0)"))
        self._vr[MARGIN] = len(self.vars) - 1
        for name in _F_N:
            self.register_event_indicator(self._vr[name])
        self.register_event_indicator(self._vr[MARGIN])
        self._phase = "instantiated"
        self._pending = None
        self._refusals = 0              # refusals so far (a setter applies all values or none)
        self._attach_guard()
        self._integrator = None
        self._model = None
        self._evaluated = None          # (x, u) of the last evaluation
        self._inputs_at_event = None    # the inputs at the last event (ME)
        self._refresh()

    def _set_value(self, name, value):
        """Apply one value unless it is refused (then nothing changes)."""
        try:
            v = _TABLE.get(name)
            if v is None or v.causality == "output":
                return self._refuse(f"set refused: {name} is not settable")
            if v.variability == "fixed" and self._phase not in ("instantiated", "initialisation"):
                return self._refuse(f"set refused: {name} is a fixed parameter: it cannot be changed after "
                                    f"initialisation (it stays {self._values[name]!r})")
            if v.type == "Real":
                value = float(value)
                reason = range_refusal(v, value) if v.range is not None else None
                if reason is None and v.causality == "input":
                    try:
                        check_input(name, value)
                    except ValueError as exc:
                        reason = str(exc)
                if reason is not None:
                    return self._refuse(f"set refused: {reason} (it stays {self._values[name]!r})")
            elif v.type == "Boolean":
                value = bool(value)
            else:
                value = str(value)
                if len(value) > 1 << 16:
                    return self._refuse(f"set refused: {name}: a text of {len(value)} characters")
            if v.variability == "fixed" and v.type != "String":
                try:
                    trial = dict(self._values, **{name: value})
                    _model_of(trial)
                except ValueError as exc:
                    return self._refuse(f"set refused: {exc} (it stays {self._values[name]!r})")
            self._values[name] = value
            if self._phase in ("instantiated", "initialisation") and v.causality == "parameter":
                self._refresh()
            self._evaluated = None
        except BaseException as exc:        # nothing leaves a callback (fmi3Fatal otherwise)
            self._values["message"] = f"set of {name} refused: {type(exc).__name__}: {exc}"

    # --- the model --------------------------------------------------------------------------

    def _inputs(self):
        return tuple(self._values[n] for n in INPUT_NAMES)

    def _state(self):
        return [self._values[n] for n in STATE_NAMES]

    def _refresh(self):
        """Outputs, derivatives and event indicators at the current state and inputs."""
        try:
            model = self._model if self._model is not None else _model_of(self._values)
            x, u = self._state(), self._inputs()
            if self._phase in ("instantiated", "initialisation"):
                x = [self._values[s] for s in _STARTS]
                for name, value in zip(STATE_NAMES, x):
                    self._values[name] = value
            e = model.evaluate(x, u)
            for name, value in zip(OUTPUT_NAMES, e.outputs()):
                self._values[name] = value
            for name, value in zip(STATE_NAMES, e.derivatives):
                self._values[derivative_name(name)] = value
            self._values[MARGIN] = (PAPER_SLIDING_LIMIT - max(abs(s) for s in e.s_y)
                                    if model.paper_signs else PAPER_SLIDING_LIMIT)
            self._evaluated = (tuple(x), u)
            return None
        except BaseException as exc:
            self._evaluated = None
            return f"the model could not be evaluated: {exc}"

    def _current(self):
        """None if outputs, derivatives and event indicators are those of the current state and
        inputs, else why they cannot be."""
        if self._evaluated != (tuple(self._state()), self._inputs()):
            return self._refresh()
        return None

    def _evaluated_list(self, names, call):
        """The values ``names`` at the current state, or None after refusing ``call`` (Discard:
        the model cannot be evaluated there, or gives non-finite values; the host's solver may
        try a smaller step)."""
        reason = self._current()
        values = [float(self._values[n]) for n in names]
        if reason is None and not all(math.isfinite(v) for v in values):
            reason = "the model gives non-finite values at this state"
        if reason is not None:
            self._refuse(f"{call} at t = {self.time:.9g} s refused: {reason}", Fmi3Status.discard)
            return None
        return values

    # --- FMI calls --------------------------------------------------------------------------

    def exit_initialization_mode(self):
        try:
            self._model = _model_of(self._values)
            self._refresh()
            self._phase = "running"
            stack_defects.fmi3_end_interpreter_before_extensions(self.resources, type(self).__name__)
            u = self._inputs_at_event = self._inputs()
            lifted = [i for i in range(4) if not self._values[_F_N[i]] > 0]
            if u[4] > 0 and lifted:
                self._refuse("at the start values " + " and ".join(
                    f"wheel {i + 1} ({WHEELS[i]}, F_N{i + 1} = {self._values[_F_N[i]]:.3g} N)" for i in lifted)
                    + " would not touch the wall: the model assumes all four wheels touch the wall")
        except BaseException as exc:
            self._refuse(f"initialisation refused: {exc}")

    def set_time(self, time):
        try:
            self.time = float(time)
        except BaseException:
            pass

    def get_continuous_states(self):
        try:
            return [float(v) for v in self._state()]
        except BaseException:
            return [0.0] * len(STATE_NAMES)

    def set_continuous_states(self, values):
        try:
            values = [float(v) for v in values]
            bad = [f"{n} = {v!r}" for n, v in zip(STATE_NAMES, values) if not math.isfinite(v)]
            if bad:
                return self._refuse(f"fmi3SetContinuousStates refused: {', '.join(bad)}: states must be "
                                    "finite (nothing was applied)")
            for name, value in zip(STATE_NAMES, values):
                self._values[name] = value
        except BaseException:
            pass

    def get_number_of_continuous_states(self):
        return len(STATE_NAMES)

    def get_continuous_state_derivatives(self):
        try:
            values = self._evaluated_list([derivative_name(n) for n in STATE_NAMES],
                                          "fmi3GetContinuousStateDerivatives")
            return values if values is not None else [math.nan] * len(STATE_NAMES)
        except BaseException:
            return [math.nan] * len(STATE_NAMES)

    def get_nominals_of_continuous_states(self, size=len(STATE_NAMES)):
        return [NOMINALS[n] for n in STATE_NAMES]

    def get_event_indicators(self):
        try:
            values = self._evaluated_list([*_F_N, MARGIN], "fmi3GetEventIndicators")
            return values if values is not None else [math.nan] * 5
        except BaseException:
            return [math.nan] * 5

    def update_discrete_states(self):
        try:
            reason = self._current()
            if reason is not None:
                self._values["message"] = f"at t = {self.time:.9g} s {reason}: the simulation cannot go on"
                self.log(f"{self.instance_name}: {self._values['message']}", Fmi3Status.error)
                return stack_defects.Pythonfmu3DiscreteStates(terminate=True)
            lifted = [i + 1 for i in range(4) if not self._values[_F_N[i]] > 0]
            if lifted and self._values["F_a"] > 0:
                self._values["message"] = (f"at t = {self.time:.9g} s wheel(s) {lifted} lift off the wall "
                                           "(normal force <= 0): the model is void beyond")
                self.log(f"{self.instance_name}: {self._values['message']}", Fmi3Status.error)
                return stack_defects.Pythonfmu3DiscreteStates(terminate=True)
            if self._values[MARGIN] <= 0:
                self._values["message"] = (f"at t = {self.time:.9g} s the paper-signs variant diverged "
                                           f"(a lateral slip beyond {PAPER_SLIDING_LIMIT:g} m/s)")
                self.log(f"{self.instance_name}: {self._values['message']}", Fmi3Status.error)
                return stack_defects.Pythonfmu3DiscreteStates(terminate=True)
            result = stack_defects.Pythonfmu3DiscreteStates()
            if self._inputs() != self._inputs_at_event:     # stack_defects.fmusim_input_events
                result.valuesOfContinuousStatesChanged = True
                self._inputs_at_event = self._inputs()
            return result
        except BaseException:
            pass
        return stack_defects.Pythonfmu3DiscreteStates()

    def _fresh(self):
        return self._current()

    def do_step(self, current_time, step_size):
        try:
            reason = self._step_refusal(step_size)
            if reason is not None:
                return self._refused_step(current_time, reason)
            if self._integrator is None:
                self._integrator = Integrator(self._model, self._state(), self.time, float(self._values["rtol"]))
            t_end = max(current_time + step_size, self._integrator.t)
            published = self._integrator.advance(t_end, self._inputs())
            self.time = t_end
            values = self._integrator.published()
            for name, value in zip((*STATE_NAMES, *OUTPUT_NAMES), values):
                self._values[name] = value
            self._evaluated = None
            self._values["message"] = ""
            del published
            return Fmi3StepResult()
        except BaseException as exc:
            return self._refused_step(current_time, exc)

    # --- FMU state: data only (state_format), checked when read ---------------------------

    def _get_fmu_state(self):
        try:
            fields = {f"var.{k}": v for k, v in self._values.items() if isinstance(v, (float, bool, str))}
            fields.update({"fmu.time": float(self.time), "fmu.phase": self._phase,
                           "fmu.running": self._integrator is not None})
            if self._integrator is not None:
                fields.update({f"integrator.{k}": v for k, v in self._integrator.get_state().items()})
            return state_format.encode(fields)
        except BaseException as exc:
            self._refuse(f"getFMUState refused: {exc}")
            return b""

    def _set_fmu_state(self, state):
        try:
            fields = state_format.decode(state)
            values = {k[4:]: v for k, v in fields.items() if k.startswith("var.")}
            if set(values) != {k for k, v in self._values.items() if isinstance(v, (float, bool, str))}:
                raise ValueError("not a state of this FMU")
            self._check_state_values(values, fields)
            model = _model_of(values)
            integrator = None
            if fields["fmu.running"]:
                core = {k[len("integrator."):]: v for k, v in fields.items() if k.startswith("integrator.")}
                Integrator.check_state(core, model)
                integrator = Integrator(model, [0.0] * len(STATE_NAMES), core["t"], core["rtol"], core["solver_name"])
                integrator.set_state(core)
            self._values.update(values)
            self.time, self._phase = float(fields["fmu.time"]), str(fields["fmu.phase"])
            self._model = model if self._phase == "running" else None
            self._integrator, self._evaluated = integrator, None
            if self._guard is not None:         # its FMI 3.0 state follows the restored phase
                self._guard.restored(self._phase)
        except BaseException as exc:
            self._refuse(f"setFMUState refused: {exc}")

    def _check_state_values(self, values, fields):
        """Raise ValueError unless the saved ``values`` and FMU fields have this FMU's types and
        ranges (a state from bytes is data from outside: nothing of it is trusted)."""
        for name, value in values.items():
            kind = type(self._values[name])
            if type(value) is not kind:
                raise ValueError(f"field var.{name}: a {type(value).__name__}, not a {kind.__name__}")
            v = _TABLE.get(name)
            if kind is float and v is not None and v.range is not None and range_refusal(v, value):
                raise ValueError(f"field var.{name}: {range_refusal(v, value)}")
            if kind is float and not math.isfinite(value) and (v is None or v.causality == "output"):
                raise ValueError(f"field var.{name} = {value}: not finite")
            if kind is str and len(value) > 1 << 16:
                raise ValueError(f"field var.{name}: a text of {len(value)} characters")
        if fields.get("fmu.phase") not in ("instantiated", "initialisation", "running", "terminated"):
            raise ValueError("field fmu.phase: not a phase of this FMU")
        time = fields.get("fmu.time")
        if type(time) is not float or not math.isfinite(time):
            raise ValueError("field fmu.time: not a finite float")
        if type(fields.get("fmu.running")) is not bool:
            raise ValueError("field fmu.running: not a boolean")

    @staticmethod
    def _fmu_state_to_bytes(state):
        return bytes(state) if isinstance(state, (bytes, bytearray)) else b""

    @staticmethod
    def _fmu_state_from_bytes(data):
        """The bytes, once they read as a state of this format (else fmi3DeserializeFMUState is
        refused through the guard, and the bytes kept for fmi3SetFMUState to refuse)."""
        try:
            data = bytes(data)
            state_format.decode(data)
        except BaseException as exc:
            try:
                stack_defects.guard_refuse_any(int(Fmi3Status.error), f"fmi3DeserializeFMUState refused: {exc}")
            except BaseException:
                pass
        return data


def _model_of(values) -> Model:
    """The model of the parameter values in ``values``; ValueError names a bad one."""
    return Model(Parameters(**{p.name: values[p.name] for p in PARAMETERS}), bool(values["paper_signs"]))
