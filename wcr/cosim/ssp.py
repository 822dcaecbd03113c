"""Writing SSP 1.0 archives (SystemStructure.ssd plus the FMUs) for a system of FMUs.

Reading uses fmpy.ssp.ssd.read_ssd, which also validates the SSD against the SSP schema.
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.dom import minidom
from xml.etree import ElementTree as ET

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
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
    md = read_model_description(str(fmu))
    return [(v.name, v.causality, v.type, getattr(v, "unit", None)) for v in md.modelVariables
            if v.causality in ("input", "output") and v.type != "String"]


def write_ssp(path: Path, name: str, components: list, connections: list, stop_time: float) -> Path:
    """``connections``: (start element, start connector, end element, end connector) tuples."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": name})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": name})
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
            values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(values, _q("ssv", "ParameterSet"), {"version": "1.0", "name": c.name})
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for pname, value in c.parameters.items():
                p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
                if isinstance(value, bool):
                    ET.SubElement(p, _q("ssv", "Boolean"), {"value": str(value).lower()})
                elif isinstance(value, str):
                    ET.SubElement(p, _q("ssv", "String"), {"value": value})
                else:
                    ET.SubElement(p, _q("ssv", "Real"), {"value": repr(float(value))})
    links = ET.SubElement(system, _q("ssd", "Connections"))
    for a, ac, b, bc in connections:
        ET.SubElement(links, _q("ssd", "Connection"),
                      {"startElement": a, "startConnector": ac, "endElement": b, "endConnector": bc})
    ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": "0", "stopTime": f"{stop_time:g}"})
    xml = minidom.parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", xml)
        for c in components:
            z.write(c.fmu, f"resources/{Path(c.fmu).name}")
    return path
