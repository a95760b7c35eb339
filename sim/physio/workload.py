"""Workload model: demands over time → multiple-resource demand → engagement → ROI recruitment.

The demand channels of a trial come from what it logged
(:mod:`sim.physio.demands`: visual-spatial, spatial working memory,
decisions, tactile, time pressure). They are combined here:

1. **Multiple resources** (Wickens 2002, Theor Issues Ergon Sci 3:159,
   "computational model": total interference = demand + conflict)::

       D_k(t) = ε_trial · [ base + Σ_r m_pkr w_r X_r(t) + κ Σ_{r<q} c_rq X_r(t) X_q(t) ]

   with ``w_r`` the resource weights, ``c_rq`` the conflict matrix (scaled by
   ``κ = conflict_scale``), ``m_pkr``
   the weight of resource ``r`` in ROI ``k`` for participant ``p``
   (log-normal around the ROI's mean weight), and ``ε_trial`` a trial-to-trial
   log-normal factor. The participant-level ``D(t)`` is the mean over ROIs.
2. **Engagement** (motivational intensity theory: Brehm & Self 1989, Annu Rev
   Psychol 40:109; Richter, Gendolla & Wright 2016, Adv Motiv Sci 3:149):
   effort follows demand while success is possible and worth it, and is
   withdrawn when the demand exceeds what the person will invest (their
   potential motivation, ``C_p``) or success looks impossible::

       E(t) = σ((progress(t)/v_ref − w_s·stalled(t) − w_c·colliding(t) − e0) / w_e)
       s(t) = E(t) · σ((C_p − D(t)) / width)

   where progress, stall and collision shares are taken over the trailing
   ``success_window_s`` of the trial itself.
3. **Recruitment** of ROI ``k``: ``r_k(t) = D_k(t)·s(t) + floor·(1 − s(t))``;
   its HbO amplitude is ``hbo_per_unit · roi_gain_k · g_pk · r_k(t)``, which
   :mod:`sim.physio.session` convolves with the HRF.

No term depends on the modality: an interface changes the workload only
through what its trials logged. ``spatial_load_per_s`` / ``latency_load_per_s2``
(0 by default) add a known condition effect for validation studies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ROIS, WorkloadConfig
from .demands import RESOURCES, DemandSeries

__all__ = ["ParticipantWorkload", "TrialWorkload", "draw_participant", "recruitment",
           "success_expectancy", "trial_workload"]


@dataclass(frozen=True)
class ParticipantWorkload:
    """Per-participant random effects of the workload model.

    Attributes
    ----------
    capacity : float
        Potential motivation ``C_p``: demand above which effort is withdrawn.
    roi_gain : dict of str to float
        ``roi_gain[k] · g_pk`` for each ROI.
    roi_resources : dict of str to dict of str to float
        ``m_pkr``: weight of each resource in each ROI for this participant.
    """

    capacity: float
    roi_gain: dict[str, float]
    roi_resources: dict[str, dict[str, float]]


@dataclass(frozen=True)
class TrialWorkload:
    """The workload of one trial over time (on its demand grid).

    Attributes
    ----------
    t : ndarray (n,)
    demand : ndarray (n,)
        ``D(t)``, the mean over ROIs.
    roi_demand, roi_recruitment : dict of str to ndarray (n,)
    engaged : ndarray (n,)
        ``s(t)``.
    success : ndarray (n,)
        ``E(t)``.
    """

    t: np.ndarray
    demand: np.ndarray
    roi_demand: dict[str, np.ndarray]
    roi_recruitment: dict[str, np.ndarray]
    engaged: np.ndarray
    success: np.ndarray


def _lognormal(rng: np.random.Generator, sd: float, size=None):
    return np.exp(rng.normal(0.0, sd, size) - sd**2 / 2)


def draw_participant(rng: np.random.Generator, config: WorkloadConfig) -> ParticipantWorkload:
    """Draw a participant's capacity, ROI gains and ROI resource weights."""
    capacity = float(max(0.1, rng.normal(config.capacity_mean, config.capacity_sd)))
    gains = {}
    for roi in ROIS:
        gains[roi] = config.roi_gain.get(roi, 0.0) * float(_lognormal(rng, config.roi_gain_sd))
    res = {}
    for roi in ROIS:
        mean = config.roi_resources.get(roi, {})
        res[roi] = {r: float(mean.get(r, 1.0) * _lognormal(rng, config.roi_resource_sd))
                    for r in RESOURCES}
    return ParticipantWorkload(capacity=capacity, roi_gain=gains, roi_resources=res)


