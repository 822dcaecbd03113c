"""Opening an SSP archive a user brings, safely, and reading its SystemStructure.ssd.

Nothing here trusts the archive:

* **Members.** A component's ``source`` and a parameter binding's ``source`` must name a member of
  the archive: a relative path (``resources/robot.fmu``; percent-escapes decoded, ``./`` dropped)
  with no ``..``, no absolute or drive name, no backslash, no scheme (``file:``, ``http:``), and
  the member must be a regular file (a symlink member is refused). Each FMU is checked the same
  way member by member before anything of it is written.
* **Sizes.** Only what the system uses is read or written: the SSD, the referenced .ssv files and
  the components' FMUs (one copy per FMU file), of each FMU only its modelDescription.xml, its
  binaries for this platform and its resources, unpacked member by member into a private
  temporary folder. Every member is read with a cap on its size (MAX_XML for XML,
  MAX_TOTAL for everything written together) and a cap on its compression ratio (MAX_RATIO for
  members above RATIO_FLOOR bytes), counted on the bytes actually inflated, not on what the zip
  directory claims. The caps and the members' rules live in wcr.fmi.archive, which unpacks
  every FMU outside an SSP too.
* **XML.** Every XML file (the SSD, .ssv files, each FMU's modelDescription.xml before fmpy reads
  it) is parsed by lxml with entities left unresolved, no network, no DTD loading and no huge
  trees; a document with a DTD (``<!DOCTYPE``: entity bombs and external entities need one) is
  refused: SSP and FMI files have none. The SSD is then checked against the SSP 1.0 schema
  (fmpy ships it).

fmpy's own ``read_ssd`` is not used: it parses with lxml's defaults, looks for a connection's
``LinearTransformation`` in the wrong namespace (``ssd:`` instead of SSP 1.0's ``ssc:``, so it is
always ignored), drops the connectors' types and units, and ends in an AttributeError on a Unit
without BaseUnit. Every refusal here is a CosimError of one line naming the member or element.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlsplit

# the archive's caps and rules, one source for the SSP reader and wcr.fmi.runner (re-exported)
from ..fmi.archive import (MAX_MEMBERS, MAX_RATIO, MAX_TOTAL, MAX_XML, RATIO_FLOOR,  # noqa: F401
                           Archive as _Archive, Budget, needed,
                           unpack_fmu as _unpack_fmu)
from .errors import CosimError

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
      "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"}


TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


# --- the archive ---------------------------------------------------------------------------

def member_name(reference: str, what: str) -> str:
    """The archive member a ``source`` attribute names, or a CosimError saying why it names none."""
    if reference is None or not reference.strip():
        raise CosimError(f"{what}: no source")
    parts = urlsplit(reference)
    if parts.scheme or parts.netloc:
        raise CosimError(f"{what}: source {reference!r} is not a member of the archive (a URI with "
                         f"{'scheme ' + repr(parts.scheme) if parts.scheme else 'a host'}; only relative names are opened)")
    if parts.query or parts.fragment:
        raise CosimError(f"{what}: source {reference!r}: a query or fragment names no archive member")
    name = unquote(parts.path)
    if "\\" in name or "\0" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        raise CosimError(f"{what}: source {reference!r} is not a relative name inside the archive")
    pieces = [p for p in name.split("/") if p not in ("", ".")]
    if ".." in pieces or not pieces:
        raise CosimError(f"{what}: source {reference!r} leaves the archive ('..'): refused")
    return "/".join(pieces)


class _Budget(Budget):
    """A Budget whose refusals are CosimErrors (the co-simulation layer's one error)."""
    error = CosimError


class Archive(_Archive):
    """An SSP (or FMU) archive opened for reading single members under the caps (wcr.fmi.archive),
    refusing in CosimErrors."""
    budget_class = _Budget


#: What the FMU ``data`` needs to run here written into ``folder`` (wcr.fmi.archive.unpack_fmu),
#: refusing in CosimErrors when given a budget of :class:`_Budget` (an archive's).
unpack_fmu = _unpack_fmu


# --- XML ---------------------------------------------------------------------------------

_DTD = ("has a document type declaration (<!DOCTYPE ...>, which entity bombs and external entities need and "
        "SSP and FMI files do not use): refused")


def parse_xml(data: bytes, what: str):
    """The root element of ``data``, parsed without entities, network or DTD; a CosimError of one
    line for a DTD (entity bomb, external entity) or malformed XML."""
    from lxml import etree
    if len(data) > MAX_XML:
        raise CosimError(f"{what}: larger than {MAX_XML // 2 ** 20} MiB: refused")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False,
                             huge_tree=False, remove_comments=True, remove_pis=True)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        if b"<!DOCTYPE" in data:
            raise CosimError(f"{what}: {_DTD}") from None
        raise CosimError(f"{what}: not well-formed XML ({exc})") from None
    except ValueError as exc:
        raise CosimError(f"{what}: not XML ({exc})") from None
    tree = root.getroottree()
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None or tree.docinfo.externalDTD is not None:
        raise CosimError(f"{what}: {_DTD}")
    return root


