"""Staubli TX40 (FIGAROH example): nominal rigid-body model from its URDF."""

from simgap.models.tx40.params import Tx40Params as Tx40Params
from simgap.models.tx40.robot import JOINT_NAMES as JOINT_NAMES
from simgap.models.tx40.robot import make_tx40 as make_tx40
from simgap.models.tx40.robot import tx40_chain as tx40_chain

__all__ = ["JOINT_NAMES", "Tx40Params", "make_tx40", "tx40_chain"]
