"""Parameters of the synthetic participants (``[physio]`` in a study TOML).

Every default lives here, in one place; ``docs/simulator-physio.md`` explains
each and where its value comes from (``REFERENCES.md``, "Synthetic fNIRS").
Concentrations are in micromolar (µM), times in seconds, frequencies in Hz.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from nirsflow.config import StrictModel
from nirsflow.vocabulary import MODALITIES

ROIS = ("APFC", "LDLPFC", "RDLPFC")


class MontageConfig(StrictModel):
    """The optode grid over the prefrontal cortex (paper IV-C: NIRx, 16 × 15)."""

    sfreq_hz: float = Field(10.0, gt=0.0)
    wavelengths_nm: tuple[float, float] = (760.0, 850.0)
    long_spacing_mm: float = Field(30.0, gt=10.0, le=50.0)
    short_distance_mm: float = Field(8.0, gt=1.0, le=15.0)


class DemandConfig(StrictModel):
    """How the demand channels are read from a trial (``sim.physio.demands``).

    Reference levels make each channel dimensionless (1 = the reference);
    ``docs/parameter-register.md`` gives each value's source or marks it
    calibrated.
    """

    steer_rate_ref_per_s: float = Field(1.5, gt=0.0)  # steering index rate v/W = 1.5 /s → 1
    min_width_m: float = Field(0.1, gt=0.0)  # narrowest corridor counted (contact)
    far_m: float = Field(3.0, gt=0.0)  # clearances beyond it count as open water
    near_m: float = Field(1.0, gt=0.0)  # a sector margin within it is "near"
    onboard_hfov_deg: float = Field(80.0, gt=0.0, le=360.0)  # the onboard camera (paper III)
    onboard_vfov_deg: float = Field(60.0, gt=0.0, le=180.0)  # its vertical field (80° × 60°)
    davs_hidden_angle_deg: float = Field(150.0, gt=90.0, le=180.0)
    hidden_margin_weight: float = Field(0.5, ge=0.0)
    rotation_weight: float = Field(0.5, ge=0.0)  # a 180° view-vehicle yaw costs this much
    wm_ref_m: float = Field(0.5, gt=0.0)  # unseen travel per loop latency of 0.5 m = 1
    command_deadband: float = Field(0.05, ge=0.0)
    decision_tau_s: float = Field(2.0, gt=0.0)
    decision_ref_per_s: float = Field(1.0, gt=0.0)
    cue_threshold: float = Field(0.1, ge=0.0)
    cue_ref_per_s: float = Field(0.5, gt=0.0)
    tactile_intensity_weight: float = Field(0.5, ge=0.0)
    closing_smooth_s: float = Field(0.5, gt=0.0)
    pressure_width_s: float = Field(0.25, gt=0.0)
    reaction_time_s: float = Field(0.3, gt=0.0)  # when the log holds no traits
    stall_speed_m_s: float = Field(0.05, ge=0.0)
    # trials without a log (event counts only)
    nominal_speed_m_s: float = Field(0.5, gt=0.0)
    nominal_width_m: float = Field(1.0, gt=0.0)
    near_miss_pressure: float = Field(0.1, ge=0.0)  # time pressure per near miss / min


def _resource_weight() -> dict[str, float]:
    return {"visual_spatial": 0.4, "spatial_wm": 0.4, "decision": 0.3, "tactile": 0.2,
            "time_pressure": 0.4}


def _conflict() -> dict[str, float]:
    # Wickens (2002) conflict matrix, coarse: pairs sharing the spatial code or the
    # perceptual-cognitive stage conflict most; a tactile and a visual channel least
    return {
        "visual_spatial|spatial_wm": 0.8, "visual_spatial|decision": 0.4,
        "visual_spatial|tactile": 0.2, "visual_spatial|time_pressure": 0.4,
        "spatial_wm|decision": 0.6, "spatial_wm|tactile": 0.2, "spatial_wm|time_pressure": 0.4,
        "decision|tactile": 0.2, "decision|time_pressure": 0.5, "tactile|time_pressure": 0.2,
    }


def _roi_resources() -> dict[str, dict[str, float]]:
    return {
        "APFC": {"visual_spatial": 0.8, "spatial_wm": 1.0, "decision": 1.3, "tactile": 0.8,
                 "time_pressure": 1.2},
        "LDLPFC": {"visual_spatial": 0.7, "spatial_wm": 1.0, "decision": 1.2, "tactile": 0.6,
                   "time_pressure": 0.8},
        "RDLPFC": {"visual_spatial": 1.3, "spatial_wm": 1.3, "decision": 0.8, "tactile": 0.8,
                   "time_pressure": 1.0},
    }


class WorkloadConfig(StrictModel):
    """Demand channels → multiple-resource demand → engagement → ROI recruitment.

    ``D(t) = base + Σ_k w_k X_k(t) + Σ_{j<k} c_jk X_j(t) X_k(t)`` (Wickens 2002,
    demand plus conflict), per ROI with the ROI's resource weights;
    engagement ``s(t) = E(t) · σ((C_p − D(t))/width)`` (motivational
    intensity: effort follows demand while success is possible and worth it,
    Brehm & Self 1989; ``E`` judged from the trial's own progress, stalls and
    collisions); recruitment ``D·s + floor·(1 − s)`` (see ``sim.physio.workload``).
    ``spatial_load_per_s`` and ``latency_load_per_s2`` are NOT part of the
    model (0 by default): they inject a known condition effect for
    validation studies only.
    """

    demands: DemandConfig = DemandConfig()
    base_demand: float = Field(1.0, ge=0.0)
    resource_weight: dict[str, float] = Field(default_factory=_resource_weight)
    conflict: dict[str, float] = Field(default_factory=_conflict)
    conflict_scale: float = Field(0.3, ge=0.0)  # conflict term = scale · Σ c_rq X_r X_q
    roi_resources: dict[str, dict[str, float]] = Field(default_factory=_roi_resources)
    roi_resource_sd: float = Field(0.2, ge=0.0)  # per-person log-SD of each ROI × resource weight
    trial_demand_sd: float = Field(0.08, ge=0.0)  # trial-to-trial log-SD of demand
    success_window_s: float = Field(20.0, gt=0.0)
    success_progress_ref_m_s: float = Field(0.3, gt=0.0)
    success_threshold: float = Field(0.25)
    success_width: float = Field(0.1, gt=0.0)
    stall_weight: float = Field(1.0, ge=0.0)
    collision_weight: float = Field(3.0, ge=0.0)
    capacity_mean: float = Field(1.7, gt=0.0)
    capacity_sd: float = Field(0.2, ge=0.0)
    collapse_width: float = Field(0.08, gt=0.0)
    collapse_floor: float = Field(0.6, ge=0.0)
    roi_gain: dict[str, float] = {"APFC": 1.0, "LDLPFC": 0.5, "RDLPFC": 0.9}
    roi_gain_sd: float = Field(0.15, ge=0.0)
    hbo_per_unit_uM: float = Field(0.3, ge=0.0)
    hbr_ratio: float = Field(-0.3, le=0.0)
    channel_gain_sd: float = Field(0.15, ge=0.0)
    outside_roi_gain: float = Field(0.2, ge=0.0)
    short_channel_brain_fraction: float = Field(0.05, ge=0.0, le=1.0)
    # validation only: injected condition effects (0 = none; the study model has none)
    spatial_load_per_s: dict[str, float] = {m: 0.0 for m in MODALITIES}
    latency_load_per_s2: float = Field(0.0, ge=0.0)

    @model_validator(mode="after")
    def _known_resources(self) -> WorkloadConfig:
        from .demands import RESOURCES

        bad = set(self.resource_weight) - set(RESOURCES)
        for w in self.roi_resources.values():
            bad |= set(w) - set(RESOURCES)
        for pair in self.conflict:
            bad |= set(pair.split("|")) - set(RESOURCES)
        if bad:
            raise ValueError(f"unknown resource(s) {sorted(bad)}; use {', '.join(RESOURCES)}")
        return self


_TLX = ("mental", "physical", "temporal", "performance", "effort", "frustration")


class TlxConfig(StrictModel):
    """Synthetic NASA-TLX ratings (``sim.physio.tlx``): person anchors and gains per subscale.

    ``rating = anchor_p + gain_p · (quantity − reference) + noise``, rounded to
    the scale's steps of 5 and clipped to 0–100; anchors ~ N(anchor, anchor_sd),
    gains log-normal around ``gain`` (log-SD ``gain_sd``), per person.
    """

    anchor: dict[str, float] = {"mental": 50.0, "physical": 30.0, "temporal": 40.0,
                                "performance": 30.0, "effort": 50.0, "frustration": 30.0}
    reference: dict[str, float] = {"mental": 1.6, "physical": 0.5, "temporal": 0.3,
                                   "performance": 0.1, "effort": 0.8, "frustration": 0.2}
    gain: dict[str, float] = {"mental": 40.0, "physical": 60.0, "temporal": 40.0,
                              "performance": 40.0, "effort": 30.0, "frustration": 50.0}
    anchor_sd: float = Field(10.0, ge=0.0)
    gain_sd: float = Field(0.3, ge=0.0)
    noise_sd: float = Field(7.0, ge=0.0)

    @model_validator(mode="after")
    def _every_subscale(self) -> TlxConfig:
        for name in ("anchor", "reference", "gain"):
            missing = set(_TLX) - set(getattr(self, name))
            if missing:
                raise ValueError(f"tlx.{name} lacks {sorted(missing)}")
        return self


class NoiseConfig(StrictModel):
    """Physiological and instrumental noise (Scarpa et al. 2013; NIRS toolbox ``simPhysioNoise``).

    Amplitudes are sinusoid amplitudes of HbO in a long channel, in µM;
    ``*_hbr_ratio`` scales the HbR counterpart of each component.
    """

    cardiac_hz: float = Field(1.1, gt=0.0)
    cardiac_hz_sd: float = Field(0.1, ge=0.0)
    cardiac_uM: float = Field(0.4, ge=0.0)
    cardiac_hbr_ratio: float = 0.1
    respiration_hz: float = Field(0.25, gt=0.0)
    respiration_hz_sd: float = Field(0.025, ge=0.0)
    respiration_uM: float = Field(0.2, ge=0.0)
    mayer_hz: float = Field(0.1, gt=0.0)
    mayer_hz_sd: float = Field(0.01, ge=0.0)
    mayer_uM: float = Field(0.4, ge=0.0)
    systemic_hbr_ratio: float = -0.3
    frequency_wander_sd: float = Field(0.03, ge=0.0)
    drift_hz: tuple[float, ...] = (0.002, 0.01)
    drift_uM: tuple[float, ...] = (0.7, 0.1)  # one amplitude per drift_hz (see docs)
    drift_uM_sd: float = Field(0.1, ge=0.0)  # relative SD of each channel's drift amplitude
    drift_shared: float = Field(0.7, ge=0.0, le=1.0)  # share of drift variance common to all
    white_uM: float = Field(0.4, ge=0.0)
    white_uM_sd: float = Field(0.18, ge=0.0)
    od_white_sd: float = Field(0.002, ge=0.0)
    superficial_share_long: tuple[float, float] = (0.5, 0.9)
    regional_sd_ratio: float = Field(0.5, ge=0.0)
    cerebral_mayer_share: float = Field(0.25, ge=0.0)
    task_superficial_uM: float = Field(0.05, ge=0.0)  # task-locked scalp HbO per unit demand

    @model_validator(mode="after")
    def _one_amplitude_per_drift(self) -> NoiseConfig:
        if len(self.drift_uM) != len(self.drift_hz):
            raise ValueError("drift_uM needs one amplitude per drift_hz")
        return self


class ArtifactConfig(StrictModel):
    """Motion artifacts on optical density (NIRS toolbox ``simMotionArtifact``, scaled down)."""

    spikes_per_min: float = Field(0.3, ge=0.0)
    shifts_per_min: float = Field(0.05, ge=0.0)
    spike_width_s: tuple[float, float] = (0.1, 2.0)
    amplitude_sd: float = Field(5.0, ge=0.0)


class CouplingConfig(StrictModel):
    """Poorly coupled channels: noise floor, no cardiac, incoherent wavelengths (SCI ≪ 0.5)."""

    bad_fraction: float = Field(0.08, ge=0.0, le=1.0)
    noise_floor: float = Field(1e-4, gt=0.0)
    bad_od_sd: float = Field(0.05, gt=0.0)
    intensity_long: float = Field(0.02, gt=0.0)
    intensity_short: float = Field(0.5, gt=0.0)
    intensity_log_sd: float = Field(0.5, ge=0.0)
    ppf: float = Field(6.0, gt=0.0)


class PhysioConfig(StrictModel):
    """Everything a synthetic participant's fNIRS recording depends on."""

    montage: MontageConfig = MontageConfig()
    workload: WorkloadConfig = WorkloadConfig()
    noise: NoiseConfig = NoiseConfig()
    artifacts: ArtifactConfig = ArtifactConfig()
    coupling: CouplingConfig = CouplingConfig()
    tlx: TlxConfig = TlxConfig()