def recruitment(demand_value, capacity: float, config: WorkloadConfig, success=1.0):
    """Recruitment with withdrawal of effort: ``D·s + floor·(1 − s)``, ``s = E·σ((C − D)/w)``.

    Parameters
    ----------
    demand_value : float or ndarray
    capacity : float
        The participant's ``C_p``.
    success : float or ndarray, default=1.0
        Success expectancy ``E`` (1: success is possible).

    Returns
    -------
    recruitment, engaged : float or ndarray
        Same shape as ``demand_value``.
    """
    d = np.asarray(demand_value, float)
    s = np.asarray(success, float) / (1.0 + np.exp((d - capacity) / config.collapse_width))
    r = d * s + config.collapse_floor * (1.0 - s)
    if np.ndim(demand_value) == 0 and np.ndim(success) == 0:
        return float(r), float(s)
    return r, s


def _trailing_mean(x: np.ndarray, n: int) -> np.ndarray:
    c = np.concatenate([[0.0], np.cumsum(x, dtype=float)])
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(0, idx - n)
    return (c[idx] - c[lo]) / (idx - lo)


def success_expectancy(series: DemandSeries, config: WorkloadConfig) -> np.ndarray:
    """``E(t)`` from the trial's progress, stalls and collisions over the trailing window."""
    t = series.t
    if t.size == 0:
        return np.zeros(0)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    n = max(1, int(round(config.success_window_s / dt)))
    prog = series.progress_m
    lag = np.concatenate([np.full(min(n, prog.size), prog[0]), prog[:-n]]) if prog.size > n \
        else np.full(prog.size, prog[0])
    elapsed = np.minimum(np.arange(1, t.size + 1) * dt, n * dt)
    rate = (prog - lag) / elapsed
    # the first window has not shown anything yet: start from the reference rate
    early = np.arange(t.size) < n
    rate = np.where(early, np.maximum(rate, config.success_progress_ref_m_s), rate)
    stall = _trailing_mean(series.stalled.astype(float), n)
    coll = _trailing_mean(series.colliding.astype(float), n)
    z = (rate / config.success_progress_ref_m_s - config.stall_weight * stall
         - config.collision_weight * coll - config.success_threshold) / config.success_width
    return 1.0 / (1.0 + np.exp(-np.clip(z, -50, 50)))


def trial_workload(series: DemandSeries, person: ParticipantWorkload, config: WorkloadConfig,
                   *, trial_factor: float = 1.0, modality: str = "", delay_s: float = 0.0
                   ) -> TrialWorkload:
    """Demand, engagement and recruitment of one trial over time (module docstring).

    ``modality`` and ``delay_s`` enter only through the validation-only injection
    terms ``spatial_load_per_s`` and ``latency_load_per_s2`` (0 by default).
    """
    x = {r: series.channels[r] for r in RESOURCES}
    injected = (config.spatial_load_per_s.get(modality, 0.0) * delay_s
                + config.latency_load_per_s2 * delay_s**2)
    conflict = np.zeros(series.t.size)
    for pair, c in config.conflict.items():
        a, b = pair.split("|")
        conflict += config.conflict_scale * c * x[a] * x[b]
    roi_d = {}
    for roi in ROIS:
        m = person.roi_resources[roi]
        load = sum(m[r] * config.resource_weight.get(r, 0.0) * x[r] for r in RESOURCES)
        roi_d[roi] = trial_factor * (config.base_demand + injected + load + conflict)
    demand = np.mean([roi_d[r] for r in ROIS], axis=0)
    success = success_expectancy(series, config)
    _, engaged = recruitment(demand, person.capacity, config, success)
    roi_r = {roi: roi_d[roi] * engaged + config.collapse_floor * (1.0 - engaged) for roi in ROIS}
    return TrialWorkload(t=series.t, demand=demand, roi_demand=roi_d, roi_recruitment=roi_r,
                         engaged=engaged, success=success)
