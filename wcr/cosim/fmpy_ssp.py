"""Running an SSP with fmpy's own ``simulate_ssp`` (fmpy.ssp.simulation), as a fmpy user would,
with the project's workarounds of its defects (wcr.stack_defects, "fmpy 0.3.32: simulate_ssp").

fmpy's algorithm is Jacobi: it steps the components in the order of the SSD's elements, each
with the inputs of the exchange after the step before, and exchanges after all have stepped; so
it computes what the project's master computes with ``algorithm="jacobi"`` on the systems fmpy's
runner can run. Which those are is checked first, by the project's own reader (wcr.cosim.master.load:
safe opening, types, units): fmpy's runner applies no transformation and no unit conversion,
connects only declared connectors, sets every declared input connector that no connection feeds
to 0 at every step, knows no String connector, and matches parameters to components by name
prefix; a system that needs any of these is refused in one line saying so (use the project's
master). fmpy then runs a copy of the archive that holds only the members the system uses (its
own ``extract`` would unpack every member, and join a component's source to its folder as
written).

    from wcr.cosim import fmpy_ssp
    result = fmpy_ssp.simulate("examples/closed_loop.ssp", stop_time=90, step=0.01)

is, in fmpy's own terms::

    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv
    parameters = read_ssv("examples/closed_loop.ssp", resource="resources/closed_loop.ssv")
    with stack_defects.fmpy_ssp_exchange_after_initialisation(), stack_defects.fmpy_ssp_parameter_text(), \
            stack_defects.fmpy_ssp_unconnected_inputs():
        simulate_ssp("examples/closed_loop.ssp", stop_time=90, step_size=0.01, parameter_set=parameters)
"""
from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from .. import stack_defects
from . import ssp_read
from .errors import CosimError
from .master import Plan, load


def cannot(plan: Plan) -> str | None:
    """What of the system fmpy's simulate_ssp cannot run as SSP 1.0 means it (None: nothing)."""
    for link in plan.links:
        c = link.connection
        if link.transformation is not None:
            return f"connection {c} has a {link.transformation.kind} transformation, which fmpy's simulate_ssp ignores"
        if link.conversion is not None:
            return f"connection {c} converts {link.unit_s} into {link.unit_t}, which fmpy's simulate_ssp does not"
        for element, connector in ((c.start, c.start_connector), (c.end, c.end_connector)):
            if connector not in plan.component(element).connectors:
                return (f"connection {c}: {element}.{connector} is no declared connector of {element!r}, and fmpy's "
                        f"simulate_ssp connects only declared connectors")
    names = [c.name for c in plan.system.components]
    for comp in plan.system.components:
        for name, connector in comp.connectors.items():
            v = plan.model(comp.name).variables[name]
            if v.type == "String":
                return f"{comp.name}.{name} is a String connector, which fmpy's simulate_ssp cannot exchange"
            # an input no connection reaches keeps its start value, as in the project's master
            # (stack_defects.fmpy_ssp_unconnected_inputs)
        clash = [n for n in names if n != comp.name and n.startswith(comp.name)]
        if clash and plan.parameters[comp.name]:
            return (f"component names {comp.name!r} and {clash[0]!r}: fmpy's simulate_ssp gives a component every "
                    f"parameter whose name begins with its own")
    return None


def initial_exchange_caveat(ssp: Path, result: np.ndarray, step: float, start_time: float = 0.0,
                            parameters: dict | None = None) -> str | None:
    """Where fmpy's first step differs from the project's master's: fmpy exchanges values once,
    each component's outputs as soon as it is initialised, in the order of the elements
    (stack_defects.fmpy_ssp_exchange_after_initialisation), while SSP's initial exchange (the
    master's, libcosim's) repeats it to a fixed point. The outputs in fmpy's first row against the
    master's after one step; None where they agree (within 1e-12)."""
    from .master import simulate as master_simulate
    outputs = [n for n in result.dtype.names[1:]]
    plan = load(ssp, parameters)
    outputs = [n for n in outputs if (cv := plan.split(n)) is not None
               and plan.model(cv[0]).variables[cv[1]].causality == "output"]
    if not outputs or not len(result):
        return None
    mine = master_simulate(ssp, start_time + step, step, "jacobi", outputs, start_time, parameters)
    for name in outputs:
        a, b = float(result[name][0]), float(mine[name][1])
        if not abs(a - b) <= 1e-12 * max(1.0, abs(b)):
            return (f"fmpy's first step differs from SSP's initial exchange ({name} = {a:.9g} after it, {b:.9g} with "
                    f"the project's master): fmpy exchanges values once after initialisation, in the order of the "
                    f"elements, where an output depends on an input during initialisation")
    return None


