"""The WallClimbingRobot FMU's behaviour: parameters and start values in, the core's integrator
stepped by doStep, every published output refreshed at the end of each step."""
from __future__ import annotations

import math
import operator

import numpy as np
from pythonfmu.enums import Fmi2Status

from .. import stack_defects
from .._version import __version__
from ..solver.integrator import INPUT_NOISE, Integrator, check_input, input_bounds, same_inputs
from ..physics import jit
from ..physics.model import OUTPUT_NAMES, Model
from ..physics.parameters import INPUT_NAMES, PARAMETERS, Parameters, STATE_NAMES, WHEELS
from ..solver import state_fields
from ..solver.solvers import AHEAD_STEPS
from ..solver.state_fields import StateError
from .slave import STEPPING, TERMINATED, Refusal, TableSlave, require_derived
from .variables import ROBOT_VARIABLES

_STATES = STATE_NAMES
_F_N = len(STATE_NAMES) + OUTPUT_NAMES.index("F_N1")      # where F_N1..F_N4 are in the published list
_PUBLISHED = STATE_NAMES + OUTPUT_NAMES
_STARTS = tuple(f"{name}_start" for name in STATE_NAMES)
_read_inputs = operator.attrgetter(*INPUT_NAMES)          # slave -> tuple of the input values
#: the same from the slave's __dict__ (inputs are plain attributes): a dict lookup per input
#: instead of a generic attribute lookup each (0.1 us a step)
_held_inputs = operator.itemgetter(*INPUT_NAMES)
_PUBLISHED_INDEX = {name: i for i, name in enumerate(_PUBLISHED)}
_INF = math.inf
_INPUT_SET = frozenset(INPUT_NAMES)
#: Rows of published values computed ahead for the guard (see RobotSlave._fill_ahead): at most
#: this many at once (256 x 36 values, 74 KB per instance). A row costs one compiled evaluation
#: (about 0.2 us), a read the guard cannot answer a call into Python (about 3 us).
AHEAD_ROWS = 256
AHEAD_FIRST = 8                  # rows computed at first; doubled while the master reads them all
_H = stack_defects.AHEAD_HEADER
_VALID, _READS, _REACH, _LAST, _FROM, _STEP = (stack_defects.AHEAD_VALID, stack_defects.AHEAD_READS,
                                               stack_defects.AHEAD_REACH, stack_defects.AHEAD_LAST,
                                               stack_defects.AHEAD_FROM, stack_defects.AHEAD_STEP)
_notes_logged = 0                   # how many of jit.NOTES were logged in this process


def fmu_description() -> str:
    return (f"Four-wheeled wall-climbing robot (Chokshi & Mehta), wcr {__version__}: consistent-sign "
            "model by default; paper_signs = true selects the printed signs (diverges)")


