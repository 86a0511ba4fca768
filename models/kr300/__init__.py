"""KUKA KR300 Quantec ultra (Weigand et al. 2021): nominal rigid-body model."""

from simgap.models.kr300.params import Kr300Params as Kr300Params
from simgap.models.kr300.robot import JOINT_NAMES as JOINT_NAMES
from simgap.models.kr300.robot import kr300_chain as kr300_chain
from simgap.models.kr300.robot import make_kr300 as make_kr300

__all__ = ["JOINT_NAMES", "Kr300Params", "kr300_chain", "make_kr300"]