def validate(root, schema: str, what: str) -> None:
    """Check ``root`` against one of the SSP 1.0 schemas fmpy ships (SystemStructureDescription.xsd, ...)."""
    import fmpy.ssp
    from lxml import etree
    path = Path(fmpy.ssp.__file__).parent / "schema" / schema
    xsd = _SCHEMAS.get(schema)
    if xsd is None:
        xsd = _SCHEMAS[schema] = etree.XMLSchema(etree.parse(str(path)))
    if not xsd.validate(root):
        e = xsd.error_log.last_error
        message = e.message
        for prefix, uri in NS.items():
            message = message.replace(f"{{{uri}}}", f"{prefix}:")
        raise CosimError(f"{what} is not valid SSP 1.0: line {e.line}: {message}")


_SCHEMAS = {}


# --- the system ----------------------------------------------------------------------------

@dataclass
class Unit:
    name: str
    exponents: tuple            # kg, m, s, A, K, mol, cd, rad
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class Connector:
    name: str
    kind: str
    type: str | None            # Real, Integer, ... (None: not declared)
    unit: str | None


@dataclass
class Value:
    """A parameter value as bound: its SSP type, its text, its unit (Real only) and where from."""
    type: str
    text: str
    unit: str | None
    origin: str


@dataclass
class Component:
    name: str
    source: str                 # archive member
    connectors: dict            # name -> Connector
    parameters: dict            # variable name -> Value (bindings applied in order)


@dataclass
class Transformation:
    kind: str                   # "linear", "boolean", "integer"
    factor: float = 1.0
    offset: float = 0.0
    map: dict = field(default_factory=dict)


@dataclass
class Connection:
    start: str
    start_connector: str
    end: str
    end_connector: str
    transformation: Transformation | None = None
    suppress_unit_conversion: bool = False

    def __str__(self):
        return f"{self.start}.{self.start_connector} -> {self.end}.{self.end_connector}"


@dataclass
class System:
    name: str
    components: list            # Component, in the order of the SSD's Elements
    connections: list           # Connection
    units: dict                 # name -> Unit (the SSD's and its .ssv files' ssc:Unit)
    system_parameters: dict     # "component.variable" -> Value (the system's bindings)
    start_time: float | None = None
    stop_time: float | None = None


