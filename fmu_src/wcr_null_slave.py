"""A do-nothing FMU with the robot's variable table: it only advances time. The benchmarks use it
to measure the cost of the FMU interface (pythonfmu + the table-driven adapter) alone."""
import importlib

CORE = "wcr"

_slave = importlib.import_module(CORE + ".fmi.slave")
_variables = importlib.import_module(CORE + ".fmi.variables")


class WallClimbingRobotNull(_slave.TableSlave):
    variables = _variables.ROBOT_VARIABLES
    description = "Interface-only twin of WallClimbingRobot (outputs stay at zero): a benchmark baseline"

    def step(self, t, h):
        self.time = t + h
