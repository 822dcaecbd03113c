"""pythonfmu3 slave script of WaypointGuide-fmi3.fmu (FMI 3.0): glue only, the behaviour
lives in wcr/fmi/fmi3_guide.py, the loading in wcr/fmi/host_env.py (start_fmi3)."""
import importlib
import importlib.util
import os
import sys

# wcr.fmi.build rewrites this to the private name of the wcr copy packed into the FMU's resources.
CORE = "wcr"
# ... and this to the SHA-256 of the model compiled ahead of time that the FMU carries.
COMPILED = {}

try:
    if CORE in sys.modules:
        _guide = importlib.import_module(CORE + ".fmi.fmi3_guide")
    else:
        _resources = os.path.dirname(os.path.abspath(__file__))
        # host_env.py uses the standard library only: loaded from its file, before the package
        _spec = importlib.util.spec_from_file_location(f"{CORE}_host_env", os.path.join(_resources, CORE, "fmi", "host_env.py"))
        _host_env = importlib.util.module_from_spec(_spec)
        _spec.loader.exec_module(_host_env)
        _guide = _host_env.start_fmi3(CORE, _resources, "WaypointGuide", "fmi.fmi3_guide", COMPILED)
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
