"""pythonfmu slave script of WaypointGuide.fmu: glue only, the behaviour lives in wcr."""
import importlib

CORE = "wcr"

_slaves = importlib.import_module(CORE + ".fmi.controller_slaves")


class WaypointGuide(_slaves.GuideSlave):
    author = "wcr developers"
    license = "MIT"
