"""A fixed-step co-simulation master for SSP 1.0 systems of FMI 2.0 co-simulation FMUs, driven by
fmpy's FMU2Slave.

The archive is opened and read by wcr.cosim.ssp_read (only members it names, under size caps, XML
without DTDs), the connections checked and planned by wcr.cosim.transforms (types, units,
transformations). docs/cosimulation.md ("What of SSP 1.0 the master implements") lists what is
applied and what is refused. This master:

* binds parameters in SSP 1.0's order, each component's own bindings, then the system's
  (hierarchical names such as ``robot.rtol``), then the caller's ``parameters``
  ('component.variable' -> value), a later one taking precedence; each value is checked against
  the variable (it exists, is a parameter or an input, has the value's type; a Real's unit is
  converted) and set before ``fmi2EnterInitializationMode``;
* exchanges values during initialisation as libcosim does: in initialisation mode it reads every
  connected output and sets the inputs it feeds, up to one round per component (libcosim's N
  rounds), stopping early at a fixed point (a round that changes no output); after
  ``fmi2ExitInitializationMode`` the outputs are read again and are what the first step gets;
* steps with a fixed communication step, either **Jacobi** (the default: all components take
  their inputs from the outputs at the start of the macro step, as libcosim's fixed-step
  algorithm does) or **Gauss-Seidel** (components stepped in the order of the SSD's Elements;
  each takes its inputs from the outputs as they are at that moment);
* keeps every exchanged value in arrays: per component and type ONE fmi2Get call for everything
  it needs of the component (connected outputs and recorded signals) after its step and ONE
  fmi2Set call for its inputs before it, through ctypes arrays prepared once;
* records the chosen signals ("component.variable"; by default every Real, Integer and Boolean
  input and output of every component) at every communication point;
* raises CosimError naming the component, the time, the FMU's own message and, for a refused
  input, the connection that delivered it.
"""
from __future__ import annotations

import ctypes
import io
import math
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..control import waypoint_arrays
from ..control.controllers import integer, number
from . import ssp_read, transforms
from .errors import CosimError

__all__ = ["CosimError", "load", "simulate", "signals"]

#: SSP/FMI type -> (numpy dtype of the exchange vector, ctypes element type)
_KINDS = {"Real": (np.float64, ctypes.c_double), "Integer": (np.int32, ctypes.c_int32),
          "Boolean": (np.int32, ctypes.c_int32)}
_STALLED = "stalled"        # a Boolean output by which a component reports that it makes no progress


@dataclass
class Variable:
    name: str
    vr: int
    type: str
    causality: str
    variability: str
    unit: str | None


@dataclass
class Model:
    """One FMU file of the archive: its member, model description and variables."""
    member: str
    data: bytes
    md: object
    variables: dict                     # name -> Variable
    units: dict                         # unit name -> fmpy BaseUnit


@dataclass
class Link:
    """A checked connection: the end's type, transformation and unit conversion."""
    connection: ssp_read.Connection
    type: str
    transformation: object = None
    conversion: object = None
    unit_s: str | None = None
    unit_t: str | None = None


@dataclass
class Plan:
    """A system checked against its FMUs: what to instantiate, bind and connect."""
    system: ssp_read.System
    models: dict                        # member -> Model
    parameters: dict                    # component -> {variable: python value}
    links: list                         # Link
    members: tuple = ()                 # every archive member read (SSD, .ssv files, FMUs)

    def model(self, component):
        return self.models[self.component(component).source]

    def component(self, name):
        return next(c for c in self.system.components if c.name == name)

    def split(self, name: str):
        """(component, variable) of a "component.variable" name (see :func:`split_name`), or None."""
        return split_name(name, {c.name: self.models[c.source] for c in self.system.components})


def split_name(name: str, components: dict):
    """(component, variable) of a "component.variable" name, where component names and FMU
    variable names may both contain dots ("arm.joint1.phi"): the split whose component exists and
    has the variable; else the longest existing component (its variable then unknown); None
    where no component name prefixes it; a CosimError where two splits name existing variables."""
    name = str(name)
    splits = [(c, name[len(c) + 1:]) for c in components if name.startswith(c + ".") and len(name) > len(c) + 1]
    found = [(c, v) for c, v in splits if v in components[c].variables]
    if len(found) > 1:
        raise CosimError(f"{name!r} names {' and '.join(f'{v} of component {c!r}' for c, v in found)}: rename "
                         f"one of the components")
    if found:
        return found[0]
    return max(splits, key=lambda cv: len(cv[0])) if splits else None


