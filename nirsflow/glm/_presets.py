"""The preprocessing that goes with a GLM preset (paper vs Barker et al. 2013).

``"paper"`` keeps the preprocessing's band-pass (0.04-0.15 Hz, paper IV-C)
before the GLM; ``"barker2013"`` (``bandpass_before_glm = false``) turns the
FIR filter off, as the AR-IRLS authors advise: a low-pass leaves the residual
spectrum without its high frequencies and the AR fit unstable, and the slow
drifts go into the design (Legendre terms) instead.
"""

from __future__ import annotations

from ..config import GLMConfig, PreprocessConfig


def preprocess_config_for(glm: GLMConfig, base: PreprocessConfig | None = None) -> PreprocessConfig:
    """``base`` (default ``PreprocessConfig()``) with the filter set as ``glm`` asks."""
    base = PreprocessConfig() if base is None else base
    if glm.bandpass_before_glm:
        return base
    return base.model_copy(update={"filter": base.filter.model_copy(update={"enabled": False})})
