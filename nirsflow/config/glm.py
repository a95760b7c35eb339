"""GLM and ROI parameters (paper IV-D, V-C). Owned by the GLM work (issue 3)."""

from __future__ import annotations

from ._base import StrictModel


class GLMConfig(StrictModel):
    """First-level GLM: design matrix and solver."""


class ROIConfig(StrictModel):
    """ROI averaging of channel betas."""
