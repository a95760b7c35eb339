"""Configuration: pydantic models with every default in one place, loaded from TOML.

Each section lives in a module of its own; :class:`AnalysisConfig` composes
them and is what ``analyse-study --config`` and ``nirsflow preprocess
--config`` read.
"""

from __future__ import annotations

import os

from ._base import StrictModel, config_hash, load_toml, read_toml, validate_config
from .behaviour import BehaviourConfig
from .design import DesignConfig, Factor
from .glm import GLMConfig, ROIConfig
from .preprocess import FilterConfig, MbllConfig, MotionConfig, PreprocessConfig, QualityConfig
from .stats import StatsConfig


class AnalysisConfig(StrictModel):
    """The whole analysis configuration."""

    design: DesignConfig = DesignConfig()
    preprocess: PreprocessConfig = PreprocessConfig()
    behaviour: BehaviourConfig = BehaviourConfig()
    glm: GLMConfig = GLMConfig()
    roi: ROIConfig = ROIConfig()
    stats: StatsConfig = StatsConfig()


def load_analysis_config(path: str | os.PathLike, *, section: str) -> AnalysisConfig:
    """An :class:`AnalysisConfig` from a TOML file in either of two layouts.

    The file is either a whole analysis config (``[preprocess.filter]``,
    ``[glm]``, ...) or holds the keys of one ``section`` only (e.g. ``[filter]``
    for ``section="preprocess"``, ``method = "ols"`` for ``section="glm"``),
    which leaves the other sections at their defaults. Unknown keys are errors.
    """
    data = read_toml(path)
    if data and not set(AnalysisConfig.model_fields).intersection(data):
        # section-only layout: validate against the section's model so that
        # errors name the keys as the user wrote them
        model = AnalysisConfig.model_fields[section].annotation
        return AnalysisConfig(**{section: validate_config(model, data, source=path)})
    return validate_config(AnalysisConfig, data, source=path)


__all__ = [
    "AnalysisConfig",
    "BehaviourConfig",
    "DesignConfig",
    "Factor",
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
    "load_analysis_config",
    "load_toml",
    "read_toml",
    "validate_config",
]
