"""Writing SSP 1.0 archives (SystemStructure.ssd plus the FMUs) for a system of FMUs.

Reading uses fmpy.ssp.ssd.read_ssd, which also validates the SSD against the SSP schema.

The parameter values are written twice from the one list of components, in the two forms SSP 1.0
defines, because the masters read different ones (measured with libcosimpy 0.0.6, Ecos 0.7.2 and
fmpy 0.3.32): each component's own inline ParameterBinding (bare names, e.g. ``rtol``), which
libcosim applies (only a component's first binding; none of a system's), and one binding of the
system to ``resources/<name>.ssv``, a parameter set with the hierarchical names of SSP 1.0
(``robot.rtol``), which is what fmpy's ``simulate_ssp(..., parameter_set=...)`` takes
(wcr.cosim.fmpy_ssp). By SSP 1.0 the system's binding takes precedence; the values are equal.
Every component's inline parameter set is named after the system, because Ecos groups parameter
sets by name and applies one only when asked (``ecos simulate ... --parameterSet <system name>``).
"""
from __future__ import annotations

import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree as ET

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}
for prefix, uri in NS.items():
    ET.register_namespace(prefix, uri)


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


@dataclass
class ComponentSpec:
    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)   # name -> value (float, bool or str)


def _connectors(fmu: Path):
    """(name, kind, type, unit) of an FMU's inputs and outputs, but its String ones.

    SSP 1.0 lets a component declare only some of its FMU's variables as connectors; the
    String outputs (``message``) are left out because fmpy's simulate_ssp reads every declared
    output at every step and supports no String ("Unsupported type: String"), and OMSimulator
    rejects String connectors. Parameters need no connectors: the parameter bindings name the
    FMU's variables."""
    from fmpy import read_model_description
    md = read_model_description(str(fmu), validate=False)   # fmpy's schema check refuses pythonfmu 0.7's
    # continuous Integer/Boolean outputs, which the master and libcosim run; it checks what it runs
    return [(v.name, v.causality, v.type, getattr(v, "unit", None)) for v in md.modelVariables
            if v.causality in ("input", "output") and v.type != "String"]


def _variable_types(fmu: Path) -> dict:
    """name -> type ('Real', 'Integer', 'Boolean', 'String') of an FMU's variables."""
    from fmpy import read_model_description
    return {v.name: v.type for v in read_model_description(str(fmu), validate=False).modelVariables}


def _parameter_set(parent, name: str, parameters: dict, types: dict | None = None):
    """An ssv:ParameterSet of ``parameters`` (name -> float, int, bool or str) under ``parent`` (or
    the root element of an .ssv file if ``parent`` is None), each value in the type of the
    variable it binds (``types``: name -> FMI type; else by the value's Python type, a number as
    Real), so that an Integer parameter gets an ssv:Integer."""
    attrs = {"version": "1.0", "name": name}
    pset = ET.Element(_q("ssv", "ParameterSet"), attrs) if parent is None else \
        ET.SubElement(parent, _q("ssv", "ParameterSet"), attrs)
    params = ET.SubElement(pset, _q("ssv", "Parameters"))
    for pname, value in parameters.items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
        kind = (types or {}).get(pname) or ("Boolean" if isinstance(value, bool) else
                                            "String" if isinstance(value, str) else "Real")
        if kind == "Boolean":
            ET.SubElement(p, _q("ssv", "Boolean"), {"value": str(bool(value)).lower()})
        elif kind == "String":
            ET.SubElement(p, _q("ssv", "String"), {"value": str(value)})
        elif kind == "Integer":
            if isinstance(value, bool) or int(value) != value:
                raise ValueError(f"parameter {pname} = {value!r}: an Integer parameter takes a whole number")
            ET.SubElement(p, _q("ssv", "Integer"), {"value": str(int(value))})
        else:
            ET.SubElement(p, _q("ssv", "Real"), {"value": repr(float(value))})
    return pset


def _pretty(element) -> bytes:
    return minidom.parseString(ET.tostring(element, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")


def parameter_file(name: str) -> str:
    """The archive path of the system's parameter set (hierarchical names)."""
    return f"resources/{name}.ssv"


def _omsimulator_annotation(system, step: float) -> None:
    """The system's co-simulation master for OMSimulator, which cannot tell what kind of system an
    SSD describes without it ("[NewSystem] internal error", issue 14): a fixed-step master with
    the mission's communication step, as OMSimulator writes it itself, at the end of the system
    (an SSP 1.0 ``Annotation`` of type ``org.openmodelica``; other masters skip it)."""
    annotation = ET.SubElement(ET.SubElement(system, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                               {"type": "org.openmodelica"})
    info = ET.SubElement(ET.SubElement(annotation, _q("oms", "Annotations")), _q("oms", "SimulationInformation"))
    ET.SubElement(info, _q("oms", "FixedStepMaster"), {"description": "oms-ma", "stepSize": repr(float(step))})


def write_ssp(path: Path, name: str, components: list, connections: list, stop_time: float,
              step: float = 0.01) -> Path:
    """``connections``: (start element, start connector, end element, end connector) tuples;
    ``step``: the communication step the SSD proposes (OMSimulator's annotation)."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": name})
    hierarchical = {f"{c.name}.{p}": v for c in components for p, v in c.parameters.items()}
    types = {c.name: _variable_types(c.fmu) if c.parameters else {} for c in components}
    hierarchical_types = {f"{c.name}.{p}": t for c in components for p, t in types[c.name].items()}
    if hierarchical:      # SSP 1.0: a system's ParameterBindings come before its Elements
        bindings = ET.SubElement(system, _q("ssd", "ParameterBindings"))
        ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {"source": parameter_file(name)})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for c in components:
        comp = ET.SubElement(elements, _q("ssd", "Component"),
                             {"name": c.name, "source": f"resources/{Path(c.fmu).name}",
                              "type": "application/x-fmu-sharedlibrary"})
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        for cname, kind, vtype, unit in _connectors(c.fmu):
            conn = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": cname, "kind": kind})
            attrs = {"unit": unit} if (vtype == "Real" and unit) else {}
            ET.SubElement(conn, _q("ssc", vtype), attrs)
        if c.parameters:
            bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            _parameter_set(ET.SubElement(binding, _q("ssd", "ParameterValues")), name, c.parameters, types[c.name])
    links = ET.SubElement(system, _q("ssd", "Connections"))
    for a, ac, b, bc in connections:
        ET.SubElement(links, _q("ssd", "Connection"),
                      {"startElement": a, "startConnector": ac, "endElement": b, "endConnector": bc})
    _omsimulator_annotation(system, step)
    ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": "0", "stopTime": f"{stop_time:g}"})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # written beside it, then moved into place in one step: a master reading the archive while
    # another process writes it (or a Ctrl-C mid-write) never sees a half-written one
    fd, incoming = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".incoming")
    try:
        with os.fdopen(fd, "wb") as out, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", _pretty(root))
            if hierarchical:
                z.writestr(parameter_file(name), _pretty(_parameter_set(None, name, hierarchical, hierarchical_types)))
            for c in components:
                z.write(c.fmu, f"resources/{Path(c.fmu).name}")
        os.chmod(incoming, 0o644)
        os.replace(incoming, path)
    finally:
        if os.path.exists(incoming):
            os.unlink(incoming)
    return path
