"""pythonfmu slave script of WallClimbingRobot.fmu: glue only, the behaviour lives in wcr."""
import importlib
import importlib.util
import sys
from pathlib import Path

# build_fmu.py rewrites this to the private name of the wcr copy packed into the FMU's resources,
# so that the FMU never picks up (or clashes with) another wcr loaded in the same process.
CORE = "wcr"
# ... and this to the SHA-256 of the model compiled ahead of time that the FMU carries, by path
# below the package (the code cache loads nothing that does not match).
COMPILED = {}

if CORE in sys.modules:
    # pythonfmu 0.7.0 runs this script again at every instantiation, with the __file__ of the
    # first import, whose folder the master may have deleted since (wcr/stack_defects.py).
    _robot = importlib.import_module(CORE + ".fmi.robot_slave")
else:
    # The copy is imported through its code_cache module (loaded by path: it decides where the
    # package is imported from), so that compiled code is cached across runs (see there).
    _resources = Path(__file__).resolve().parent
    _spec = importlib.util.spec_from_file_location(f"{CORE}_code_cache", _resources / CORE / "fmi" / "code_cache.py")
    _code_cache = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(_code_cache)
    _robot = _code_cache.import_core(CORE, _resources, "fmi.robot_slave", COMPILED)


class WallClimbingRobot(_robot.RobotSlave):
    author = "wcr developers"
    license = "MIT"
