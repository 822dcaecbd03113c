"""The floor of the benchmarks: a do-nothing FMU as a user would write it directly on pythonfmu's
Fmi2Slave, with the robot's variables and none of this project's machinery (no TableSlave, no C
guard, no self-loading binary): the cost of a pythonfmu FMU under a master, and nothing else.

benchmarks/run.py fills VARIABLES in from the robot's variable table (wcr/fmi/variables.py) and
builds the FMU with pythonfmu's builder into a temporary folder; it is never shipped.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

#: (name, type, causality, variability, start): written by benchmarks/run.py at the build
VARIABLES = ()

_TYPES = {"Real": Real, "Boolean": Boolean, "Integer": Integer, "String": String}


class WallClimbingRobotPlain(Fmi2Slave):      # renamed by benchmarks/run.py per variable table
    description = "The robot's interface on plain pythonfmu, doing nothing: a benchmark floor"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, kind, causality, variability, start in VARIABLES:
            setattr(self, name, start)
            self.register_variable(_TYPES[kind](name, causality=getattr(Fmi2Causality, causality),
                                                variability=getattr(Fmi2Variability, variability)))

    def do_step(self, current_time, step_size):
        return True