def _model(archive, member, what) -> Model:
    from fmpy import read_model_description
    data = archive.read(member, what)
    from ..fmi.runner import model_identifier_problem
    fmu = ssp_read.Archive(data, member, archive.budget, checked=ssp_read.needed)
    try:
        root = ssp_read.parse_xml(fmu.read("modelDescription.xml", member, ssp_read.MAX_XML),
                                  f"{member}: modelDescription.xml")
    finally:
        fmu.close()
    if root.tag != "fmiModelDescription" or root.get("fmiVersion") != "2.0":
        raise CosimError(f"{what}: {member} is not an FMI 2.0 FMU (its modelDescription.xml: <{root.tag}> with "
                         f"fmiVersion {root.get('fmiVersion')!r})")
    cs = root.find("CoSimulation")
    problem = model_identifier_problem(cs.get("modelIdentifier")) if cs is not None else None
    if problem:       # fmpy loads binaries/<platform>/<modelIdentifier>.so joined as written (a missing
        #               binary is said when the component is loaded)
        raise CosimError(f"{what}: {member}: {problem}")
    try:         # parsed by fmpy only once checked above (no DTD, no entities, size bounded)
        md = read_model_description(io.BytesIO(data), validate=False)
    except Exception as exc:   # fmpy's own messages: several lines of schema errors, KeyErrors
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise CosimError(f"{what}: {member}: its modelDescription.xml cannot be read ({first})") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise CosimError(f"{what}: {member} is not an FMI 2.0 co-simulation FMU (FMI {md.fmiVersion}"
                         f"{'' if md.coSimulation else ', no CoSimulation'})")
    variables = {v.name: Variable(v.name, v.valueReference, v.type, v.causality, v.variability,
                                  getattr(v, "unit", None) or (getattr(v.declaredType, "unit", None)
                                                               if v.declaredType is not None else None))
                 for v in md.modelVariables}
    units = {u.name: u.baseUnit for u in md.unitDefinitions if u.baseUnit is not None}
    for name, base in units.items():    # a factor of 0 converts nothing: refused as in the SSD's units
        factor = getattr(base, "factor", 1.0)
        if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor != 0):
            raise CosimError(f"{what}: {member}: its unit {name!r} has factor {factor!r}: a unit's factor "
                             "must be a finite number other than 0")
    return Model(member, data, md, variables, units)


def _value(text_or_value, variable: Variable, what: str):
    """A bound value as the variable's Python type, or a CosimError of one line."""
    t = variable.type
    if isinstance(text_or_value, bool):
        if t != "Boolean":
            raise CosimError(f"{what}: a Boolean value for the {t} {variable.causality} {variable.name}")
        return text_or_value
    if isinstance(text_or_value, (int, float)) and not isinstance(text_or_value, bool):
        text_or_value = repr(text_or_value)
    text = str(text_or_value)
    if t == "Real":
        try:
            value = number(text)
        except ValueError:
            unit = f", in {variable.unit}: give the number alone" if variable.unit and variable.unit != "1" else ""
            raise CosimError(f"{what}: {text!r} is not a number (the {variable.causality} {variable.name} is Real"
                             f"{unit})") from None
        if not math.isfinite(value):
            raise CosimError(f"{what}: {text!r} is not a finite number")
        return value
    if t in ("Integer", "Enumeration"):
        try:
            value = integer(text)
        except ValueError:
            raise CosimError(f"{what}: {text!r} is not an integer (the {variable.causality} {variable.name} is "
                             f"{t})") from None
        if not -2 ** 31 <= value < 2 ** 31:
            raise CosimError(f"{what}: {value} is outside the 32-bit range of an FMI Integer")
        return value
    if t == "Boolean":
        if text.lower() in ("true", "1"):
            return True
        if text.lower() in ("false", "0"):
            return False
        raise CosimError(f"{what}: {text!r} is not a Boolean (true or false)")
    return text


