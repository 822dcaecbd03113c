"""pythonfmu slave script of WallClimbingRobot.fmu: glue only, the behaviour lives in wcr."""
import importlib
import importlib.util
import sys
from pathlib import Path

# build_fmu.py rewrites this to the private name of the wcr copy packed into the FMU's resources,
# so that the FMU never picks up (or clashes with) another wcr loaded in the same process.
CORE = "wcr"

if CORE in sys.modules:
    # pythonfmu 0.7.0 runs this script again at every instantiation, with the __file__ of the
    # first import, whose folder the master may have deleted since.
    _robot = importlib.import_module(CORE + ".robot_slave")
else:
    # The copy is imported through its fmu_import module (loaded by path: it decides where the
    # package is imported from), so that compiled code is cached across runs (see there).
    _resources = Path(__file__).resolve().parent
    _spec = importlib.util.spec_from_file_location(f"{CORE}_fmu_import", _resources / CORE / "fmu_import.py")
    _fmu_import = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(_fmu_import)
    _robot = _fmu_import.import_core(CORE, _resources, "robot_slave")


class WallClimbingRobot(_robot.RobotSlave):
    author = "wcr developers"
    license = "MIT"
