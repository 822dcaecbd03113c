"""pythonfmu slave script of WaypointGuide.fmu: glue only, the behaviour lives in wcr."""
import importlib
import os
import sys

CORE = "wcr"

if CORE not in sys.modules:
    # In a host that is not Python: bring up the interpreter that built the FMU (host_env.py).
    importlib.import_module(CORE + ".fmi.host_env").adopt_building_python(os.path.dirname(os.path.abspath(__file__)))
_slaves = importlib.import_module(CORE + ".fmi.controller_slaves")


class WaypointGuide(_slaves.GuideSlave):
    author = "wcr developers"
    license = "MIT"
