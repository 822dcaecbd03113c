"""pythonfmu3 slave script of WaypointGuide-fmi3.fmu (FMI 3.0): glue only, the behaviour
lives in wcr/fmi/fmi3_guide.py."""
import importlib
import importlib.util
import os
import sys

# wcr.fmi.build rewrites this to the private name of the wcr copy packed into the FMU's resources.
CORE = "wcr"
# ... and this to the SHA-256 of the model compiled ahead of time that the FMU carries.
COMPILED = {}



def _load_by_path(name, folder="fmi"):
    """A standard-library-only module of the FMU's copy of wcr, loaded from its file."""
    spec = importlib.util.spec_from_file_location(f"{CORE}_{name}", os.path.join(_resources, CORE, folder, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


try:
    if CORE in sys.modules:
        _guide = importlib.import_module(CORE + ".fmi.fmi3_guide")
    else:
        _resources = os.path.dirname(os.path.abspath(__file__))
        # In a host that is not Python: the packages of the interpreter that built the FMU (its
        # home and libpython come from the binary: wcr.fmi.build.make_self_loading); a missing
        # package fails the instantiation with its name (host_env.py).
        _host_env = _load_by_path("host_env")
        _host_env.adopt_building_python(_resources)
        # ... end that interpreter cleanly at exit, also if this instantiation fails below
        # (wcr/stack_defects.py, P15; registered again after the imports)
        _defects = _load_by_path("stack_defects", "")
        _defects.fmi3_end_interpreter_before_extensions(_resources, "WaypointGuide")
        _guide = _load_by_path("code_cache").import_core(CORE, _resources, "fmi.fmi3_guide", COMPILED)
        _guide.stack_defects.fmi3_end_interpreter_before_extensions(_resources, "WaypointGuide")
    _Guide = _guide.Guide3Slave
except BaseException as _exc:   # noqa: B036 - pythonfmu3 0.3.4 segfaults on a failing import
    _failure = f"WaypointGuide cannot start: {type(_exc).__name__}: {_exc}"   # (stack_defects P16)

    class _Guide:
        def __init__(self, **kwargs):
            raise RuntimeError(_failure)          # the instantiation fails with this message

from pythonfmu3 import Fmi3SlaveBase  # noqa: E402  (after libpython's symbols are made global)


# Fmi3SlaveBase is named among the bases because pythonfmu3 finds the class by that text
# (wcr/stack_defects.py, pythonfmu3_class_by_text).
class WaypointGuide(_Guide, Fmi3SlaveBase):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author = "wcr developers"
        self.license = "MIT"
