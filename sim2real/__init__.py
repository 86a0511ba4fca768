"""Sim-to-real gap diagnosis: record runs, find where the model is wrong, which effect, how far."""

from simgap.sim2real.dataset import Dataset as Dataset
from simgap.sim2real.dataset import load as load
from simgap.sim2real.dataset import save as save
from simgap.sim2real.diagnose import diagnose as diagnose
from simgap.sim2real.recorder import ExcitingController as ExcitingController
from simgap.sim2real.recorder import record as record
from simgap.sim2real.wrappers import RecordTrajectory as RecordTrajectory

__all__ = [
    "Dataset", "ExcitingController", "RecordTrajectory", "diagnose", "load", "record", "save",
]
