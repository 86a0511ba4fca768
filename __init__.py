"""simgap: robot control benchmark and sim-to-real gap diagnosis.

``import simgap`` registers the Gymnasium environments (``simgap/<Name>-v<k>``).
"""

from simgap.envs import rendering as _rendering  # noqa: F401  (picks MUJOCO_GL before mujoco loads)
from simgap.envs.registration import register_envs as _register_envs
from simgap.models import load_robot as load_robot

_register_envs()

__version__ = "0.1.0"
__all__ = ["load_robot", "__version__"]
