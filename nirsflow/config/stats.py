"""Group statistics parameters (paper IV-D, V). Owned by the statistics work (issue 4)."""

from __future__ import annotations

from ._base import StrictModel


class StatsConfig(StrictModel):
    """Which tests, alpha, FDR method."""
