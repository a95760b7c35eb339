"""Behavioural-measure parameters (paper IV-B). Owned by the analyse-study work (issue 4)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ._base import StrictModel


class BehaviourConfig(StrictModel):
    """How trial logs become behavioural measures.

    Attributes
    ----------
    rmse_reference : {"route", "consensus"}, default="route"
        Reference polyline of the trajectory RMSE: the route centerline in each
        log's metadata (the paper's "optimal safe centerline"), or the consensus
        centerline, the point-wise median of all trials' arc-length-resampled
        paths on the same route (:func:`nirsflow.behaviour.consensus_centerline`).
    consensus_points : int, default=200
        Points of the consensus centerline.
    """

    rmse_reference: Literal["route", "consensus"] = "route"
    consensus_points: int = Field(200, ge=2)
