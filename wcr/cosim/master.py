"""A fixed-step co-simulation master for SSP systems of FMUs, driven by fmpy.

fmpy's own SSP support (fmpy.ssp) reads and validates the SystemStructure.ssd; it is used here.
Its simulate_ssp is not: it applies no ParameterBindings from the SSD, has one fixed ordering,
records no chosen signals and reports no component by name when an FMU fails (wcr.cosim.fmpy_ssp
runs it, with the workarounds it needs, for comparison). This master:

* instantiates every component with fmpy's FMU2Slave, applies the SSD's parameter values before
  initialisation (each component's bindings, then the system's, whose hierarchical names such as
  ``robot.rtol`` take precedence as SSP 1.0 says), and initialises all components;
* steps with a fixed communication step, either **Jacobi** (the default: all components take
  their inputs from the outputs at the start of the macro step, as libcosim's fixed-step
  algorithm does) or **Gauss-Seidel** (components stepped in the order of the SSD's Elements;
  each takes its inputs from the outputs as they are at that moment, so a component later in the
  order sees this step's outputs of earlier ones);
* records the chosen signals ("component.variable") at every communication point;
* raises CosimError naming the component, the time and the FMU's own message when a component
  refuses a step, and names any connection or variable that does not exist.
"""
from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class CosimError(RuntimeError):
    def __init__(self, message, component=None, time=None, result=None):
        super().__init__(message)
        self.component, self.time, self.result = component, time, result


@dataclass
class _Component:
    name: str
    fmu: object
    vr: dict          # variable name -> (value reference, type)
    inputs: list      # (own input name, source component, source output name)


def _set(fmu, vr_type, value):
    vr, vtype = vr_type
    if vtype == "Real":
        fmu.setReal([vr], [float(value)])
    elif vtype == "Integer":
        fmu.setInteger([vr], [int(value)])
    elif vtype == "Boolean":
        fmu.setBoolean([vr], [value in (True, "true", "1", 1)])
    elif vtype == "String":
        fmu.setString([vr], [str(value)])


def _get(fmu, vr_type):
    vr, vtype = vr_type
    if vtype == "Real":
        return fmu.getReal([vr])[0]
    if vtype == "Integer":
        return fmu.getInteger([vr])[0]
    if vtype == "Boolean":
        return fmu.getBoolean([vr])[0]
    return fmu.getString([vr])[0].decode()


def bound_parameters(element):
    """(name, fmpy's ssv Parameter) of an SSD element's parameter bindings, in their order (a
    later one takes precedence), each name with its binding's prefix (SSP 1.0) prepended."""
    for binding in element.parameterBindings:
        for pset in binding.parameterValues:
            for p in pset.parameters:
                yield (binding.prefix or "") + p.name, p


def _bound(element):
    """(name, (type, value)) of an SSD element's parameter bindings (bound_parameters)."""
    for name, p in bound_parameters(element):
        yield name, (p.type, p.value)


def load(ssp: Path):
    """Read and check the system; return (components as (name, fmu file in the archive,
    parameters), connections) or raise CosimError naming what does not exist."""
    from fmpy import read_model_description
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp))
    system = ssd.system
    specs = []
    variables = {}
    with zipfile.ZipFile(ssp) as z:
        for element in system.elements:
            specs.append((element.name, element.source, dict(_bound(element))))
            with z.open(element.source) as f:
                import io
                md = read_model_description(io.BytesIO(f.read()))
            variables[element.name] = {v.name: v for v in md.modelVariables}
    names = {name for name, *_ in specs}
    by_element = {name: params for name, _, params in specs}
    for name, value in _bound(system):       # SSP 1.0: a system's bindings take precedence
        element, _, variable = name.partition(".")
        if element not in names or not variable:
            raise CosimError(f"parameter binding of system {system.name!r}: {name!r} is not 'component.variable' "
                             f"of a component (components: {sorted(names)})")
        by_element[element][variable] = value
    connections = []
    for c in system.connections:
        for element, connector, kind in ((c.startElement, c.startConnector, "output"),
                                         (c.endElement, c.endConnector, "input")):
            if element not in names:
                raise CosimError(f"connection {c.startElement}.{c.startConnector} -> {c.endElement}.{c.endConnector}: "
                                 f"there is no component {element!r} (components: {sorted(names)})")
            v = variables[element].get(connector)
            if v is None:
                raise CosimError(f"connection {c.startElement}.{c.startConnector} -> {c.endElement}.{c.endConnector}: "
                                 f"component {element!r} has no variable {connector!r}")
            if v.causality != kind:
                raise CosimError(f"connection {c.startElement}.{c.startConnector} -> {c.endElement}.{c.endConnector}: "
                                 f"{element}.{connector} is an {v.causality}, not an {kind}")
        connections.append((c.startElement, c.startConnector, c.endElement, c.endConnector))
    for name, _, params in specs:
        for p in params:
            if p not in variables[name]:
                raise CosimError(f"parameter binding {name}.{p}: component {name!r} has no variable {p!r}")
    return specs, connections


