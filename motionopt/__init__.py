"""motionopt: minimum-effort robot motions with exact second-order dynamics derivatives."""

from .exceptions import MotionoptError
from .robot import Robot, example_robot_names, load_robot

__all__ = sorted(["MotionoptError", "Robot", "example_robot_names", "load_robot"])
__version__ = "0.1.0"
