"""vservo: adaptive visual servoing of robot arms on Pinocchio."""

from vservo.robot import Robot, RobotError, TargetKinematics, available_robots

__all__ = ["Robot", "RobotError", "TargetKinematics", "available_robots"]
__version__ = "0.1.0"