def simulate(ssp: Path, stop_time: float, step: float, algorithm: str = "jacobi",
             record: list | None = None, start_time: float = 0.0) -> np.ndarray:
    """Run the system; return a structured array with 'time' and the recorded signals."""
    import shutil

    from fmpy import extract

    from ..fmi.runner import instantiate

    if algorithm not in ("gauss-seidel", "jacobi"):
        raise CosimError(f"algorithm {algorithm!r}: choose 'gauss-seidel' or 'jacobi'")
    if not (math.isfinite(step) and step > 0):
        raise CosimError(f"step = {step} s: the communication step must be positive")
    specs, connections = load(ssp)
    folder = extract(str(ssp))
    components = []
    try:
        for name, source, params in specs:
            fmu, _, md = instantiate(Path(folder) / source, name)
            vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
            inputs = [(b_c, a, a_c) for a, a_c, b, b_c in connections if b == name]
            components.append(_Component(name, fmu, vr, inputs))
            fmu.setupExperiment(startTime=start_time)
            fmu.enterInitializationMode()
            for pname, (ptype, value) in params.items():
                _set(fmu, vr[pname], value)
        by_name = {c.name: c for c in components}
        for c in components:
            try:            # refused start values: fmi2Error here through the FMU's guard
                c.fmu.exitInitializationMode()
            except Exception:
                message = _get(c.fmu, c.vr["message"]) if "message" in c.vr else "no message"
                raise CosimError(f"component {c.name!r} refused its initialisation: {message}",
                                 c.name, start_time, None)
        record = list(record or [])
        for signal in record:
            comp, _, var = signal.partition(".")
            if comp not in by_name or var not in by_name[comp].vr:
                raise CosimError(f"cannot record {signal!r}: no such component variable")
        outputs = {(a, a_c): _get(by_name[a].fmu, by_name[a].vr[a_c]) for a, a_c, _, _ in connections}

        def sample(t):
            return (t, *[_get(by_name[s.split(".")[0]].fmu, by_name[s.split(".")[0]].vr[s.split(".", 1)[1]])
                         for s in record])

        rows = [sample(start_time)]
        n_steps = int(round((stop_time - start_time) / step))
        for k in range(n_steps):
            t = start_time + k * step
            frozen = dict(outputs)
            for c in components:
                source = outputs if algorithm == "gauss-seidel" else frozen
                try:        # a refused input: fmi2Error at the setter through the FMU's guard
                    for own, a, a_c in c.inputs:
                        _set(c.fmu, c.vr[own], source[(a, a_c)])
                    c.fmu.doStep(t, step)
                except Exception:
                    message = _get(c.fmu, c.vr["message"]) if "message" in c.vr else "no message"
                    raise CosimError(f"component {c.name!r} refused the step at t = {t:.9g} s: {message}",
                                     c.name, t, _as_array(rows, record))
                for a, a_c, _, _ in connections:
                    if a == c.name:
                        outputs[(a, a_c)] = _get(c.fmu, c.vr[a_c])
            rows.append(sample(start_time + (k + 1) * step))
        return _as_array(rows, record)
    finally:
        for c in components:
            try:
                c.fmu.terminate()
                c.fmu.freeInstance()
            except Exception:
                pass
        shutil.rmtree(folder, ignore_errors=True)


def _as_array(rows, record):
    dtype = [("time", float)] + [(s, float) for s in record]
    return np.array([tuple(float(v) for v in r) for r in rows], dtype=dtype)
