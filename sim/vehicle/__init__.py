"""The simulated BlueROV2 Heavy (paper III-A): MJCF, Fossen hydrodynamics, thrusters.

See ``docs/simulator-world.md``.
"""

from .config import VehicleConfig
from .hydrodynamics import Hydrodynamics
from .vehicle import Vehicle, VehicleState, model_xml

__all__ = ["Hydrodynamics", "Vehicle", "VehicleConfig", "VehicleState", "model_xml"]