def _bind(values: dict, component, model: Model, ssd_units: dict, into: dict):
    """Check the bound Values (ssp_read.Value or a caller's value) of one component and add them."""
    for name, value in values.items():
        what = (f"parameter binding {component}.{name} ({value.origin})" if isinstance(value, ssp_read.Value)
                else f"parameter {component}.{name}")
        v = model.variables.get(name)
        if v is None:
            raise CosimError(f"{what}: component {component!r} has no variable {name!r}")
        if v.causality not in ("parameter", "input") or v.variability == "constant":
            kind = "a constant" if v.variability == "constant" else f"of causality {v.causality}"
            raise CosimError(f"{what}: {name} is {kind}, not a parameter or input: it cannot be bound")
        if isinstance(value, ssp_read.Value):
            ok = value.type == v.type or (value.type == "Integer" and v.type == "Real")
            if not ok:
                raise CosimError(f"{what}: a {value.type} value ({value.text!r}) for the {v.type} {v.causality} {name}")
            python = _value(value.text, v, what)
            if value.unit and v.unit and value.type == "Real":
                conversion = transforms.unit_conversion(what, value.unit, v.unit, ssd_units, {}, model.units)
                if conversion is not None:
                    python = ((python * conversion.factor_s + conversion.offset_s) - conversion.offset_t) / conversion.factor_t
                    if not math.isfinite(python):
                        raise CosimError(f"{what}: {value.text} {value.unit} is not a finite number in {v.unit}")
        else:
            python = _value(value, v, what)
        into[name] = python


def load(ssp: Path, parameters: dict | None = None, archive=None) -> Plan:
    """Open and check the system against its FMUs; return the Plan, or raise CosimError naming
    the member, element, connection, parameter or unit that is wrong or not supported."""
    own = archive is None
    if own:
        archive = ssp_read.Archive(ssp, Path(ssp).name)
    try:
        system = ssp_read.read_system(archive)
        if not system.components:
            raise CosimError(f"system {system.name!r} has no components")
        models = {}
        for c in system.components:
            if c.source not in models:
                models[c.source] = _model(archive, c.source, f"component {c.name!r}")
        by_name = {c.name: c for c in system.components}
        bound = {}
        for c in system.components:
            model = models[c.source]
            for cname, connector in c.connectors.items():
                v = model.variables.get(cname)
                if v is None:
                    raise CosimError(f"component {c.name!r}: connector {cname!r} names no variable of {c.source}")
                if connector.kind in ("input", "output") and v.causality in ("input", "output") \
                        and connector.kind != v.causality:
                    raise CosimError(f"component {c.name!r}: connector {cname!r} is declared an {connector.kind}, "
                                     f"the FMU's variable is an {v.causality}")
                if connector.type and connector.type != v.type:
                    raise CosimError(f"component {c.name!r}: connector {cname!r} is declared {connector.type}, "
                                     f"the FMU's variable is {v.type}")
                if connector.unit and v.unit and connector.unit != v.unit:
                    d = transforms.definition
                    a, b = d(connector.unit, system.units, model.units), d(v.unit, system.units, model.units)
                    if a is None or b is None or a != b:
                        raise CosimError(f"component {c.name!r}: connector {cname!r} is declared in {connector.unit}, "
                                         f"the FMU's variable in {v.unit}")
            bound[c.name] = {}
            _bind(c.parameters, c.name, model, system.units, bound[c.name])
        models_of = {c.name: models[c.source] for c in system.components}
        for name, value in system.system_parameters.items():
            comp, var = split_name(name, models_of) or (None, None)
            if comp is None:
                raise CosimError(f"parameter binding of system {system.name!r}: {name!r} is not 'component.variable' "
                                 f"of a component (components: {sorted(by_name)})")
            _bind({var: value}, comp, models[by_name[comp].source], system.units, bound[comp])
        given = {}
        for name, value in (parameters or {}).items():
            comp, var = split_name(name, models_of) or (None, None)
            if comp is None:
                raise CosimError(f"parameter {name!r}: not 'component.variable' of a component "
                                 f"(components: {', '.join(by_name)})")
            _bind({var: value}, comp, models[by_name[comp].source], system.units, bound[comp])
            given.setdefault(comp, set()).add(var)
        for comp, names in given.items():      # a waypoints String given replaces the SSP's arrays
            stale = waypoint_arrays.arrays_to_drop(names, models_of[comp].variables, bound[comp])
            if stale:
                _bind(stale, comp, models_of[comp], system.units, bound[comp])
        links, fed = [], {}
        for conn in system.connections:
            ends = []
            for element, connector, kind in ((conn.start, conn.start_connector, "output"),
                                             (conn.end, conn.end_connector, "input")):
                if element not in by_name:
                    raise CosimError(f"connection {conn}: there is no component {element!r} (components: "
                                     f"{sorted(by_name)})")
                v = models[by_name[element].source].variables.get(connector)
                if v is None:
                    raise CosimError(f"connection {conn}: component {element!r} has no variable {connector!r}")
                allowed = ("output",) if kind == "output" else ("input",)
                if v.causality not in allowed:
                    raise CosimError(f"connection {conn}: {element}.{connector} is an {v.causality}, not an {kind}")
                declared = by_name[element].connectors.get(connector)
                ends.append((v, (declared.unit if declared and declared.unit else v.unit), models[by_name[element].source]))
            (vs, unit_s, ms), (vt, unit_t, mt) = ends
            key = (conn.end, conn.end_connector)
            if key in fed:
                raise CosimError(f"input {conn.end}.{conn.end_connector} has two connections ({fed[key]} and {conn}): "
                                 f"SSP 1.0 allows one")
            fed[key] = conn
            transforms.check_types(f"connection {conn}", vs.type, vt.type, conn.transformation)
            conversion = None
            if vs.type == "Real" and conn.transformation is None and not conn.suppress_unit_conversion:
                conversion = transforms.unit_conversion(f"connection {conn}", unit_s, unit_t, system.units, ms.units, mt.units)
            links.append(Link(conn, vs.type, conn.transformation, conversion, unit_s, unit_t))
        return Plan(system, models, bound, links, tuple(sorted(archive.used)))
    finally:
        if own:
            archive.close()


