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

#: public name -> module (below wcr) that defines it; docs/python-api.md shows them in use.
#: One name per concept: ``simulate``/``simulate_case`` run the core (no FMU; rows of
#: RESULT_COLUMNS), ``simulate_fmu``/``simulate_fmu_case`` the robot FMU through fmpy (a
#: structured array of its outputs by name).
_API = {
    "Parameters": "physics.parameters", "ParameterError": "physics.parameters",
    "Model": "physics.model", "CASES": "physics.cases", "Case": "physics.cases",
    "Segment": "physics.cases",
    "Integrator": "solver.integrator", "LiftOff": "solver.integrator",
    "Divergence": "solver.integrator", "InputError": "solver.integrator",
    "ModelInvalid": "solver.integrator",
    "simulate": "solver.simulation", "simulate_case": "solver.simulation",
    "column": "solver.simulation", "RESULT_COLUMNS": "solver.simulation",
    "build_fmus": "fmi.build", "EarlyEnd": "fmi.runner", "simulate_fmu": "fmi.runner",
    "simulate_fmu_case": "fmi.runner", "case_input": "fmi.runner",
    "ensure_robot_fmu": "fmi.runner", "friction_use": "fmi.runner", "not_holding": "fmi.runner",
    "simulate_ssp": "cosim.master", "CosimError": "cosim.master",
    "run_study": "studies.sweep",
}
_ALIASES = {"build_fmus": "build_all", "simulate_ssp": "simulate"}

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
