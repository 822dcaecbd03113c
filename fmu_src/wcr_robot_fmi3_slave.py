"""pythonfmu3 slave script of WallClimbingRobot-fmi3.fmu (FMI 3.0): glue only, the behaviour
lives in wcr/fmi/fmi3_slave.py."""
import importlib
import importlib.util
import os
import sys

from pythonfmu3 import Fmi3SlaveBase

# wcr.fmi.build rewrites this to the private name of the wcr copy packed into the FMU's resources.
CORE = "wcr"
# ... and this to the SHA-256 of the model compiled ahead of time that the FMU carries.
COMPILED = {}

if CORE in sys.modules:
    _robot = importlib.import_module(CORE + ".fmi.fmi3_slave")
else:
    _resources = os.path.dirname(os.path.abspath(__file__))
    _spec = importlib.util.spec_from_file_location(f"{CORE}_code_cache",
                                                   os.path.join(_resources, CORE, "fmi", "code_cache.py"))
    _code_cache = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(_code_cache)
    _robot = _code_cache.import_core(CORE, _resources, "fmi.fmi3_slave", COMPILED)


# Fmi3SlaveBase is named among the bases because pythonfmu3 finds the class by that text
# (wcr/stack_defects.py, pythonfmu3_class_by_text).
class WallClimbingRobot(_robot.Robot3Slave, Fmi3SlaveBase):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author = "wcr developers"
        self.license = "MIT"