#: the most values a run records (steps + 1 times signals + 1): 8 bytes each
MAX_VALUES = 2 ** 27


def steps(start_time: float, stop_time: float, step: float, signals: int = 0) -> int:
    """The number of communication steps from ``start_time`` to ``stop_time``; a CosimError of one
    line where that is not a whole number of steps (the run would end elsewhere than asked), no
    step at all, or more values than MAX_VALUES to record."""
    span = stop_time - start_time
    exact = span / step
    n = int(round(exact)) if math.isfinite(exact) and exact < 2 ** 62 else None
    if n is None or (n + 1) * (signals + 1) > MAX_VALUES:
        raise CosimError(f"{exact:.3g} steps of {step:g} s from {start_time:g} s to {stop_time:g} s with "
                         f"{signals} signals recorded: more than {MAX_VALUES} values (a longer step, a shorter "
                         f"run or fewer --record signals)")
    scale = max(abs(start_time), abs(stop_time))
    if step < 1e6 * scale * 2.0 ** -52:
        raise CosimError(f"step = {step:g} s: at t = {scale:g} s a double resolves {scale * 2.0 ** -52:.3g} s, "
                         f"so the communication times would not advance by the step (a longer step or a start "
                         f"time nearer 0)")
    if n < 1 or abs(exact - n) > 1e-6 * max(1.0, n):
        raise CosimError(f"stop time {stop_time:g} s is not a whole number of steps of {step:g} s after the "
                         f"start ({start_time:g} s): {exact:.6g} steps; the run would end at "
                         f"{start_time + max(n, 0) * step:g} s")
    return n


def check_record(plan: Plan, record: list) -> None:
    """Refuse, in one line, a recorded signal that is no Real, Integer or Boolean variable of a
    component, or one named twice."""
    by_comp = {c.name: c for c in plan.system.components}
    seen = set()
    for signal in record:
        if signal in seen:
            raise CosimError(f"cannot record {signal!r} twice")
        seen.add(signal)
        comp, var = plan.split(signal) or (None, None)
        v = plan.model(comp).variables.get(var) if comp in by_comp else None
        if v is None:
            raise CosimError(f"cannot record {signal!r}: no such component variable")
        if v.type not in _KINDS:
            raise CosimError(f"cannot record {signal!r}: a {v.type} (Real, Integer and Boolean signals are recorded)")


