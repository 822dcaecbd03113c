"""pythonfmu slave script of WallClimbingRobot.fmu: glue only, the behaviour lives in wcr, its
loading in wcr/fmi/host_env.py (start_fmi2). pythonfmu 0.7.0 compiles this text again at every
instantiation: it stays short."""
import importlib
import sys

# The build rewrites these: the private name of the wcr copy packed into the FMU (never another
# wcr of the process), the SHA-256 of its compiled model by path below the package, and that of
# resources/<CORE>.zip, the archive of its sources (wcr/fmi/build.py, pack_sources).
CORE = "wcr"
COMPILED = {}
SOURCES = ""

if CORE in sys.modules:     # a later instantiation (wcr/stack_defects.py: __file__ may be gone)
    _robot = importlib.import_module(CORE + ".fmi.robot_slave")
else:
    import os
    import types
    import zipimport
    # host_env.py first, read with zipimport (stored, so no extension module loads before
    # host_env.adopt_building_python), then checked with the whole archive (open_sources)
    _resources = os.path.dirname(os.path.abspath(__file__))
    _archive = os.path.join(_resources, CORE + ".zip")
    _ran = {"fmi/host_env.py": zipimport.zipimporter(_archive).get_data("fmi/host_env.py")}
    _host_env = types.ModuleType(f"{CORE}_host_env")
    _host_env.__file__ = os.path.join(_archive, "fmi", "host_env.py")
    exec(compile(_ran["fmi/host_env.py"], _host_env.__file__, "exec", dont_inherit=True), _host_env.__dict__)
    _robot, _notes = _host_env.start_fmi2(_host_env, CORE, _resources, "WallClimbingRobot",
                                          "fmi.robot_slave", SOURCES, _ran, COMPILED)


class WallClimbingRobot(_robot.RobotSlave):
    author = "wcr developers"
    license = "MIT"

    def __init__(self, **kwargs):
        from pythonfmu.enums import Fmi2Status
        super().__init__(**kwargs)
        for note in globals().get("_notes", ()):        # about optional packages (host_env.py)
            self.log(note, Fmi2Status.warning)
