"""pythonfmu slave script of WallClimbingRobot.fmu: glue only, the behaviour lives in wcr."""
import importlib
import importlib.util
import os
import sys

# build_fmu.py rewrites this to the private name of the wcr copy packed into the FMU's resources,
# so that the FMU never picks up (or clashes with) another wcr loaded in the same process.
CORE = "wcr"
# ... and this to the SHA-256 of the model compiled ahead of time that the FMU carries, by path
# below the package (the code cache loads nothing that does not match).
COMPILED = {}


def _load_by_path(name, folder="fmi"):
    """A standard-library-only module of the FMU's copy of wcr, loaded from its file."""
    spec = importlib.util.spec_from_file_location(f"{CORE}_{name}", os.path.join(_resources, CORE, folder, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


if CORE in sys.modules:
    # pythonfmu 0.7.0 runs this script again at every instantiation, with the __file__ of the
    # first import, whose folder the master may have deleted since (wcr/stack_defects.py).
    _robot = importlib.import_module(CORE + ".fmi.robot_slave")
else:
    _resources = os.path.dirname(os.path.abspath(__file__))
    # In a host that is not Python: bring up the interpreter that built the FMU; then check what
    # the model needs, so that a missing package fails fmi2Instantiate with its name (host_env.py).
    _host_env = _load_by_path("host_env")
    _host_env.adopt_building_python(_resources)
    # ... and end it cleanly at exit even if this instantiation fails below (wcr/stack_defects.py)
    _load_by_path("stack_defects", "").end_interpreter_before_extensions(_resources, "WallClimbingRobot")
    _notes = _host_env.require("WallClimbingRobot", _resources, f"{CORE}/solver/_radau_aot")
    # The copy is imported through its code_cache module (it decides where the package is
    # imported from), so that compiled code is cached across runs (see there).
    _robot = _load_by_path("code_cache").import_core(CORE, _resources, "fmi.robot_slave", COMPILED)


class WallClimbingRobot(_robot.RobotSlave):
    author = "wcr developers"
    license = "MIT"

    def __init__(self, **kwargs):
        from pythonfmu.enums import Fmi2Status
        super().__init__(**kwargs)
        for note in globals().get("_notes", ()):        # about optional packages (host_env.py)
            self.log(note, Fmi2Status.warning)
