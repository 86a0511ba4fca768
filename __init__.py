"""simgap: robot control benchmark and sim-to-real gap diagnosis.

``import simgap`` registers the Gymnasium environments (``simgap/<Name>-v<k>``).
"""

from simgap.models import load_robot as load_robot

__version__ = "0.1.0"
__all__ = ["load_robot", "__version__"]