def signals(plan: Plan) -> list:
    """Every Real, Integer and Boolean input and output of every component, "component.variable",
    in the order of the SSD's elements and each FMU's variables: what is recorded by default."""
    return [f"{c.name}.{v.name}" for c in plan.system.components for v in plan.model(c.name).variables.values()
            if v.causality in ("input", "output") and v.type in _KINDS]


# --- running --------------------------------------------------------------------------------

@dataclass
class _Side:
    """One type's values of one component: value references and a ctypes array over them."""
    vrs: list = field(default_factory=list)
    names: list = field(default_factory=list)
    c_vr: object = None
    c_val: object = None
    view: object = None


@dataclass
class _Component:
    name: str
    fmu: object
    vars: dict
    reads: dict          # type -> (_Side, offset in the exchange vector)
    writes: dict         # type -> (_Side, source indices, links)
    messages: object = None


def _ctypes_side(side, ctype, buffer=None, offset=0):
    n = len(side.vrs)
    side.c_vr = (ctypes.c_uint32 * n)(*side.vrs)
    if buffer is None:
        side.c_val = (ctype * n)()
        side.view = np.ctypeslib.as_array(side.c_val) if n else np.zeros(0)
    else:                 # the read lands in the exchange vector itself
        side.c_val = (ctype * n).from_buffer(buffer, offset * ctypes.sizeof(ctype)) if n else (ctype * 0)()
    return side


_GET = {"Real": "fmi2GetReal", "Integer": "fmi2GetInteger", "Boolean": "fmi2GetBoolean"}
_SET = {"Real": "fmi2SetReal", "Integer": "fmi2SetInteger", "Boolean": "fmi2SetBoolean"}


def _message(c: _Component, exc) -> str:
    """The component's own account of a refusal: its String output ``message``, else what it
    logged, else fmpy's exception."""
    v = c.vars.get("message")
    if v is not None and v.type == "String" and v.causality == "output":
        try:
            text = c.fmu.getString([v.vr])[0]
            text = text.decode("utf-8", "replace") if isinstance(text, bytes) else str(text)
            if text.strip():
                return text.strip()
        except Exception:       # the FMU is in an error state: say what else is known
            pass
    from ..fmi import runner
    logged = getattr(runner, "_messages", None)
    if logged:
        return str(logged[-1]).strip()
    return str(exc) or type(exc).__name__


def _refused_input(c: _Component, message: str, t: float):
    """The connections into ``c`` whose input the message names (as a word), with their values."""
    import re
    found = []
    for kind, (side, _, links) in c.writes.items():
        for i, name in enumerate(side.names):
            if re.search(rf"(?<![\w.]){re.escape(name)}(?![\w])", message):
                link = links[i]
                value = side.view[i]
                unit = f" {link.unit_t}" if link.unit_t and link.unit_t != "1" else ""
                shown = f"{float(value):.9g}" if kind == "Real" else (str(bool(value)).lower() if kind == "Boolean"
                                                                       else str(int(value)))
                found.append(f"{name} = {shown}{unit} from {link.connection}")
    return found


def _not_finite(c: _Component, kind, side, indices, what, t):
    """Refuse a value a connection's transformation or unit conversion made infinite or NaN."""
    links = c.writes[kind][2]
    j = next(int(j) for j in indices if not math.isfinite(side.view[j]))
    raise CosimError(f"connection {links[j].connection} at t = {t:.9g} s: {what} gives {side.view[j]} "
                     f"(not a finite number): refused", c.name, t)