class RobotSlave(TableSlave):
    variables = ROBOT_VARIABLES
    version = __version__
    description = fmu_description()

    # The published outputs (state, slips, forces, accelerations) live in one list, as the
    # compiled model returns them, not in 32 attributes: getReal of exactly those outputs (what
    # masters ask at every step) returns a copy of the list; reads of single outputs go through
    # one property per output (_published_property, below the class). That spares the 32
    # attribute writes of each step (1 us measured) and their 32 reads in getReal. The list is
    # made when first read after a step (_values): a master that only steps (Ecos without
    # connections) never pays for it. (Properties, not __getattr__: a class with __getattr__
    # makes every attribute access of the instance slower, pythonfmu's lookup of do_step
    # included, and keeps the interpreter from specialising them; 0.5 us per step in Ecos.)

    def __init__(self, **kwargs):
        self._list = [0.0] * len(_PUBLISHED)      # before TableSlave sets the start values
        super().__init__(**kwargs)
        self.integrator = None
        self._adopt_published()
        self._published_vrs = [vr for vr, name in sorted(self._names.items()) if name in _PUBLISHED_INDEX]
        assert [self._names[vr] for vr in self._published_vrs] == list(_PUBLISHED)
        self._inputs_held = None
        self._list_readers = {}         # value references -> reader of the published list (get_real)
        self._message_after_move = ""   # see _catch_up
        # where do_step tells the guard that the next steps may only move time (None: no guard)
        self._window = self._guard.window() if self._guard is not None else None
        # where do_step leaves the published values at the times the guard's next steps reach
        # (None: no guard, or one that answers no read itself; see _fill_ahead)
        self._ahead = self._ahead_times = self._ahead_values = None
        self._ahead_rows = AHEAD_FIRST  # how many rows the next fill computes
        self._ahead_filled = 0          # how many the last one did
        self._ahead_guesses = (None, None)  # its guesses of the times (_next_times)
        self._ahead_kind = None         # of master, once known: "added" or "counted"
        self._ahead_for = None          # (solver, its horizon, the inputs) the rows were made for
        self._grid_origin = 0.0         # the start time (initialize)
        self._window_end = 0.0          # where do_step last opened the window to
        # where the slave leaves the inputs its integrator holds, whose sets within its rounding
        # noise the guard keeps while the window is open (see _open_window)
        self._noise = None
        if self._window is not None:
            vrs = {name: vr for vr, name in self._names.items()}
            lows, highs = zip(*(input_bounds(n) for n in INPUT_NAMES))
            block = self._guard.noise([vrs[n] for n in INPUT_NAMES], lows, highs, INPUT_NOISE)
            self._noise = np.frombuffer(block, dtype=np.float64) if block is not None else None
            block = self._guard.ahead(self._published_vrs, AHEAD_ROWS)
            if block is not None:
                self._ahead = np.frombuffer(block, dtype=np.float64)
                self._ahead_times = self._ahead[_H:_H + AHEAD_ROWS]
                self._ahead_values = self._ahead[_H + AHEAD_ROWS:]
        self.initial_outputs()          # outputs of the start values from the start
        self._log_notes()

    def _log_notes(self):
        """Log, once per process, what loading the code and the compiled model had to say (an
        unusable cache, a compiled model that does not fit this machine; see jit.NOTES)."""
        global _notes_logged
        for note in jit.NOTES[_notes_logged:]:
            self.log(f"{self.instance_name}: {note}", Fmi2Status.warning)
        _notes_logged = len(jit.NOTES)

    def _adopt_published(self):
        """A list of the published values of its own (the old one may be the integrator's
        cached outputs, which a write through a property must not change)."""
        self._values = list(self._values)

    @property
    def _values(self):
        """The published values (state, then model.OUTPUT_NAMES) at the FMU's time."""
        values = self._list
        if values is None:              # stepped since they were last read
            values = self._list = self.integrator.published()
        return values

    @_values.setter
    def _values(self, values):
        self._list = values

    def get_real(self, vrs):
        # What masters ask at every step, in one call level: exactly the published outputs (a
        # copy of the list) or a list of them read before (a reader of the list, made once
        # TableSlave._get has judged those references). Anything else, and any failure, takes
        # TableSlave's path. First, where the guard made steps that only moved time since the
        # slave's last call, it hands their time to this call in window[0] instead of telling
        # it with a doStep of its own (fmi2GetReal in fmu_src/fmi2_guard.c): the slave moves
        # there as that doStep would (_catch_up), before anything is read; if it cannot, the
        # read is refused and the guard tells the time later.
        try:
            window = self._window
            if window is not None and window[0] > self.time:
                self._catch_up(window[0])
                if self._ahead is not None:         # the master went past the rows computed ahead
                    self._refill_ahead()
            values = self._list
            if values is None:              # stepped since they were last read
                values = self._list = self.integrator.published()
            if vrs == self._published_vrs:
                return values[:]
            read = self._list_readers.get(tuple(vrs))
            if read is not None:
                return read(values)
        except BaseException as exc:
            if self._ahead is not None:
                self._ahead[_VALID] = 0.0           # nothing answered from them any more
            if self._window is not None and self._window[0] > self.time:
                self._window[0] = self.time         # not moved: the guard tells it later
                self._failed("getReal", exc)
                self._message_after_move = self.message
                return [math.nan] * len(vrs)
        values = super().get_real(vrs)
        try:
            key = tuple(vrs)
            if ((float, key) in self._readers and key not in self._list_readers
                    and len(self._list_readers) < self.READERS_KEPT):
                names = [self._names[vr] for vr in key]
                if names and all(name in _PUBLISHED_INDEX for name in names):
                    self._list_readers[key] = _list_reader(names)
        except BaseException:
            pass
        return values

    def _make_reader(self, names, kind):
        if kind is float and names and all(name in _PUBLISHED_INDEX for name in names):
            read = _list_reader(names)
            return lambda slave: read(slave._values)
        return super()._make_reader(names, kind)

    def _apply(self, fields):
        super()._apply(fields)
        self._adopt_published()
        self._message_after_move = ""

    def _model(self, values=None) -> Model:
        """The model of the parameters in ``values`` (a name -> value mapping; default: the
        slave's attributes); ParameterError names the first that breaks its rule."""
        get = values.__getitem__ if values is not None else (lambda name: getattr(self, name))
        return Model(Parameters(**{p.name: get(p.name) for p in PARAMETERS}), bool(get("paper_signs")))

    def initial_outputs(self):
        """The outputs of the start values (and the inputs as set), before the first step."""
        x0 = [getattr(self, name) for name in _STARTS]
        u = tuple(v if math.isfinite(v) else 0.0 for v in _read_inputs(self))
        self._values = [*x0, *self._model().evaluate(x0, u).outputs()]

    def check_input(self, name, value):
        check_input(name, value)

    def input_bounds(self, name):
        return input_bounds(name)

    def initialize(self):
        model = self._model()
        rtol = self.rtol
        if "rtol" not in self._explicit and self._master_tolerance is not None and self._master_tolerance > 0:
            rtol = float(self._master_tolerance)
        integrator = Integrator(model, [getattr(self, name) for name in _STARTS], self.time, rtol)
        # Inputs are judged at each doStep: during initialisation a master may not have set them
        # yet (libcosim initialises connections from outputs that are still 0).
        held = tuple(v if math.isfinite(v) else 0.0 for v in _read_inputs(self))
        x = integrator.x
        values = [*x, *model.evaluate(x, held).outputs()]
        if held[4] > 0:
            lifted = [i for i in range(4) if not values[_F_N + i] > 0]
            if lifted:
                raise Refusal("at the start values " + " and ".join(
                    f"wheel {i + 1} ({WHEELS[i]}, F_N{i + 1} = {values[_F_N + i]:.3g} N)"
                    for i in lifted) + " would not touch the wall (with F_a = "
                    f"{held[4]:g} N): the model assumes all four wheels touch the wall")
        self.integrator, self._inputs_held, self._values = integrator, held, values
        self._grid_origin = self.time           # where a master counting its steps starts
        self.rtol = integrator.rtol
        self._log_notes()

    def do_step(self, current_time, step_size):
        try:
            window = self._window
            if window is not None:
                # what the guard did since the slave's last call, handed to this doStep (fmi2DoStep
                # in fmu_src/fmi2_guard.c) instead of calls of its own: the time of its steps that
                # only moved time, then the inputs it kept (an exception leaves both where they
                # are: the guard tells them later)
                if window[0] > self.time:
                    self._catch_up(window[0])
                    window[0] = math.nan
                noise = self._noise
                if noise is not None and noise[0] < 0.0:
                    self._take_kept(noise)
            # The usual step, from the FMU's own time forward: TableSlave.do_step's checks for it,
            # and step's work, in one call (each Python call level costs about 0.1 us a step).
            # Anything else takes the general path.
            if (current_time == self.time and self._phase is STEPPING and self._pending is None
                    and 0.0 < step_size < _INF):
                t_end = current_time + step_size
                if t_end != current_time:           # time moves
                    integrator = self.integrator
                    u = _held_inputs(self.__dict__)
                    s = integrator._solver
                    held = _holds(u, integrator.u)
                    if integrator._lazy and s is not None and t_end <= s.t and held:
                        # Integrator.advance_lazily's first case (inputs within its rounding noise
                        # of those it holds: its general path, which ends the same)
                        integrator._published = None
                        integrator.t = integrator._pending = t_end
                    else:
                        integrator.advance_lazily(t_end, u)
                        s = integrator._solver
                        held = _holds(u, integrator.u)
                    if window is not None and integrator._lazy and s is not None and t_end <= s.t and held:
                        # the state at t_end pending within the solver's last step: the next
                        # steps up to the end of the solver's steps taken ahead (look_ahead:
                        # those the inputs held will take, in one compiled call), the inputs
                        # unchanged, would only move time: the guard makes them in C, telling
                        # the time before any other call
                        look = getattr(s, "look_ahead", None)
                        if look is not None and integrator.max_steps > AHEAD_STEPS:
                            look(integrator._sliding_limit())
                        end = getattr(s, "horizon", s.t)
                        if self._ahead is not None:
                            # for a master that reads: beyond the solver's last step only as far
                            # as the rows answer its reads (a read beyond them is Python's)
                            last = self._fill_ahead(s, current_time, t_end, step_size)
                            if last is not None and last < end:
                                end = max(s.t, last)
                        self._window_end = end
                        self._open_window(t_end, end)
                    self._inputs_held, self.time, self._list = integrator.u, t_end, None
                    self.message = ""
                    return True
            if step_size != step_size and self._window is not None:
                end = self._guard.catch_up()
                if end == end:
                    return self._catch_up(end)
            return TableSlave.do_step(self, current_time, step_size)
        except BaseException as exc:
            self._step_failed(current_time, exc)
            return False

    def _fill_ahead(self, s, t, t_end, h):
        """After a step from t to t_end = t + h, the FMU at t_end within the solver's last step
        s: leave in the guard's block (Guard.ahead) the published values at t_end and at the
        times the master's next steps will likely reach up to s.t (:func:`_next_times`), by the
        compiled evaluation a read there would make (observe), the same numbers: the guard
        answers reads at those times itself (it compares times exactly, so a wrong guess only
        leaves a read to Python). Only for a master that read since the last fill; as many
        rows as it read of the last one's, doubled while it read them all (AHEAD_ROWS at most);
        the times of one kind of master once the last row it read was of that kind alone, then
        also over the solver's steps taken ahead (its horizon). Returns the last row's time, or
        None where no rows were made."""
        ahead = self._ahead
        ahead[_VALID] = 0.0
        reads, reach, last = ahead[_READS], ahead[_REACH], ahead[_LAST]
        ahead[_READS] = ahead[_REACH] = 0.0
        filled, self._ahead_filled = self._ahead_filled, 0
        if filled:
            if reach >= filled:
                self._ahead_rows = min(2 * self._ahead_rows, AHEAD_ROWS)
            elif reach * 2 < filled:
                self._ahead_rows = max(self._ahead_rows // 2, 1)
                self._ahead_kind = None
            added, counted = self._ahead_guesses
            if reach and added is not None and counted is not None:
                in_added, in_counted = last in added, last in counted
                if in_added != in_counted:
                    self._ahead_kind = "counted" if in_counted else "added"
        if not reads:
            return
        kind = self._ahead_kind
        fill = getattr(s, "observe_ahead", None) if kind is not None else None
        try:
            if fill is not None:
                # the kind of master known: its times (as _next_times makes them) and their rows
                # in one compiled call
                grid = _grid(self._grid_origin, t, t_end, h) if kind == "counted" else None
                self._ahead_guesses = (None, None)
                counted, start, size, first = (True, self._grid_origin, grid[1], grid[0]) if grid \
                    else (False, 0.0, h, t_end)
                n = fill(counted, start, size, first, self._ahead_rows, self._ahead_times, self._ahead_values)
            else:
                added, counted = self._ahead_guesses = _next_times(self._grid_origin, t, t_end, h, s.t,
                                                                   self._ahead_rows, kind)
                if counted is None or counted == added:
                    times = added
                elif added is None:
                    times = counted
                else:
                    times = sorted(set(added).union(counted))[:self._ahead_rows]
                n = len(times)
                self._ahead_times[:n] = times
                s.observe_many(self._ahead_times[:n], self._ahead_values[:n * len(_PUBLISHED)])
        except (AttributeError, ValueError, TypeError):     # a solver without them: reads as before
            return
        ahead[_VALID] = n
        self._ahead_filled = n
        self._ahead_for = (s, getattr(s, "horizon", s.t), self.integrator.u)
        return self._ahead_times[n - 1] if n else None

    def set_real(self, vrs, values):
        message = self.message
        self._set(vrs, values, float)
        if self._window is not None and self.message is message:      # accepted
            self._reopen_window(vrs)

    def _reopen_window(self, vrs):
        """After an accepted fmi2SetReal of inputs, which the guard forwarded (it closed the
        window and the rows ahead first): where the values set are the inputs the integrator holds
        or within its rounding noise of them (same_inputs: fmpy's interpolation between two equal
        table values flips a last bit now and then), the model is as before, so the window opens
        again, and the rows computed ahead for this solver step and these inputs are valid again."""
        integrator = self.integrator
        if integrator is None or self._phase is not STEPPING or self._pending is not None:
            return
        s = integrator._solver
        if not (integrator._lazy and s is not None and integrator.t == self.time <= s.t
                and all(self._names.get(vr) in _INPUT_SET for vr in vrs)
                and _holds(_held_inputs(self.__dict__), integrator.u)):
            return
        end = s.t
        horizon = getattr(s, "horizon", end)
        if self._ahead is not None and self._ahead_filled and self._ahead_for == (s, horizon, integrator.u):
            self._ahead[_VALID] = self._ahead_filled
            # as far as do_step opened it (within the steps the solver has taken ahead)
            end = min(max(end, self._window_end), horizon)
        self._open_window(self.time, end)

    def _open_window(self, t, end):
        """Tell the guard that the steps from t up to ``end`` only move time (fmi2DoStep), and
        which inputs its integrator holds (Guard.noise)."""
        noise = self._noise
        if noise is not None:
            noise[1:1 + len(INPUT_NAMES)] = self.integrator.u
            noise[0] = 1.0
        self._window[0], self._window[1] = t, end

    def _take_kept(self, noise):
        """Take the inputs the guard kept (sets within the integrator's rounding noise, each
        within the bounds the setter accepts while stepping: Guard.noise) and hands to this
        doStep, as its fmi2SetReal of them would have, then tell it so (noise[0] = 0)."""
        n = len(INPUT_NAMES)
        values = self.__dict__
        for j, name in enumerate(INPUT_NAMES):
            v = noise[1 + n + j]
            if v == v:
                values[name] = v
        noise[0] = 0.0

    def _refill_ahead(self):
        """In a read the guard could not answer, the FMU moved to the guard's time: the rows
        from here (_fill_ahead), guessed from the guard's last step where it ended here."""
        ahead = self._ahead
        t, h = ahead[_FROM], ahead[_STEP]
        s = self.integrator._solver
        if h > 0 and t + h == self.time and s is not None and self.time <= s.t:
            self._fill_ahead(s, float(t), self.time, float(h))

    def _catch_up(self, end):
        """Move to ``end``, as the guard's steps since the last one here did (each from the
        FMU's time, within the solver's last step or the steps it took ahead, the inputs
        unchanged: only time moved, and the solver through the steps taken ahead)."""
        integrator = self.integrator
        s = integrator._solver
        if not (self._phase is STEPPING and self._pending is None and integrator._lazy and s is not None
                and self.time < end <= getattr(s, "horizon", s.t)
                and _holds(_held_inputs(self.__dict__), integrator.u)):
            raise RuntimeError(f"the FMU's binary moved the time to {end!r} s, which the model cannot "
                               f"reach from t = {self.time!r} s by moving time alone")
        if end > s.t:
            # the steps taken ahead up to there (valid, each checked), as advance takes them; a
            # move interrupted half-way (a KeyboardInterrupt in getReal, which then refuses the
            # read, the time told later) goes back to where it began, steps counted and all
            began = (s.mark(), integrator.t, integrator._pending, integrator._x, integrator._published,
                     integrator.steps)
            try:
                integrator.advance_lazily(end, integrator.u)
            except BaseException:
                (mark, integrator.t, integrator._pending, integrator._x, integrator._published,
                 integrator.steps) = began
                s.rewind(mark)
                raise
        else:
            integrator._published = None
            integrator.t = integrator._pending = end
        self.time, self._list = end, None
        # those steps came before any call since, but a getReal refused because it could not
        # move here (get_real) came after them: its message stays
        self.message, self._message_after_move = self._message_after_move, ""
        return True

    def step(self, t, h):
        integrator = self.integrator
        t_end = t + h
        if t_end < integrator.t:        # the master's time a few ulps behind the FMU's, h = 0
            t_end = integrator.t
        integrator.advance_lazily(t_end, _read_inputs(self))
        self._inputs_held, self.time, self._list = integrator.u, t_end, None

    def abandon_step(self):
        if self.integrator is not None:
            self.integrator.abandon(self.time, self._values[:len(_STATES)])
            self.integrator.u = self._inputs_held    # the inputs the outputs shown were made with

    def get_core_state(self):
        if self.integrator is None:
            return {"running": False}
        fields = {f"integrator.{k}": v for k, v in self.integrator.get_state().items()}
        fields.update({"running": True, "held": np.array(self._inputs_held, dtype=float)})
        return fields

    def check_core_state(self, core, values, fields):
        running = state_fields.require(core, "running", bool, "a boolean")
        # a live instance has its integrator while stepping and once terminated from there; none
        # before initialisation, in the error state (only a refused exitInitializationMode leads
        # there, and initialize makes the integrator last) and once terminated from it
        phase = fields["fmu.phase"]
        if running != (phase == STEPPING or (phase == TERMINATED and fields["fmu.error"] is None)):
            if phase == STEPPING:
                raise StateError("field core.running: a stepping FMU has a running integrator")
            after_error = " (terminated from the error state)" if phase == TERMINATED else ""
            raise StateError(f"field core.running = {running}: the FMU's phase {phase!r}{after_error} "
                             f"has {'no' if running else 'a'} running integrator")
        if not running:
            state_fields.require_names(core, ["running"])
            return
        try:
            model = self._model(values)
        except ValueError as exc:
            raise StateError(f"its parameters are invalid: {exc}") from None
        state_fields.require_array(core, "held", np.float64, (len(INPUT_NAMES),))
        integrator = {k[len("integrator."):]: v for k, v in core.items() if k.startswith("integrator.")}
        state_fields.require_names({k: v for k, v in core.items() if not k.startswith("integrator.")},
                                   ["running", "held"])
        Integrator.check_state(integrator, model)
        if values["rtol"] != integrator["rtol"]:
            raise StateError(f"field var.rtol = {values['rtol']!r}, but the integrator runs with rtol = "
                             f"{integrator['rtol']!r}: an initialised FMU's rtol is the integrator's")
        if integrator["t"] != fields["fmu.time"]:
            raise StateError(f"the integrator is at t = {integrator['t']!r} s, the FMU at "
                             f"t = {fields['fmu.time']!r} s")

    def set_core_state(self, core):
        if not core["running"]:
            self.integrator = None
            self._inputs_held = None
            return
        integrator = {k[len("integrator."):]: v for k, v in core.items() if k.startswith("integrator.")}
        self.integrator = Integrator(self._model(), [0.0] * len(_STATES), integrator["t"],
                                     integrator["rtol"], integrator["solver_name"])
        self.integrator.set_state(integrator)
        self._inputs_held = tuple(core["held"].tolist())

    def restore_outputs(self, saved):
        """Every published output is computed from the restored core, as a live instance has it:
        the start values' outputs before initialisation, the integrator's state and outputs at
        its time after (the solver's own, see Integrator._agree); a saved one that differs is
        refused."""
        integrator = self.integrator
        try:
            if integrator is None:
                self.initial_outputs()
                values = self._values
            elif integrator.u is None:          # initialised, not stepped: initialize's outputs
                x = integrator.x
                values = [*x, *integrator.model.evaluate(x, self._inputs_held).outputs()]
            else:
                values = list(integrator.published())
        except (ValueError, ArithmeticError) as exc:
            if integrator is not None:
                raise StateError(f"its outputs cannot be computed from its state: {exc}") from None
            # before initialisation with a parameter no model accepts (refused at
            # exitInitializationMode), a live instance shows the outputs of the last valid ones:
            # nothing to compute them from; they are recomputed at the next setter or step
            values = [float(saved[name]) for name in _PUBLISHED]
        for name, i in _PUBLISHED_INDEX.items():
            require_derived(name, saved[name], values[i])
        self._values = values
        for name, value in saved.items():
            if name not in _PUBLISHED_INDEX:
                setattr(self, name, value)


def _holds(u, held) -> bool:
    """True if inputs ``u`` are those the integrator holds (``held``; None before its first
    step) or within its rounding noise of them (same_inputs)."""
    return held is not None and same_inputs(u, held)


def _next_times(origin, t, t_end, h, t_max, count, kind=None):
    """The ends of the master's next steps from t_end on, up to t_max, as its own arithmetic will
    likely give them, judged from its last step from t to t_end = t + h: (added, counted), lists
    of ``count`` at most, t_end first. ``added``: those of a master that adds its step size up
    (t_end + h, + h, ...); ``counted``: where t and t_end are points n - 1 and n of one step H
    counted from the start ``origin``, those of a master that counts its steps (origin + k * H:
    fmpy's loop, whose step sizes then differ from H in their last bits). A step cannot tell the
    two apart; where the ``kind`` of master is known ("added", "counted"), only its times are
    made, the other None (``counted`` also where no H fits)."""
    counted = None
    grid = _grid(origin, t, t_end, h) if kind != "added" else None
    if grid is not None:
        n, candidate = grid
        counted = []
        point = t_end
        while point <= t_max and len(counted) < count:
            counted.append(point)
            n += 1
            point = origin + n * candidate
    if kind == "counted" and counted is not None:
        return None, counted
    added = []
    point = t_end
    while point <= t_max and len(added) < count:
        added.append(point)
        point = point + h
    return added, counted


def _grid(origin, t, t_end, h):
    """(n, H) where t and t_end = t + h are points n - 1 and n of a grid origin + k * H (a master
    that counts its steps from ``origin``: fmpy's loop), else None (see _next_times)."""
    n = round((t_end - origin) / h)
    if 1 <= n < 2 ** 52:
        H = (t_end - origin) / n
        for candidate in (H, math.nextafter(H, _INF), math.nextafter(H, -_INF)):
            if origin + n * candidate == t_end and origin + (n - 1) * candidate == t:
                return n, candidate
    return None


def _list_reader(names):
    """A function of the published list returning the values of ``names`` (published ones) in a
    new list."""
    get = operator.itemgetter(*(_PUBLISHED_INDEX[name] for name in names))
    if len(names) == 1:
        return lambda values: [get(values)]
    return lambda values: list(get(values))


def _published_property(index: int) -> property:
    """The attribute of published value ``index``: read from the list; a write (TableSlave's
    start values) replaces the list by a copy with the value changed."""
    def get(slave):
        return slave._values[index]

    def put(slave, value):
        values = list(slave._values)
        values[index] = value
        slave._list = values
    return property(get, put)


for _name, _index in _PUBLISHED_INDEX.items():
    setattr(RobotSlave, _name, _published_property(_index))
