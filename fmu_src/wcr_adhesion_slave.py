"""pythonfmu slave script of AdhesionController.fmu: glue only, the behaviour lives in wcr."""
import importlib

CORE = "wcr"

_slaves = importlib.import_module(CORE + ".fmi.controller_slaves")


class AdhesionController(_slaves.AdhesionSlave):
    author = "wcr developers"
    license = "MIT"
