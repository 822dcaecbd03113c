"""wcr: dynamics of a four-wheeled wall-climbing robot (Chokshi & Mehta), as a core and an FMU.

Layers, each importing only those above it in this list:

* ``wcr.physics``: parameters, equations, the paper's cases (nothing of wcr);
* ``wcr.solver``: the stiff solvers and the integrator; ``wcr.control``: the controllers' laws;
* ``wcr.fmi``: variable tables, pythonfmu slaves, building and running the FMUs;
* ``wcr.cosim`` (SSP, the co-simulation master, the mission) and ``wcr.studies`` (the paper's
  cases reproduced, sweeps on Dask); ``wcr.cli``, the ``wcr`` command, on top.

``wcr._version`` and ``wcr.stack_defects`` (every workaround of a pythonfmu, fmpy or SciPy defect)
import nothing of wcr and serve every layer.

The public API below is imported on first use, so ``import wcr`` stays cheap and an FMU, which
carries only the modules its slave imports, never loads the rest.
"""
from __future__ import annotations

import importlib

from ._version import __version__

#: public name -> module (below wcr) that defines it
_API = {
    "Parameters": "physics.parameters", "ParameterError": "physics.parameters",
    "Model": "physics.model", "CASES": "physics.cases", "Case": "physics.cases",
    "Segment": "physics.cases",
    "Integrator": "solver.integrator", "LiftOff": "solver.integrator",
    "Divergence": "solver.integrator", "InputError": "solver.integrator",
    "ModelInvalid": "solver.integrator",
    "build_fmus": "fmi.build", "EarlyEnd": "fmi.runner", "simulate_fmu": "fmi.runner",
}
_ALIASES = {"build_fmus": "build_all", "simulate_fmu": "simulate"}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'wcr' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), _ALIASES.get(name, name))
    globals()[name] = value
    return value


def __dir__():
    return __all__
