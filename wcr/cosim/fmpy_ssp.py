"""Running an SSP with fmpy's own ``simulate_ssp`` (fmpy.ssp.simulation), as a fmpy user would,
with the project's workarounds of its defects (wcr.stack_defects, "fmpy 0.3.32: simulate_ssp").

fmpy's algorithm is Jacobi: it steps the components in the order of the SSD's elements, each
with the inputs of the exchange after the step before, and exchanges after all have stepped; so
it computes what the project's master computes with ``algorithm="jacobi"``.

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

from pathlib import Path

import numpy as np

from .. import stack_defects
from .master import CosimError, bound_parameters


def parameter_set(ssp: Path):
    """The system's parameter set (hierarchical names, ``robot.rtol``) that the SSD binds, as
    fmpy's ``simulate_ssp(..., parameter_set=...)`` takes it; None if the system binds none.
    Several bindings are merged in their order (SSP 1.0: a later one takes precedence)."""
    from fmpy.ssp.ssd import ParameterSet, read_ssd
    system = read_ssd(str(ssp)).system
    first = next((pset for b in system.parameterBindings for pset in b.parameterValues), None)
    if first is None:
        return None
    merged = dict(bound_parameters(system))
    for name, p in merged.items():
        p.name = name
    return ParameterSet(name=first.name, parameters=list(merged.values()))


def simulate(ssp: Path, stop_time: float, step: float, record: list | None = None,
             start_time: float = 0.0) -> np.ndarray:
    """Run the system with fmpy's simulate_ssp and the SSD's system parameter set; return a
    structured array with 'time' (the end of each step; no row at the start, which fmpy does
    not record) and the ``record`` signals ("component.connector"; default: all connectors)."""
    from fmpy.ssp.simulation import simulate_ssp
    with stack_defects.fmpy_ssp_exchange_after_initialisation(), stack_defects.fmpy_ssp_parameter_text(), \
            stack_defects.fmpy_ssp_unconnected_inputs():
        result = stack_defects.fmpy_ssp_on_the_step_grid(simulate_ssp, str(ssp), start_time, stop_time, step,
                                                         parameter_set=parameter_set(ssp))
    if record is None:
        return result
    missing = [s for s in record if s not in result.dtype.names]
    if missing:
        raise CosimError(f"cannot record {', '.join(map(repr, missing))} with fmpy's simulate_ssp: it records only "
                         f"the SSD's connectors")
    return result[["time", *record]]
