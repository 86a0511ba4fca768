from simgap.models.chain import Chain as Chain
from simgap.models.chain import Frame as Frame
from simgap.models.chain import Joint as Joint
from simgap.models.chain import Move as Move
from simgap.models.lagrange import AnalyticModel as AnalyticModel
from simgap.models.registry import load_robot as load_robot
from simgap.models.registry import robot_names as robot_names
from simgap.models.robot import Robot as Robot

__all__ = ["AnalyticModel", "Chain", "Frame", "Joint", "Move", "Robot", "load_robot", "robot_names"]
