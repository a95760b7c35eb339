"""Workload model: condition and trial events → demand → ROI recruitment with a capacity.

The paper's fNIRS result (V-C, VI-B) is an inverted U: prefrontal HbO rises
with task demand until working memory is overwhelmed, and then falls — its
"cognitive disengagement" (egocentric at 0.5 s delay), up to a delay (1.0 s)
at which every modality is past the point of collapse and the modality
differences wash out. The same shape is reported for graded n-back load
(Fairclough et al. 2018, Neurophotonics 5:035001; Durantin et al. 2014).
This module states that shape as a model; its constants are in
:class:`~sim.physio.config.WorkloadConfig`.

Demand of one trial (dimensionless; 1 = the undelayed task)::

    demand = base
           + latency_load · D²                 # move-and-wait compensation (Ferrell 1965),
                                               # shared by every modality, accelerating with D
           + spatial_load[modality] · D        # spatial inference under delay; the
                                               # exocentric view offloads most of it
           + g_c · corrections / min + g_n · near misses / min
           + g_x · collision rate (%)          # what happened in the trial (its log)
           + ε,  ε ~ N(0, trial_demand_sd)

Recruitment of ROI ``k`` by participant ``p`` with capacity ``C_p``::

    s = 1 / (1 + exp((demand − C_p) / width))           # engaged share
    recruitment = demand · s + floor · (1 − s)          # collapses to ``floor`` past C_p
    ΔHbO plateau (µM) = hbo_per_unit · roi_gain[k] · g_pk · recruitment

with ``C_p ~ N(capacity_mean, capacity_sd)`` and ``g_pk`` log-normal around 1
(``roi_gain_sd``), drawn once per participant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ROIS, WorkloadConfig


@dataclass(frozen=True)
class ParticipantWorkload:
    """Per-participant random effects of the workload model.

    Attributes
    ----------
    capacity : float
        Demand above which recruitment collapses (``C_p``).
    roi_gain : dict of str to float
        ``roi_gain[k] · g_pk`` for each ROI.
    """

    capacity: float
    roi_gain: dict[str, float]


def draw_participant(rng: np.random.Generator, config: WorkloadConfig) -> ParticipantWorkload:
    """Draw a participant's capacity and ROI gains."""
    capacity = float(max(0.1, rng.normal(config.capacity_mean, config.capacity_sd)))
    gains = {}
    for roi in ROIS:
        g = float(np.exp(rng.normal(0.0, config.roi_gain_sd) - config.roi_gain_sd**2 / 2))
        gains[roi] = config.roi_gain.get(roi, 0.0) * g
    return ParticipantWorkload(capacity=capacity, roi_gain=gains)


def demand(
    modality: str,
    delay_s: float,
    *,
    duration_s: float,
    n_corrections: int,
    n_near_misses: int,
    collision_rate_pct: float,
    config: WorkloadConfig,
    noise: float = 0.0,
) -> float:
    """Demand of one trial (see the module docstring); ``noise`` is the drawn ε."""
    if modality not in config.spatial_load_per_s:
        raise ValueError(f"no spatial load configured for modality {modality!r}")
    minutes = max(duration_s, 1e-9) / 60.0
    return float(
        config.base_demand
        + config.latency_load_per_s2 * delay_s**2
        + config.spatial_load_per_s[modality] * delay_s
        + config.corrections_per_min_gain * n_corrections / minutes
        + config.near_misses_per_min_gain * n_near_misses / minutes
        + config.collision_pct_gain * collision_rate_pct
        + noise
    )


def recruitment(demand_value: float | np.ndarray, capacity: float, config: WorkloadConfig):
    """Recruitment with collapse past capacity: ``demand·s + floor·(1 − s)``.

    Parameters
    ----------
    demand_value : float or ndarray
        Demand(s).
    capacity : float
        The participant's capacity ``C_p``.

    Returns
    -------
    recruitment : float or ndarray
        Same shape as ``demand_value``.
    engaged : float or ndarray
        The engaged share ``s`` in (0, 1).
    """
    d = np.asarray(demand_value, float)
    s = 1.0 / (1.0 + np.exp((d - capacity) / config.collapse_width))
    r = d * s + config.collapse_floor * (1.0 - s)
    if np.ndim(demand_value) == 0:
        return float(r), float(s)
    return r, s
