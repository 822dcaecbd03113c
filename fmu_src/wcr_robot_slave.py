"""pythonfmu slave script of WallClimbingRobot.fmu: glue only, the behaviour lives in wcr."""
import importlib
import os
import sys

# build_fmu.py rewrites this to the private name of the wcr copy packed into the FMU's resources,
# so that the FMU never picks up (or clashes with) another wcr loaded in the same process.
CORE = "wcr"
# ... and this to the SHA-256 of the model compiled ahead of time that the FMU carries (in the
# archive below), by path below the package (the code cache loads nothing that does not match).
COMPILED = {}
# ... and this to the SHA-256 of resources/<CORE>.zip, the archive of the copy's Python sources,
# its compiled model and pythonfmu's package (wcr/fmi/build.py, pack_sources): none of it is
# imported unless the archive matches.
SOURCES = ""


if CORE in sys.modules:
    # pythonfmu 0.7.0 runs this script again at every instantiation, with the __file__ of the
    # first import, whose folder the master may have deleted since (wcr/stack_defects.py).
    _robot = importlib.import_module(CORE + ".fmi.robot_slave")
else:
    import types
    import zipimport

    _resources = os.path.dirname(os.path.abspath(__file__))
    _archive = os.path.join(_resources, CORE + ".zip")
    # host_env.py (standard library only, nothing but os and sys at import time) comes first, read
    # with zipimport, which needs no extension module for a member stored uncompressed (the build
    # stores this one so, and deflates the others): in a host that is not Python, no extension
    # module may load before adopt_building_python has made libpython's symbols global. Its bytes are checked with the whole archive right after (open_sources).
    _ran = {"fmi/host_env.py": zipimport.zipimporter(_archive).get_data("fmi/host_env.py")}
    _host_env = types.ModuleType(f"{CORE}_host_env")
    _host_env.__file__ = os.path.join(_archive, "fmi", "host_env.py")
    exec(compile(_ran["fmi/host_env.py"], _host_env.__file__, "exec", dont_inherit=True), _host_env.__dict__)
    # In a host that is not Python: bring up the interpreter that built the FMU; then check what
    # the model needs, so that a missing package fails fmi2Instantiate with its name (host_env.py).
    _host_env.adopt_building_python(_resources)
    _sources = _host_env.open_sources(_archive, SOURCES, _ran, COMPILED)

    def _standalone(relative):
        """A standard-library-only module of the copy, from the checked sources."""
        return _host_env.standalone(f"{CORE}_{os.path.basename(relative)[:-3]}", _sources[relative],
                                    os.path.join(_archive, relative))

    # ... and end it cleanly at exit even if this instantiation fails below (wcr/stack_defects.py)
    _standalone("stack_defects.py").end_interpreter_before_extensions(_resources, "WallClimbingRobot")
    _notes = _host_env.require("WallClimbingRobot", _resources, f"{CORE}/solver/_radau_aot",
                               {f"{CORE}/{relative}" for relative in _sources})
    # The copy is imported through its code_cache module (it decides where the package is
    # imported from), so that compiled code is cached across runs (see there).
    _code_cache = _standalone("fmi/code_cache.py")
    _code_cache.HOST_ENV = _host_env
    _robot = _code_cache.import_core(CORE, _resources, "fmi.robot_slave", COMPILED, _sources, _archive)


class WallClimbingRobot(_robot.RobotSlave):
    author = "wcr developers"
    license = "MIT"

    def __init__(self, **kwargs):
        from pythonfmu.enums import Fmi2Status
        super().__init__(**kwargs)
        for note in globals().get("_notes", ()):        # about optional packages (host_env.py)
            self.log(note, Fmi2Status.warning)