_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _float(text, what):
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise CosimError(f"{what}: {text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise CosimError(f"{what}: {text!r} is not a finite number")
    return value


def _units(parent, prefix, what) -> dict:
    units = {}
    for u in parent.findall(f"{prefix}:Units/ssc:Unit", NS):
        name = u.get("name")
        if name in units:
            raise CosimError(f"{what}: unit {name!r} is defined twice")
        base = u.find("ssc:BaseUnit", NS)
        if base is None:
            raise CosimError(f"{what}: unit {name!r} has no BaseUnit")
        exps = []
        for b in _BASE:
            text = base.get(b, "0")
            try:
                exps.append(int(text))
            except ValueError:
                raise CosimError(f"{what}: unit {name!r}: exponent {b}={text!r} is not an integer") from None
        units[name] = Unit(name, tuple(exps), _float(base.get("factor", "1"), f"{what}: unit {name!r} factor"),
                           _float(base.get("offset", "0"), f"{what}: unit {name!r} offset"))
        if units[name].factor == 0:
            raise CosimError(f"{what}: unit {name!r} has factor 0")
    return units


def add_units(units: dict, more: dict, origin: str) -> None:
    """Add the unit definitions ``more`` (of ``origin``) to ``units``; a name defined otherwise
    before (the SSD's, another parameter set's) is refused rather than silently redefined."""
    for name, unit in more.items():
        known = units.get(name)
        if known is not None and (known.exponents, known.factor, known.offset) != (unit.exponents, unit.factor,
                                                                                   unit.offset):
            raise CosimError(f"{origin}: unit {name!r} is defined otherwise than before (SSD or another parameter "
                             f"set): refused")
        units[name] = unit


def _parameter_set(pset, origin, units) -> dict:
    """name -> Value of an ssv:ParameterSet element; its ssv:Units go into ``units``."""
    add_units(units, _units(pset, "ssv", origin), origin)
    values = {}
    for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        kinds = [child for child in p if isinstance(child.tag, str) and child.tag.startswith(f"{{{NS['ssv']}}}")]
        if len(kinds) != 1:
            raise CosimError(f"{origin}: parameter {name!r} has no value")
        kind = kinds[0].tag.split("}")[1]
        if kind not in ("Real", "Integer", "Boolean", "String"):
            raise CosimError(f"{origin}: parameter {name!r}: ssv:{kind} values are not supported (Real, Integer, "
                             f"Boolean and String are)")
        if name in values:      # one of the two values would be dropped without a word
            raise CosimError(f"{origin}: parameter {name!r} is given twice in one parameter set "
                             f"({values[name].text!r} and {kinds[0].get('value')!r}): give it once")
        values[name] = Value(kind, kinds[0].get("value"), kinds[0].get("unit"), origin)
    return values


def _bindings(element, archive: Archive, what: str, units: dict) -> dict:
    """name -> Value of an element's ParameterBindings, each name with its prefix, a later
    binding taking precedence (SSP 1.0)."""
    values = {}
    for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        kind = b.get("type", "application/x-ssp-parameter-set")
        if kind != "application/x-ssp-parameter-set":
            raise CosimError(f"{what}: parameter binding of type {kind!r}: only SSP parameter sets are supported")
        if b.get("sourceBase", "SSD") != "SSD":
            raise CosimError(f"{what}: parameter binding with sourceBase={b.get('sourceBase')!r}: only sources in "
                             f"the SSP archive are supported")
        if b.find("ssd:ParameterMapping", NS) is not None:
            raise CosimError(f"{what}: parameter binding with a ParameterMapping: not supported (refused rather "
                             f"than ignored)")
        prefix = b.get("prefix") or ""
        sets = []
        if b.get("source") is not None:
            member = member_name(b.get("source"), f"{what}: parameter binding")
            root = parse_xml(archive.read(member, f"{what}: parameter binding", MAX_XML), f"{member}")
            validate(root, "SystemStructureParameterValues.xsd", member)
            sets.append((root, member))
        for pset in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
            sets.append((pset, f"{what}'s inline parameter set"))
        for pset, origin in sets:
            for name, value in _parameter_set(pset, origin, units).items():
                values[prefix + name] = value
    return values


def _transformation(c, what) -> Transformation | None:
    found = [t for t in c if isinstance(t.tag, str) and t.tag.startswith(f"{{{NS['ssc']}}}")
             and t.tag.endswith("Transformation")]
    if not found:
        return None
    t = found[0]
    kind = t.tag.split("}")[1]
    if kind == "LinearTransformation":
        return Transformation("linear", _float(t.get("factor", "1"), f"{what}: factor"),
                              _float(t.get("offset", "0"), f"{what}: offset"))
    if kind in ("BooleanMappingTransformation", "IntegerMappingTransformation"):
        mapping = {}
        for entry in t.findall("ssc:MapEntry", NS):
            try:
                if kind == "BooleanMappingTransformation":
                    source, target = (_boolean(entry.get(k), what) for k in ("source", "target"))
                else:
                    source, target = int(entry.get("source")), int(entry.get("target"))
            except (TypeError, ValueError):
                raise CosimError(f"{what}: {kind} entry {dict(entry.attrib)} is not a pair of values") from None
            if source in mapping:
                raise CosimError(f"{what}: {kind} maps source {entry.get('source')} twice")
            mapping[source] = target
        return Transformation("boolean" if kind.startswith("Boolean") else "integer", map=mapping)
    raise CosimError(f"{what}: ssc:{kind} is not supported (linear, Boolean and Integer mappings are)")


def _boolean(text, what):
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise CosimError(f"{what}: {text!r} is not a Boolean (true, false, 1 or 0)")


def read_system(archive: Archive) -> System:
    """The system of the archive's SystemStructure.ssd (SSP 1.0), or a CosimError naming what of
    it is malformed or not supported (nested systems, signal dictionaries, connections to the
    system's own connectors, parameter mappings, components that are not FMUs)."""
    root = parse_xml(archive.read("SystemStructure.ssd", "the SSP", MAX_XML), "SystemStructure.ssd")
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise CosimError(f"SystemStructure.ssd: the root element is {root.tag!r}, not an SSP 1.0 "
                         f"ssd:SystemStructureDescription")
    validate(root, "SystemStructureDescription.xsd", "SystemStructure.ssd")
    units = _units(root, "ssd", "SystemStructure.ssd")
    system = root.find("ssd:System", NS)
    sname = system.get("name")
    for tag, why in (("ssd:Elements/ssd:System", "nested systems"),
                     ("ssd:Elements/ssd:SignalDictionaryReference", "signal dictionary references")):
        if system.find(tag, NS) is not None:
            raise CosimError(f"system {sname!r}: {why} are not supported")
    components, names = [], set()
    for e in system.findall("ssd:Elements/ssd:Component", NS):
        name = e.get("name")
        what = f"component {name!r}"
        if name in names:
            raise CosimError(f"{what} appears twice in system {sname!r}")
        names.add(name)
        kind = e.get("type", "application/x-fmu-sharedlibrary")
        if kind != "application/x-fmu-sharedlibrary":
            raise CosimError(f"{what}: type {kind!r}: only FMUs (application/x-fmu-sharedlibrary) are supported")
        if e.get("implementation", "any") not in ("any", "CoSimulation"):
            raise CosimError(f"{what}: implementation {e.get('implementation')!r}: only co-simulation is supported")
        connectors = {}
        for c in e.findall("ssd:Connectors/ssd:Connector", NS):
            declared = [t for t in c if isinstance(t.tag, str) and t.tag.split("}")[1] in TYPES
                        and t.tag.startswith(f"{{{NS['ssc']}}}")]
            ctype = declared[0].tag.split("}")[1] if declared else None
            if c.get("name") in connectors:
                raise CosimError(f"{what}: connector {c.get('name')!r} is declared twice")
            connectors[c.get("name")] = Connector(c.get("name"), c.get("kind"), ctype,
                                                  declared[0].get("unit") if declared else None)
        source = member_name(e.get("source"), what)
        components.append(Component(name, source, connectors, _bindings(e, archive, what, units)))
    connections = []
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        start, end = c.get("startElement"), c.get("endElement")
        text = f"connection {start}.{c.get('startConnector')} -> {end}.{c.get('endConnector')}"
        if start is None or end is None:
            raise CosimError(f"{text}: connections to the system's own connectors are not supported")
        connections.append(Connection(start, c.get("startConnector"), end, c.get("endConnector"),
                                      _transformation(c, text), c.get("suppressUnitConversion", "").strip() in ("true", "1")))
    system_parameters = _bindings(system, archive, f"system {sname!r}", units)
    start = stop = None
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        if experiment.get("startTime") is not None:
            start = _float(experiment.get("startTime"), "DefaultExperiment startTime")
        if experiment.get("stopTime") is not None:
            stop = _float(experiment.get("stopTime"), "DefaultExperiment stopTime")
    return System(sname, components, connections, units, system_parameters, start, stop)
