"""The test suite's own FMU (tests/probe_fmu.c, compiled with gcc and fmpy's FMI 2.0 headers) and
SSP archives of it written as text, for checking the co-simulation master against libcosim and
for refusals: nothing here comes from the project's FMU builder or SSP writer."""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

UNIT_DEFINITIONS = """  <UnitDefinitions>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
    <Unit name="degC"><BaseUnit K="1" offset="273.15"/></Unit>
    <Unit name="K"><BaseUnit K="1"/></Unit>
  </UnitDefinitions>
"""


def model_description(name: str, unit_u: str, unit_y: str, b: str = "b") -> str:
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{{probe-{name}}}" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>
{UNIT_DEFINITIONS}  <ModelVariables>
    <ScalarVariable name="c" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Real start="0" unit="{unit_y}"/></ScalarVariable>
    <ScalarVariable name="gain" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="2" causality="input" variability="continuous"><Real start="0" unit="{unit_u}"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="output" variability="continuous" initial="calculated"><Real unit="{unit_y}"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="4" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="threshold" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real start="0.5" unit="{unit_u}"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="i_in" valueReference="1" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="2" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="b_in" valueReference="0" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="{b}" valueReference="1" causality="output" variability="discrete" initial="calculated"><Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies="3"/>
      <Unknown index="5"/>
      <Unknown index="9" dependencies="8"/>
      <Unknown index="11" dependencies="3 10"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="4" dependencies="1 2 3"/>
      <Unknown index="5" dependencies="1"/>
      <Unknown index="9" dependencies="7 8"/>
      <Unknown index="11" dependencies="3 6 10"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


VARIANTS = {"ProbeN": ("N", "N"), "ProbeNm": ("N.m", "N.m"), "ProbeMm": ("mm", "mm"), "ProbeM": ("m", "m"),
            "ProbeDegC": ("degC", "degC"), "ProbeK": ("K", "K"), "ProbeStall": ("1", "1"),
            "ProbeLbf": ("lbf", "lbf")}            # a unit the FMU does not define


def build(folder: Path) -> dict:
    """name -> FMU path of every variant in VARIANTS, compiled once into ``folder``; skips the test
    where no C compiler or FMI headers are found."""
    from wcr.fmi.build import c_compiler, fmi2_headers
    cc, headers = c_compiler(), fmi2_headers()
    if cc is None or headers is None:
        pytest.skip("no C compiler or no FMI 2.0 headers (fmpy's c-code) to build the probe FMU")
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / "probe.so"
    if not library.exists():
        subprocess.run([cc, "-shared", "-fPIC", "-O1", "-o", str(library), str(HERE / "probe_fmu.c"),
                        f"-I{headers}"], check=True, capture_output=True, timeout=120)
    fmus = {}
    for name, (unit_u, unit_y) in VARIANTS.items():
        fmu = folder / f"{name}.fmu"
        if not fmu.exists():
            with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", model_description(name, unit_u, unit_y,
                                                                     "stalled" if name == "ProbeStall" else "b"))
                z.write(library, f"binaries/linux64/{name}.so")
        fmus[name] = fmu
    return fmus


def connector(name, kind, vtype, unit=None):
    unit = f' unit="{unit}"' if unit else ""
    return f'<ssd:Connector name="{name}" kind="{kind}"><ssc:{vtype}{unit}/></ssd:Connector>'


def ssd(components, connections, parameters="", units="", header='<?xml version="1.0" encoding="UTF-8"?>'):
    """An SSD text: ``components`` (name, fmu file name, connectors xml, parameter bindings xml),
    ``connections`` (xml of ssd:Connection elements)."""
    elements = "\n".join(
        f'<ssd:Component name="{n}" source="{src}" type="application/x-fmu-sharedlibrary">'
        f'<ssd:Connectors>{conns}</ssd:Connectors>{bindings}</ssd:Component>'
        for n, src, conns, bindings in components)
    return f"""{header}
<ssd:SystemStructureDescription version="1.0" name="probes" xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
<ssd:System name="probes">{parameters}
<ssd:Elements>
{elements}
</ssd:Elements>
{"<ssd:Connections>" + connections + "</ssd:Connections>" if connections else ""}
</ssd:System>{units}
<ssd:DefaultExperiment startTime="0" stopTime="1"/>
</ssd:SystemStructureDescription>
"""


def inline_parameters(values: dict) -> str:
    """An inline ssd:ParameterBinding of ``values``: name -> (type, text)."""
    body = "".join(f'<ssv:Parameter name="{n}"><ssv:{t} value="{v}"/></ssv:Parameter>' for n, (t, v) in values.items())
    return (f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" '
            f'name="p"><ssv:Parameters>{body}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
            f'</ssd:ParameterBinding></ssd:ParameterBindings>')


def connection(a, ac, b, bc, inner="", extra=""):
    return (f'<ssd:Connection startElement="{a}" startConnector="{ac}" endElement="{b}" endConnector="{bc}"{extra}>'
            f'{inner}</ssd:Connection>')


def write(path: Path, ssd_text: str, fmus: dict, extra_members: dict | None = None) -> Path:
    """The archive: SystemStructure.ssd and each FMU of ``fmus`` (member name -> FMU path)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd_text)
        for member, fmu in fmus.items():
            z.write(fmu, member)
        for member, data in (extra_members or {}).items():
            z.writestr(member, data)
    return path


def probe_connectors(unit_u, unit_y):
    return (connector("u", "input", "Real", unit_u) + connector("i_in", "input", "Integer")
            + connector("b_in", "input", "Boolean") + connector("y", "output", "Real", unit_y)
            + connector("x", "output", "Real") + connector("n", "output", "Integer") + connector("b", "output", "Boolean"))


def chain(tmp: Path, fmus: dict, a="ProbeN", b="ProbeN", c="ProbeN", transformation="", extra_ab="",
          params_a=None, params_b=None) -> Path:
    """Three probes A -> B -> C (y to u, n to i_in, b to b_in) and C.y back to nothing; A's
    inputs unconnected. ``transformation``: xml inside the A.y -> B.u connection."""
    units = {k: v for k, v in VARIANTS.items()}
    comps = [("A", f"resources/{a}.fmu", probe_connectors(*units[a]), inline_parameters(params_a or {"c": ("Real", "0.75"), "gain": ("Real", "2.0"), "k": ("Integer", "3")})),
             ("B", f"resources/{b}.fmu", probe_connectors(*units[b]), inline_parameters(params_b or {"c": ("Real", "0.25"), "gain": ("Real", "-1.5")})),
             ("C", f"resources/{c}.fmu", probe_connectors(*units[c]), inline_parameters({"gain": ("Real", "0.5")}))]
    conns = "\n".join([connection("A", "y", "B", "u", transformation, extra_ab), connection("A", "n", "B", "i_in"),
                       connection("A", "b", "B", "b_in"), connection("B", "y", "C", "u"),
                       connection("B", "n", "C", "i_in"), connection("B", "b", "C", "b_in"),
                       connection("B", "x", "A", "u")])
    members = {f"resources/{name}.fmu": fmus[name] for name in {a, b, c}}
    return write(tmp / "chain.ssp", ssd(comps, conns), members)


@pytest.fixture(scope="session")
def probes(tmp_path_factory):
    return build(tmp_path_factory.mktemp("probe_fmus"))


def copy(fmu: Path, to: Path) -> Path:
    shutil.copy(fmu, to)
    return to
