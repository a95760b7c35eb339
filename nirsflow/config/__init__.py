"""Configuration: pydantic models with every default in one place, loaded from TOML.

Each section lives in a module of its own; :class:`AnalysisConfig` composes
them and is what ``analyse-study --config`` and ``nirsflow preprocess
--config`` read.
"""

from __future__ import annotations

from ._base import StrictModel, config_hash, load_toml, validate_config
from .behaviour import BehaviourConfig
from .glm import GLMConfig, ROIConfig
from .preprocess import FilterConfig, MbllConfig, MotionConfig, PreprocessConfig, QualityConfig
from .stats import StatsConfig


class AnalysisConfig(StrictModel):
    """The whole analysis configuration."""

    preprocess: PreprocessConfig = PreprocessConfig()
    behaviour: BehaviourConfig = BehaviourConfig()
    glm: GLMConfig = GLMConfig()
    roi: ROIConfig = ROIConfig()
    stats: StatsConfig = StatsConfig()


__all__ = [
    "AnalysisConfig",
    "BehaviourConfig",
    "FilterConfig",
    "GLMConfig",
    "MbllConfig",
    "MotionConfig",
    "PreprocessConfig",
    "QualityConfig",
    "ROIConfig",
    "StatsConfig",
    "StrictModel",
    "config_hash",
    "load_toml",
    "validate_config",
]
