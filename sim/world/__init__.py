"""Procedural flooded industrial facility (paper IV-A): geometry, route, queries, exports.

Build one with :func:`build_facility` from a :class:`FacilityConfig` (TOML,
see ``sim/world/presets/``) and a seed. See ``docs/simulator-world.md``.
"""

from .config import EnvelopeConfig, FacilityConfig, SectionConfig, load_facility_config, preset
from .facility import Facility, build_facility
from .primitives import Primitive, box, cylinder
from .route import Route

__all__ = [
    "EnvelopeConfig",
    "Facility",
    "FacilityConfig",
    "Primitive",
    "Route",
    "SectionConfig",
    "box",
    "build_facility",
    "cylinder",
    "load_facility_config",
    "preset",
]
