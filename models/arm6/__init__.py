from simgap.models.arm6.params import Arm6Params as Arm6Params
from simgap.models.arm6.robot import JOINT_NAMES as JOINT_NAMES
from simgap.models.arm6.robot import arm6_chain as arm6_chain
from simgap.models.arm6.robot import make_arm6 as make_arm6

__all__ = ["Arm6Params", "JOINT_NAMES", "arm6_chain", "make_arm6"]
