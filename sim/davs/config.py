"""Configuration of the DAVS viewpoint optimiser (paper III-B): every default in one place.

The paper's values: R = 1.7 m, α = 1.0, β = 0.3, γ = 0.8, δ = 0.5,
r_cyl = 0.3 m, a 60° half-angle cone, 8 depth bins, EMA α_s = 0.3. The paper
does not state the candidate layout, the depth range of the bins, which
cloud is "local", nor the world up axis; the choices below are ours and are
documented in ``docs/davs.md``.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator

from nirsflow.config import StrictModel

__all__ = ["DavsConfig"]


class DavsConfig(StrictModel):
    """Parameters of DAVS, the dynamic adaptive viewpoint system (paper III-B).

    Attributes
    ----------
    radius : float, default=1.7
        Nominal radius R of the viewing sphere around the ROV, m.
    alpha, beta, gamma, delta : float, default=1.0, 0.3, 0.8, 0.5
        Weights of J = α·J_occ − β·J_ent + γ·J_smooth + δ·J_dist.
    cylinder_radius : float, default=0.3
        r_cyl of the sight-line cylinder of J_occ, m.
    cone_half_angle_deg : float, default=60.0
        Half-angle of the field-of-view cone of J_ent, degrees (< 90).
    depth_bins : int, default=8
        N_bins of the depth histogram of J_ent.
    depth_max : float, default=3.4
        Far end of the depth histogram, m: the bins split (0, depth_max] into
        equal widths and points of the cone deeper than this are not seen
        (our choice, 2R: out to the far side of the nominal sphere).
    local_radius : float or None, default=3.4
        The optimiser keeps only points within this distance of the ROV; this
        is the "local cloud" whose size is the "total points" of J_occ and
        which the cone of J_ent sees. ``None`` keeps every point given.
    ema_alpha : float, default=0.3
        α_s of c_final(t) = (1 − α_s)·c_final(t−1) + α_s·c*(t).
    n_directions : int, default=64
        Directions of the candidate layout: a Fibonacci lattice on the unit
        sphere that includes both poles (straight above and below the ROV).
    radius_factors : tuple of float, default=(0.8, 1.0, 1.2)
        Each direction is tried at these multiples of R, so the candidate set
        has ``n_directions * len(radius_factors)`` points and J_dist matters
        (with only 1.0, J_dist is 0 for every candidate).
    world_up : tuple of 3 float, default=(0, 0, 1)
        World up for the look-at orientation (+Z, ROS ENU); normalised.
    occlusion_normalisation : {"cross_section", "share"}, default="cross_section"
        How J_occ counts blocked points. ``"share"`` is the paper's ratio to
        all local points (~0.005 for a wall across the sight line in a
        20k-point cloud, so α = 1 cannot keep the line clear);
        ``"cross_section"`` (ours) divides by the points one surface crossing
        puts in the cylinder, ρ·π·r_cyl², saturating at 1 (docs/davs.md).
    surface_density : float or None, default=None
        ρ, cloud points per m² of surface; None estimates it from the local
        cloud at each step (median k-NN density).
    """

    radius: float = Field(1.7, gt=0.0)
    alpha: float = Field(1.0, ge=0.0)
    beta: float = Field(0.3, ge=0.0)
    gamma: float = Field(0.8, ge=0.0)
    delta: float = Field(0.5, ge=0.0)
    cylinder_radius: float = Field(0.3, gt=0.0)
    cone_half_angle_deg: float = Field(60.0, gt=0.0, lt=90.0)
    depth_bins: int = Field(8, ge=2)
    depth_max: float = Field(3.4, gt=0.0)
    local_radius: float | None = Field(3.4, gt=0.0)
    ema_alpha: float = Field(0.3, gt=0.0, le=1.0)
    n_directions: int = Field(64, ge=2)
    radius_factors: tuple[float, ...] = Field((0.8, 1.0, 1.2), min_length=1)
    world_up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    occlusion_normalisation: Literal["cross_section", "share"] = "cross_section"
    surface_density: float | None = Field(None, gt=0.0)

    @field_validator("radius_factors")
    @classmethod
    def _positive_factors(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(not (f > 0.0 and math.isfinite(f)) for f in v):
            raise ValueError("every radius factor must be a positive finite number")
        return v

    @field_validator("world_up")
    @classmethod
    def _unit_up(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        n = math.sqrt(sum(x * x for x in v))
        if not (n > 0.0 and math.isfinite(n)):
            raise ValueError("world_up must be a non-zero finite vector")
        return (v[0] / n, v[1] / n, v[2] / n)

    @property
    def n_candidates(self) -> int:
        """Number of candidates C of the layout."""
        return self.n_directions * len(self.radius_factors)
