"""Parameters of the synthetic participants (``[physio]`` in a study TOML).

Every default lives here, in one place; ``docs/simulator-physio.md`` explains
each and where its value comes from (``REFERENCES.md``, "Synthetic fNIRS").
Concentrations are in micromolar (µM), times in seconds, frequencies in Hz.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from nirsflow.config import StrictModel

MODALITIES = ("egocentric", "haptic", "exocentric")
ROIS = ("APFC", "LDLPFC", "RDLPFC")


class MontageConfig(StrictModel):
    """The optode grid over the prefrontal cortex (paper IV-C: NIRx, 16 × 15)."""

    sfreq_hz: float = Field(10.0, gt=0.0)
    wavelengths_nm: tuple[float, float] = (760.0, 850.0)
    long_spacing_mm: float = Field(30.0, gt=10.0, le=50.0)
    short_distance_mm: float = Field(8.0, gt=1.0, le=15.0)


class WorkloadConfig(StrictModel):
    """Demand → ROI recruitment with a capacity (inverted U, "cognitive disengagement").

    ``demand = base + latency_load·D² + spatial_load[modality]·D + events``,
    ``recruitment = demand·s + floor·(1 − s)``, ``s = σ((capacity − demand)/width)``,
    with D the condition's delay in seconds (see ``sim.physio.workload``).
    """

    base_demand: float = Field(1.0, ge=0.0)
    latency_load_per_s2: float = Field(1.2, ge=0.0)
    spatial_load_per_s: dict[str, float] = {
        "egocentric": 1.0,
        "haptic": 0.8,
        "exocentric": 0.2,
    }
    corrections_per_min_gain: float = Field(0.01, ge=0.0)
    near_misses_per_min_gain: float = Field(0.03, ge=0.0)
    collision_pct_gain: float = Field(0.5, ge=0.0)
    trial_demand_sd: float = Field(0.05, ge=0.0)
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
