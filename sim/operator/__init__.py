"""Synthetic operators: one perception model per modality, human-like control.

No human data exists here, so participants are synthetic (DESIGN.md,
"Synthetic participants"). They see telemetry through the delay line, their
commands reach the vehicle through the delay line, and what they perceive
depends on the modality (:mod:`sim.operator.perception`). Participants differ
by seeded random effects (:class:`OperatorTraits`). Completion time,
collisions and path error are measured from the closed loop, never drawn.
"""

from .centerline import Centerline, Projection
from .config import OperatorConfig, PerceptionConfig, PopulationConfig
from .control import FirstOrderLag, MoveAndWait, crossover_frequency, risk_limited_speed
from .noise import OUProcess
from .perception import (
    MARGIN_AXES,
    Look,
    MapFrame,
    MapRenderView,
    OnboardCameraView,
    Telemetry,
    View,
    clearance_from_intensity,
    margins_from_hits,
    quat_to_matrix,
    view_rays,
    visibility_range_m,
    yaw_of,
)
from .stick import StickMap, learn_stick_map
from .synthetic import HapticLaw, Modality, Raycaster, SyntheticOperator
from .traits import OperatorTraits

__all__ = [
    "MARGIN_AXES",
    "Centerline",
    "FirstOrderLag",
    "HapticLaw",
    "Look",
    "MapFrame",
    "MapRenderView",
    "Modality",
    "MoveAndWait",
    "OUProcess",
    "OnboardCameraView",
    "OperatorConfig",
    "OperatorTraits",
    "PerceptionConfig",
    "PopulationConfig",
    "Projection",
    "Raycaster",
    "StickMap",
    "SyntheticOperator",
    "Telemetry",
    "View",
    "clearance_from_intensity",
    "crossover_frequency",
    "learn_stick_map",
    "margins_from_hits",
    "quat_to_matrix",
    "risk_limited_speed",
    "view_rays",
    "visibility_range_m",
    "yaw_of",
]
