"""pythonfmu slave script of WallClimbingRobot.fmu: glue only, the behaviour lives in wcr."""
import importlib

# build_fmu.py rewrites this to the private name of the wcr copy packed into the FMU's resources,
# so that the FMU never picks up (or clashes with) another wcr loaded in the same process.
CORE = "wcr"

_robot = importlib.import_module(CORE + ".robot_slave")


class WallClimbingRobot(_robot.RobotSlave):
    author = "wcr developers"
    license = "MIT"
