"""What a connection does to a value on its way (SSP 1.0): types, units and transformations.

* **Types.** A connection joins variables of one type (Real, Integer or Boolean: String,
  Enumeration and Binary connections are refused, as the master exchanges none). SSP 1.0
  changes a type only through a transformation written for it, so Real into Integer, Integer into
  Real or anything into Boolean is refused, naming the connection and both types (fmpy and
  libcosim would truncate or assert).
* **Units** (Real only). Each end's unit is the connector's declared unit, else the FMU
  variable's (a declared unit that differs from the FMU's is refused). A unit name is defined by
  the SSD's (or a parameter set's) ``ssc:Unit``, else by the FMU's UnitDefinitions, else by the
  small table UNITS below. Two equal names need nothing; two units with the same base-unit
  exponents are converted through SI, ``si = factor_s v + offset_s``, ``target = (si - offset_t) /
  factor_t`` (SSP 1.0's unit conversion); any other pair is refused ("N.m into N"), and so is a
  unit that has no definition anywhere when the other end's differs. ``suppressUnitConversion=
  "true"`` passes the value unchanged.
* **Transformations.** ``ssc:LinearTransformation``: ``target = factor source + offset``, and the
  result is taken as the value in the target's unit: a connection with a transformation gets no
  unit conversion besides it (as libcosim applies it, whose results ours then equal).
  ``ssc:BooleanMappingTransformation`` and ``ssc:IntegerMappingTransformation`` map each source
  value through their entries; a value with no entry is refused at the step that delivers it,
  naming the connection. A transformation on a type it does not apply to is refused.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..fmi.variables import article
from .errors import CosimError

#: Units known without a definition in the SSD or the FMU: name -> (kg, m, s, A, K, mol, cd, rad)
#: exponents, factor, offset (value in SI = factor value + offset).
UNITS = {
    "1": ((0, 0, 0, 0, 0, 0, 0, 0), 1.0, 0.0),
    "m": ((0, 1, 0, 0, 0, 0, 0, 0), 1.0, 0.0), "mm": ((0, 1, 0, 0, 0, 0, 0, 0), 1e-3, 0.0),
    "cm": ((0, 1, 0, 0, 0, 0, 0, 0), 1e-2, 0.0), "km": ((0, 1, 0, 0, 0, 0, 0, 0), 1e3, 0.0),
    "s": ((0, 0, 1, 0, 0, 0, 0, 0), 1.0, 0.0), "ms": ((0, 0, 1, 0, 0, 0, 0, 0), 1e-3, 0.0),
    "kg": ((1, 0, 0, 0, 0, 0, 0, 0), 1.0, 0.0), "g": ((1, 0, 0, 0, 0, 0, 0, 0), 1e-3, 0.0),
    "N": ((1, 1, -2, 0, 0, 0, 0, 0), 1.0, 0.0), "kN": ((1, 1, -2, 0, 0, 0, 0, 0), 1e3, 0.0),
    "N.m": ((1, 2, -2, 0, 0, 0, 0, 0), 1.0, 0.0), "m/s": ((0, 1, -1, 0, 0, 0, 0, 0), 1.0, 0.0),
    "km/h": ((0, 1, -1, 0, 0, 0, 0, 0), 1 / 3.6, 0.0), "m/s2": ((0, 1, -2, 0, 0, 0, 0, 0), 1.0, 0.0),
    "rad": ((0, 0, 0, 0, 0, 0, 0, 1), 1.0, 0.0), "deg": ((0, 0, 0, 0, 0, 0, 0, 1), 3.141592653589793 / 180, 0.0),
    "rad/s": ((0, 0, -1, 0, 0, 0, 0, 1), 1.0, 0.0), "K": ((0, 0, 0, 0, 1, 0, 0, 0), 1.0, 0.0),
    "degC": ((0, 0, 0, 0, 1, 0, 0, 0), 1.0, 273.15), "Pa": ((1, -1, -2, 0, 0, 0, 0, 0), 1.0, 0.0),
    "W": ((1, 2, -3, 0, 0, 0, 0, 0), 1.0, 0.0), "V": ((1, 2, -3, -1, 0, 0, 0, 0), 1.0, 0.0),
    "A": ((0, 0, 0, 1, 0, 0, 0, 0), 1.0, 0.0),
}


@dataclass
class Conversion:
    """A unit conversion: target = (factor_s v + offset_s - offset_t) / factor_t."""
    factor_s: float
    offset_s: float
    factor_t: float
    offset_t: float


def definition(unit: str, ssd_units: dict, fmu_units: dict):
    """(exponents, factor, offset) of a unit name, or None where nothing defines it."""
    if unit in ssd_units:
        u = ssd_units[unit]
        return tuple(u.exponents), u.factor, u.offset
    if unit in fmu_units:
        b = fmu_units[unit]
        return (b.kg, b.m, b.s, b.A, b.K, b.mol, b.cd, b.rad), float(b.factor), float(b.offset)
    return UNITS.get(unit)


def unit_conversion(connection: str, unit_s, unit_t, ssd_units, fmu_units_s, fmu_units_t):
    """None (nothing to do) or the Conversion from ``unit_s`` to ``unit_t``; a CosimError where
    SSP 1.0 allows none."""
    if not unit_s or not unit_t or unit_s == unit_t:
        return None          # an undeclared unit is taken as the other end's (SSP 1.0: no check)
    ds, dt = definition(unit_s, ssd_units, fmu_units_s), definition(unit_t, ssd_units, fmu_units_t)
    if ds is None or dt is None:
        missing = unit_s if ds is None else unit_t
        raise CosimError(f"{connection}: {unit_s} into {unit_t}: unit {missing!r} has no definition "
                         f"(no ssc:Unit in the SSD, no UnitDefinition in the FMU), so it cannot be converted")
    if ds[0] != dt[0]:
        raise CosimError(f"{connection}: {unit_s} into {unit_t}: the units have different base units "
                         f"and cannot be converted (add an ssc:LinearTransformation, or suppressUnitConversion, "
                         f"if the connection is meant)")
    if ds[1:] == dt[1:]:
        return None
    return Conversion(ds[1], ds[2], dt[1], dt[2])


def check_types(connection, type_s, type_t, transformation):
    """Refuse a type change and a transformation on a type it does not apply to."""
    if type_s != type_t:
        raise CosimError(f"{connection}: {type_s} into {type_t}: SSP 1.0 connects variables of one type "
                         f"({article(type_s)} {type_s} would be {'truncated' if type_t == 'Integer' else 'reinterpreted'})")
    if type_s in ("Enumeration", "Binary", "String"):
        raise CosimError(f"{connection}: {type_s} connections are not supported (Real, Integer and Boolean "
                         f"values are exchanged)")
    if transformation is not None:
        applies = {"linear": "Real", "boolean": "Boolean", "integer": "Integer"}[transformation.kind]
        if applies != type_s:
            raise CosimError(f"{connection}: a {transformation.kind} transformation on a {type_s} "
                             f"connection (it applies to {applies})")
