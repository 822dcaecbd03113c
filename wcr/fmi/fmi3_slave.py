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

from pythonfmu3 import Fmi3SlaveBase, Fmi3Status, Fmi3StepResult, ModelExchange, CoSimulation
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Variability
from pythonfmu3.variables import Float64

from .. import stack_defects
from .._version import __version__
from ..physics.model import OUTPUT_NAMES, Model
from ..physics.parameters import INPUT_NAMES, PARAMETERS, Parameters, STATE_NAMES, WHEELS
from ..solver.integrator import Integrator, PAPER_SLIDING_LIMIT, check_input
from . import state_format
from .fmi3_adapter import Table3Adapter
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


def derivative_name(state: str) -> str:
    return f"der({state})"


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
