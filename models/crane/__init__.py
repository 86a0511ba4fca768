from simgap.models.crane.params import CraneParams as CraneParams
from simgap.models.crane.robot import CONTROLLED as CONTROLLED
from simgap.models.crane.robot import CraneRobot as CraneRobot
from simgap.models.crane.robot import crane_chain as crane_chain
from simgap.models.crane.robot import make_crane as make_crane

__all__ = ["CONTROLLED", "CraneParams", "CraneRobot", "crane_chain", "make_crane"]
