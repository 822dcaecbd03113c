"""wcr: dynamics of a four-wheeled wall-climbing robot (Chokshi & Mehta), as a core and an FMU."""
from ._version import __version__

from .parameters import Parameters, ParameterError  # noqa: E402
from .model import Model  # noqa: E402
from .integrator import Integrator, LiftOff, Divergence, InputError, ModelInvalid  # noqa: E402
from .cases import CASES  # noqa: E402

__all__ = ["Parameters", "ParameterError", "Model", "Integrator", "LiftOff", "Divergence",
           "InputError", "ModelInvalid", "CASES", "__version__"]
