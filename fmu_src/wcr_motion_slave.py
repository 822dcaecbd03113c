"""pythonfmu slave script of MotionController.fmu: glue only, the behaviour lives in wcr."""
import importlib

CORE = "wcr"

_slaves = importlib.import_module(CORE + ".fmi.controller_slaves")


class MotionController(_slaves.MotionSlave):
    author = "wcr developers"
    license = "MIT"
