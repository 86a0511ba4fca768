from simgap.models.panda.params import PandaParams as PandaParams
from simgap.models.panda.robot import JOINT_NAMES as JOINT_NAMES
from simgap.models.panda.robot import make_panda as make_panda
from simgap.models.panda.robot import panda_chain as panda_chain

__all__ = ["JOINT_NAMES", "PandaParams", "make_panda", "panda_chain"]