def simulate(ssp: Path, stop_time: float, step: float, algorithm: str = "jacobi",
             record: list | None = None, start_time: float = 0.0, parameters: dict | None = None,
             stop_on_stall: bool = False, progress=None) -> np.ndarray:
    """Run the system; return a structured array with 'time' and the recorded signals
    ("component.variable"; None: :func:`signals`). ``parameters``: 'component.variable' -> value
    (text as on a command line, or a Python value), taking precedence over the SSD's bindings.
    With ``stop_on_stall`` a component's Boolean output ``stalled`` turning true ends the run
    with a CosimError giving the component's ``message`` (the recorded rows in its result).
    ``progress``: called with the simulated time t (s) when stepping starts and then at most
    once per second of wall time."""

    from .. import stack_defects
    from ..fmi.runner import Interrupts, load_and_instantiate

    if algorithm not in ("gauss-seidel", "jacobi"):
        raise CosimError(f"algorithm {algorithm!r}: choose 'gauss-seidel' or 'jacobi'")
    if not (math.isfinite(step) and step > 0):
        raise CosimError(f"step = {step} s: the communication step must be positive")
    if not (math.isfinite(stop_time) and stop_time > start_time):
        raise CosimError(f"stop time {stop_time} s: it must be after the start time ({start_time} s)")
    archive = ssp_read.Archive(ssp, Path(ssp).name)
    folder = None
    components = []
    try:
        plan = load(ssp, parameters, archive)
        system = plan.system
        record = signals(plan) if record is None else list(record)
        check_record(plan, record)
        n_steps = steps(start_time, stop_time, step, len(record))
        folder = Path(stack_defects.uri_safe_temporary_folder("wcr_ssp_"))
        unpacked = {}
        for i, member in enumerate(plan.models):
            target = folder / f"fmu{i}"
            target.mkdir()
            ssp_read.unpack_fmu(plan.models[member].data, member, target, archive.budget)
            unpacked[member] = target
        # the exchange vectors: per type, every value read from any component (outputs it feeds,
        # signals recorded, a 'stalled' flag)
        need = {c.name: {k: [] for k in _KINDS} for c in system.components}
        for link in plan.links:
            need[link.connection.start][link.type].append(link.connection.start_connector)
        for signal in record:
            comp, var = plan.split(signal)
            need[comp][plan.model(comp).variables[var].type].append(var)
        stall = []
        if stop_on_stall:
            for c in system.components:
                v = plan.model(c.name).variables.get(_STALLED)
                if v is not None and v.type == "Boolean" and v.causality == "output":
                    need[c.name]["Boolean"].append(_STALLED)
                    stall.append(c.name)
        where, sizes = {}, {k: 0 for k in _KINDS}
        for c in system.components:
            for kind in _KINDS:
                names = list(dict.fromkeys(need[c.name][kind]))
                need[c.name][kind] = names
                for name in names:
                    where[c.name, name] = (kind, sizes[kind] + names.index(name))
                sizes[kind] += len(names)
        vectors = {k: np.zeros(sizes[k], dtype=_KINDS[k][0]) for k in _KINDS}
        for c in system.components:
            model = plan.model(c.name)
            try:       # a missing or foreign binary, a NULL instance: in one line, with the FMU's reason
                fmu = load_and_instantiate(unpacked[model.member], model.md, c.name)
            except ValueError as exc:
                raise CosimError(f"component {c.name!r} ({model.member}) {exc}", c.name) from None
            reads, writes = {}, {}
            for kind, (_, ctype) in _KINDS.items():
                names = need[c.name][kind]
                side = _Side([model.variables[n].vr for n in names], names)
                offset = where[c.name, names[0]][1] if names else 0
                reads[kind] = (_ctypes_side(side, ctype, vectors[kind], offset), offset)
                links = [l for l in plan.links if l.connection.end == c.name and l.type == kind]
                side = _Side([model.variables[l.connection.end_connector].vr for l in links],
                             [l.connection.end_connector for l in links])
                sources = np.array([where[l.connection.start, l.connection.start_connector][1] for l in links],
                                   dtype=np.intp)
                writes[kind] = (_ctypes_side(side, ctype), sources, links)
            components.append(_Component(c.name, fmu, model.variables, reads, writes))
        # the transformations and conversions per component and type, as index arrays
        for c in components:
            c.apply = {}
            for kind, (side, _, links) in c.writes.items():
                linear = [(i, l.transformation) for i, l in enumerate(links) if l.transformation is not None
                          and l.transformation.kind == "linear"]
                conv = [(i, l.conversion) for i, l in enumerate(links) if l.conversion is not None]
                maps = [(i, l) for i, l in enumerate(links) if l.transformation is not None
                        and l.transformation.kind in ("boolean", "integer")]
                c.apply[kind] = (
                    (np.array([i for i, _ in linear], dtype=np.intp), np.array([t.factor for _, t in linear]),
                     np.array([t.offset for _, t in linear])) if linear else None,
                    (np.array([i for i, _ in conv], dtype=np.intp), np.array([u.factor_s for _, u in conv]),
                     np.array([u.offset_s for _, u in conv]), np.array([u.offset_t for _, u in conv]),
                     np.array([u.factor_t for _, u in conv])) if conv else None,
                    maps or None)

        for c in components:           # what one step does per component, bound once
            handle = c.fmu.component
            c.setters = [(kind, side, idx, len(side.vrs), getattr(c.fmu, _SET[kind]), handle) + c.apply[kind]
                         for kind, (side, idx, links) in c.writes.items() if len(idx)]
            c.getters = [(getattr(c.fmu, _GET[kind]), handle, side.c_vr, len(side.vrs), side.c_val)
                         for kind, (side, _) in c.reads.items() if side.vrs]
            c.step = c.fmu.fmi2DoStep          # what fmpy's doStep calls, without its wrapper

        def deliver(c, source, t):
            """Set c's inputs from the exchange vectors ``source``: one call per type."""
            for kind, side, idx, n, setter, handle, linear, conv, maps in c.setters:
                view = side.view
                np.take(source[kind], idx, out=view)
                if linear is not None:
                    i, f, o = linear
                    with np.errstate(all="ignore"):
                        view[i] = view[i] * f + o
                    if not np.isfinite(view[i]).all():
                        _not_finite(c, kind, side, i, "its transformation", t)
                if conv is not None:
                    i, fs, os_, ot, ft = conv
                    with np.errstate(all="ignore"):
                        view[i] = ((view[i] * fs + os_) - ot) / ft
                    if not np.isfinite(view[i]).all():
                        _not_finite(c, kind, side, i, "its unit conversion", t)
                if maps is not None:
                    for i, link in maps:
                        key = bool(view[i]) if kind == "Boolean" else int(view[i])
                        if key not in link.transformation.map:
                            shown = str(key).lower() if kind == "Boolean" else key
                            raise CosimError(f"connection {link.connection} at t = {t:.9g} s: the value {shown} has no "
                                             f"entry in its {kind} mapping", c.name, t)
                        view[i] = link.transformation.map[key]
                try:
                    setter(handle, side.c_vr, n, side.c_val)
                except Exception as exc:
                    text = _message(c, exc)
                    found = _refused_input(c, text, t)
                    said = f"{'; '.join(found)}" if found else f"its {kind} inputs"
                    raise CosimError(f"{c.name} refused {said} at t = {t:.9g} s: {text}", c.name, t) from None

        def gather(c):
            for getter, handle, c_vr, n, c_val in c.getters:
                getter(handle, c_vr, n, c_val)

        for c in components:           # parameters, then initialisation mode
            values = plan.parameters[c.name]
            try:
                for name, value in values.items():
                    v = c.vars[name]
                    if v.type == "Real":
                        c.fmu.setReal([v.vr], [value])
                    elif v.type in ("Integer", "Enumeration"):
                        c.fmu.setInteger([v.vr], [value])
                    elif v.type == "Boolean":
                        c.fmu.setBoolean([v.vr], [value])
                    else:
                        c.fmu.setString([v.vr], [value])
                c.fmu.setupExperiment(startTime=start_time)
                c.fmu.enterInitializationMode()
            except Exception as exc:
                raise CosimError(f"component {c.name!r} refused its parameters: {_message(c, exc)}", c.name,
                                 start_time) from None
        try:                           # the initial exchange (libcosim's rounds; a fixed point ends them)
            for c in components:
                gather(c)
            for _ in range(len(components)):
                before = {k: v.copy() for k, v in vectors.items()}
                for c in components:
                    deliver(c, before, start_time)
                for c in components:
                    gather(c)
                if all(np.array_equal(before[k], vectors[k]) for k in vectors):
                    break
        except CosimError:
            raise
        except Exception as exc:       # a get refused in initialisation mode
            raise CosimError(f"the exchange of values during initialisation failed: {exc}", None, start_time) from None
        for c in components:
            try:
                c.fmu.exitInitializationMode()
            except Exception as exc:
                raise CosimError(f"component {c.name!r} refused its initialisation: {_message(c, exc)}",
                                 c.name, start_time, None) from None
        for c in components:
            try:
                gather(c)
            except Exception as exc:
                raise CosimError(f"component {c.name!r} refused to give its values after initialisation: "
                                 f"{_message(c, exc)}", c.name, start_time) from None
        rec = [where[plan.split(s)] for s in record]
        rec_idx = {k: (np.array([j for j, (kind, i) in enumerate(rec) if kind == k], dtype=np.intp),
                       np.array([i for kind, i in rec if kind == k], dtype=np.intp)) for k in _KINDS}
        rec_idx = {k: v for k, v in rec_idx.items() if len(v[0])}
        stall_idx = np.array([where[name, _STALLED][1] for name in stall], dtype=np.intp)
        rows = np.empty((n_steps + 1, len(record)))
        times = start_time + step * np.arange(n_steps + 1, dtype=float)
        done = [0]

        def sample(row):
            for kind, (cols, idx) in rec_idx.items():
                rows[row, cols] = vectors[kind][idx]
            done[0] = row + 1

        def partial():
            return _as_array(times[:done[0]], rows[:done[0]], record)

        sample(0)
        jacobi = algorithm == "jacobi"
        if progress is not None:
            progress(start_time)
            shown = time.monotonic()
        for k in range(n_steps):
            t = start_time + k * step
            if progress is not None and k % 64 == 0 and time.monotonic() - shown >= 1.0:
                progress(t)
                shown = time.monotonic()
            source = {kind: v.copy() for kind, v in vectors.items()} if jacobi else vectors
            for c in components:
                try:
                    deliver(c, source, t)
                    c.step(c.fmu.component, t, step, 1)       # noSetFMUStatePriorToCurrentPoint: fmi2True
                except CosimError as exc:
                    exc.result = partial()
                    raise
                except Exception as exc:
                    text = _message(c, exc)
                    found = _refused_input(c, text, t)
                    via = f" ({'; '.join(found)})" if found else ""
                    raise CosimError(f"component {c.name!r} refused the step at t = {t:.9g} s: {text}{via}",
                                     c.name, t, partial()) from None
                try:
                    gather(c)
                except Exception as exc:   # a get refused (or interrupted by Ctrl-C inside the FMU)
                    raise CosimError(f"component {c.name!r} refused to give its values at t = {t + step:.9g} s: "
                                     f"{_message(c, exc)}", c.name, t + step, partial()) from None
            sample(k + 1)
            if Interrupts.seen:
                # a Ctrl-C that an FMU's callback caught and did not refuse the call over: the
                # run ends here as an interrupted one, with its rows (wcr cosim watches SIGINT)
                raise KeyboardInterrupt
            if len(stall_idx) and vectors["Boolean"][stall_idx].any():
                c = next(c for c, i in zip(stall, stall_idx) if vectors["Boolean"][i])
                comp = next(x for x in components if x.name == c)
                raise CosimError(f"component {c!r} reports no progress at t = {t + step:.9g} s"
                                 f"{': ' + _message(comp, '') if _message(comp, '') else ''}", c, t + step, partial())
        return _as_array(times, rows, record)
    except KeyboardInterrupt as exc:
        exc.result = partial() if "partial" in locals() and done[0] else None
        raise
    finally:
        for c in components:
            try:
                c.fmu.terminate()
            except Exception:
                pass
            try:
                c.fmu.freeInstance()
            except Exception:
                pass
        archive.close()
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def _as_array(times, rows, record):
    dtype = [("time", float)] + [(s, float) for s in record]
    out = np.empty(len(times), dtype=dtype)
    out["time"] = times
    for j, s in enumerate(record):
        out[s] = rows[:, j]
    return out
