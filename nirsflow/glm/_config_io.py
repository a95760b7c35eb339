"""Read the GLM settings from a TOML file (either layout)."""

from __future__ import annotations

import os

from ..config import AnalysisConfig, load_analysis_config


def load_glm_config(path: str | os.PathLike) -> AnalysisConfig:
    """An :class:`AnalysisConfig` from a TOML file.

    Two layouts are accepted: a whole analysis config (``[glm]``,
    ``[preprocess.filter]``, ...) or a file of :class:`GLMConfig` keys only
    (``method = "ols"`` at the top level), which leaves the other sections at
    their defaults. Unknown keys are errors (:class:`UserError`).
    """
    return load_analysis_config(path, section="glm")