def parameter_set(plan: Plan):
    """Every value the system binds (the components', the system's and the caller's, merged as
    the project's master merges them), with hierarchical names (``robot.rtol``), as fmpy's
    ``simulate_ssp(..., parameter_set=...)`` takes them; None if there are none."""
    from fmpy.ssp.ssd import Parameter, ParameterSet
    parameters = []
    for comp, values in plan.parameters.items():
        for name, value in values.items():
            v = plan.model(comp).variables[name]
            parameters.append(Parameter(name=f"{comp}.{name}", type=v.type, value=value))
    return ParameterSet(name=plan.system.name, parameters=parameters) if parameters else None


def _needed_fmu(model, budget) -> bytes:
    """The FMU with only the members needed to run it here (ssp_read: its modelDescription.xml,
    binaries for this platform, resources), each inflated under the caps: fmpy's extract unpacks
    every member of an FMU."""
    import io
    fmu = ssp_read.Archive(model.data, model.member, budget, checked=ssp_read.needed)
    out = io.BytesIO()
    try:
        with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as z:
            for name, info in fmu.members.items():
                if not info.is_dir() and ssp_read.needed(name):
                    z.writestr(name, fmu.read(name, model.member))
    finally:
        fmu.close()
    return out.getvalue()


def _used_copy(ssp: Path, plan: Plan, folder: Path) -> Path:
    """A copy of the archive with only the members the system uses (the SSD, .ssv files, FMUs,
    each read and checked by master.load) and of each FMU only what it needs to run."""
    copy = folder / "system.ssp"
    budget = ssp_read._Budget()
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(copy, "w", zipfile.ZIP_STORED) as out:
        for member in plan.members:
            out.writestr(member, _needed_fmu(plan.models[member], budget) if member in plan.models else src.read(member))
    return copy


def simulate(ssp: Path, stop_time: float, step: float, record: list | None = None,
             start_time: float = 0.0, parameters: dict | None = None) -> np.ndarray:
    """Run the system with fmpy's simulate_ssp and every bound parameter; return a structured
    array with 'time' (the end of each step; no row at the start, which fmpy does not record) and
    the ``record`` signals ("component.connector"; default: all connectors)."""
    from fmpy.ssp.simulation import simulate_ssp
    plan = load(ssp, parameters)
    reason = cannot(plan)
    if reason:
        raise CosimError(f"--master fmpy: {reason}; the project's master (--master wcr) runs it")
    folder = Path(tempfile.mkdtemp(prefix="wcr_fmpy_ssp_"))
    try:
        copy = _used_copy(Path(ssp), plan, folder)
        with stack_defects.fmpy_ssp_exchange_after_initialisation(), stack_defects.fmpy_ssp_parameter_text(), \
                stack_defects.fmpy_ssp_unconnected_inputs(), stack_defects.fmpy_ssp_temporary_folders(folder):
            result = stack_defects.fmpy_ssp_on_the_step_grid(simulate_ssp, str(copy), start_time, stop_time, step,
                                                             parameter_set=parameter_set(plan))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    if record is None:
        return result
    missing = [s for s in record if s not in result.dtype.names]
    if missing:
        raise CosimError(f"cannot record {', '.join(map(repr, missing))} with fmpy's simulate_ssp: it records only "
                         f"the SSD's connectors")
    return result[["time", *record]]
