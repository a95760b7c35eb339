"""One participant's continuous fNIRS session (paper IV-A, IV-C).

:func:`simulate_session` turns the participant's trials (when each began,
how long it lasted, what happened in it) into a raw-intensity recording of
the whole session, with the events and the true parameters beside it:

1. demands over time (``sim.physio.demands``) from each trial's MCAP log
   (``TrialRecord.log_path``), or constant ones from its event counts when
   there is no log; workload (``sim.physio.workload``): multiple-resource
   demand, engagement, recruitment per ROI over time;
2. hemodynamics (``sim.physio.hemodynamics``): each ROI's time-varying
   recruitment convolved with the HRF, scaled by a channel gain (5 % of it
   in short channels, Brigadoi & Cooper 2015);
3. noise (``sim.physio.noise``): superficial systemic signal (cardiac,
   respiration, Mayer, regional), a cerebral share of the Mayer waves, a
   small task-locked scalp response, drift and white noise;
4. inverse MBLL to ΔOD, instrument noise, motion artifacts
   (``sim.physio.artifacts``), poorly coupled channels, raw intensity
   (``sim.physio.intensity``).

Random draws come from one generator seeded with
``SeedSequence([study_seed, participant_index, PHYSIO_STREAM])``, apart from
the trial streams ``[study_seed, participant_index, run]`` (runs are
1…12) and the participant-trait stream ``[study_seed, participant_index]``.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass, field

import mne
import numpy as np
import pandas as pd

from .artifacts import artifact_waveforms, draw_artifacts
from .config import ROIS, PhysioConfig
from .demands import RESOURCES, demands_from_counts, demands_from_log
from .hemodynamics import block_regressors, convolve_hrf
from .intensity import baseline_intensity, decoupled_od, hb_to_od, od_to_intensity
from .montage import Montage, make_info, make_montage, roi_map
from .noise import band_noise, drift, wandering_oscillation
from .tlx import rate_tlx
from .workload import draw_participant, trial_workload

PHYSIO_STREAM = 0x50485953  # "PHYS": keeps the physiology stream apart from trial streams
TLX_STREAM = 0x544C58  # "TLX": the questionnaire's own stream (the recording's bytes do not
                       # depend on it)
MEAS_DATE = dt.datetime(2026, 1, 5, 9, 0, 0, tzinfo=dt.UTC)


@dataclass(frozen=True)
class TrialRecord:
    """What the physiology needs to know of one trial.

    Attributes
    ----------
    run : int
        Position in the session, 1…12.
    modality : str
        ``egocentric``, ``haptic`` or ``exocentric``.
    delay_s : float
        The condition's communication delay (s).
    onset_s, duration_s : float
        Start on the session clock and length of the trial (s).
    n_corrections, n_near_misses, n_collisions : int
        Counts from the trial log.
    collision_rate_pct : float
        Share of traversal time in collision (%).
    log_path : str, optional
        The trial's MCAP log: demands are read from it; without one they
        come from the counts above (constant over the trial).
    """

    run: int
    modality: str
    delay_s: float
    onset_s: float
    duration_s: float
    n_corrections: int = 0
    n_near_misses: int = 0
    n_collisions: int = 0
    collision_rate_pct: float = 0.0
    log_path: str | None = None

    @property
    def trial_type(self) -> str:
        """BIDS ``trial_type``: ``modality/delay`` with one decimal, e.g. ``exocentric/0.5``."""
        return condition_label(self.modality, self.delay_s)


def condition_label(modality: str, delay_s: float) -> str:
    """``exocentric/0.5``: the condition name used in events and ground truth."""
    return f"{modality}/{delay_s:.1f}"


@dataclass(frozen=True)
class Session:
    """A simulated session.

    Attributes
    ----------
    raw : mne.io.RawArray
        Raw CW intensity (``fnirs_cw_amplitude``), trials as annotations.
    events : pandas.DataFrame
        Columns ``onset, duration, trial_type, run, modality, delay_s``.
    truth : pandas.DataFrame
        One row per trial × ROI: ``participant_id, run, modality, delay_s,
        trial_type, roi, demand, roi_demand, capacity, success, engaged, recruitment,
        hbo_uM, hbr_uM, x_<resource> (mean of each demand channel), from_log``
        (``hbo_uM``: mean plateau HbO over the ROI's channels, the β an
        analysis with a unit-plateau regressor should recover).
    params : dict
        JSON-serialisable participant parameters: capacity, ROI gains, bad
        channels, artifacts, channel gains, physiological frequencies.
    tlx : pandas.DataFrame
        Synthetic NASA-TLX per trial (``sim.physio.tlx``, columns
        :data:`~sim.physio.tlx.TLX_COLUMNS`), from its own seeded stream.
    """

    raw: mne.io.RawArray
    events: pd.DataFrame
    truth: pd.DataFrame
    params: dict = field(default_factory=dict)
    tlx: pd.DataFrame | None = None


def _check_trials(trials: Sequence[TrialRecord], duration_s: float) -> None:
    if not trials:
        raise ValueError("a session needs at least one trial")
    for tr in trials:
        if tr.duration_s <= 0 or tr.onset_s < 0 or tr.onset_s + tr.duration_s > duration_s:
            raise ValueError(f"trial run {tr.run} ({tr.onset_s}+{tr.duration_s} s) lies "
                             f"outside the session (0-{duration_s} s)")


def simulate_session(
    trials: Sequence[TrialRecord],
    *,
    duration_s: float,
    participant_index: int,
    study_seed: int,
    config: PhysioConfig | None = None,
    participant_id: str | None = None,
    montage: Montage | None = None,
) -> Session:
    """Simulate one participant's continuous raw-intensity fNIRS session.

    Parameters
    ----------
    trials : sequence of TrialRecord
        The session's trials on its clock.
    duration_s : float
        Length of the recording (s); every trial must end before it.
    participant_index : int
        1-based participant number (seeds).
    study_seed : int
        The study's seed.
    config : PhysioConfig, optional
    participant_id : str, optional
        BIDS label (default ``sub-XX`` from the index).
    montage : Montage, optional
        Default :func:`~sim.physio.montage.make_montage` of ``config.montage``.

    Returns
    -------
    Session
    """
    config = config or PhysioConfig()
    _check_trials(trials, duration_s)
    participant_id = participant_id or f"sub-{participant_index:02d}"
    montage = montage or make_montage(config.montage)
    rng = np.random.default_rng(np.random.SeedSequence([study_seed, participant_index, PHYSIO_STREAM]))
    sfreq = config.montage.sfreq_hz
    n_times = int(round(duration_s * sfreq))
    pairs = montage.pair_names
    n_pairs = len(pairs)
    short = montage.short
    rois = roi_map(montage)
    roi_of = {ch: roi for roi, chans in rois.items() for ch in chans}

    # 1. workload over time
    wl = config.workload
    person = draw_participant(rng, wl)
    times = np.arange(n_times) / sfreq
    loads = []
    for tr in trials:
        series = _trial_demands(tr, wl, sfreq)
        factor = float(np.exp(rng.normal(0.0, wl.trial_demand_sd) - wl.trial_demand_sd**2 / 2))
        loads.append((series, trial_workload(series, person, wl, trial_factor=factor,
                                             modality=tr.modality, delay_s=tr.delay_s)))
    roi_series = np.zeros((len(ROIS), n_times))
    for tr, (_, w) in zip(trials, loads):
        inside = (times >= tr.onset_s) & (times < tr.onset_s + tr.duration_s)
        rel = w.t - w.t[0] if w.t.size else w.t  # the series from the trial's own start
        for k, roi in enumerate(ROIS):
            roi_series[k, inside] = np.interp(times[inside] - tr.onset_s, rel,
                                              w.roi_recruitment[roi])
    demands = np.array([float(np.mean(w.demand)) if w.demand.size else 0.0 for _, w in loads])

    # 2. hemodynamics: the ROI recruitment series ⊗ HRF, channel gain g_c · roi gain
    ch_gain = np.clip(rng.normal(1.0, wl.channel_gain_sd, n_pairs), 0.0, None)
    mean_roi_gain = float(np.mean([person.roi_gain[r] for r in ROIS]))
    conv = convolve_hrf(np.vstack([roi_series, roi_series.mean(axis=0, keepdims=True)]), sfreq)
    row = {roi: k for k, roi in enumerate(ROIS)}
    pair_row = np.array([row.get(roi_of.get(p), len(ROIS)) for p in pairs])
    pair_row[short] = len(ROIS)
    pair_gain = np.array([
        person.roi_gain[roi_of[p]] if p in roi_of else wl.outside_roi_gain * mean_roi_gain
        for p in pairs
    ]) * ch_gain
    pair_gain[short] = wl.short_channel_brain_fraction * mean_roi_gain * ch_gain[short]
    onsets = [tr.onset_s for tr in trials]
    durations = [tr.duration_s for tr in trials]
    evoked = wl.hbo_per_unit_uM * pair_gain[:, np.newaxis] * conv[pair_row]
    hbo = evoked.copy()
    hbr = wl.hbr_ratio * evoked

    # 3. physiology
    noise_hbo, noise_hbr, freqs = _physiology(rng, montage, config.noise, n_times=n_times,
                                              sfreq=sfreq, onsets=onsets, durations=durations,
                                              demands=demands)
    hbo += noise_hbo
    hbr += noise_hbr

    # 4. optics: inverse MBLL, instrument noise, motion, coupling, intensity
    cp = config.coupling
    wavelengths = config.montage.wavelengths_nm
    od = hb_to_od(hbo, hbr, distances_m=montage.distances_m, wavelengths_nm=wavelengths,
                  ppf=cp.ppf)
    od += config.noise.od_white_sd * rng.standard_normal(od.shape)
    artifacts = draw_artifacts(rng, montage.pairs, duration_s, config.artifacts)
    motion = artifact_waveforms(artifacts, pairs, od.std(axis=(1, 2)), n_times=n_times,
                                sfreq=sfreq)
    od += motion[:, None, :] * rng.uniform(0.9, 1.1, (n_pairs, len(wavelengths), 1))
    long_idx = np.flatnonzero(~short)
    n_bad = int(rng.binomial(len(long_idx), cp.bad_fraction))
    bad_idx = np.sort(rng.choice(long_idx, size=n_bad, replace=False))
    bad = np.zeros(n_pairs, bool)
    bad[bad_idx] = True
    od[bad] = decoupled_od(rng, n_bad, len(wavelengths), n_times, sfreq, cp)
    i0 = baseline_intensity(rng, short, bad, len(wavelengths), cp)
    intensity = od_to_intensity(od, i0).reshape(n_pairs * len(wavelengths), n_times)

    raw = _make_raw(intensity, montage, config, participant_id, trials)
    events = _events_table(trials)
    truth = _truth_table(trials, participant_id, loads, person, rois, ch_gain, pairs, bad,
                         config)
    params = {
        "participant_id": participant_id,
        "capacity": person.capacity,
        "roi_gain": person.roi_gain,
        "roi_resources": person.roi_resources,
        "bad_channels": [pairs[i] for i in bad_idx],
        "artifacts": [a.as_dict() for a in artifacts],
        "channel_gain": dict(zip(pairs, pair_gain.round(6).tolist())),
        "physiology_hz": freqs,
        "seed": [study_seed, participant_index, PHYSIO_STREAM],
    }
    tlx = rate_tlx(loads, [tr.run for tr in trials], [tr.trial_type for tr in trials],
                   np.random.default_rng(np.random.SeedSequence([study_seed, participant_index,
                                                                 TLX_STREAM])), config.tlx)
    return Session(raw=raw, events=events, truth=truth, params=params, tlx=tlx)


def _physiology(rng, montage, nz, *, n_times, sfreq, onsets, durations, demands):
    """Superficial, cerebral systemic, drift and white noise of every pair (µM).

    Returns
    -------
    hbo, hbr : ndarray of shape (n_pairs, n_times)
    freqs : dict of str to float
        The participant's cardiac, respiration and Mayer frequencies (Hz).
    """
    short = montage.short
    n_pairs = len(short)
    hbo = np.zeros((n_pairs, n_times))
    hbr = np.zeros((n_pairs, n_times))
    freqs = {
        "cardiac": float(rng.normal(nz.cardiac_hz, nz.cardiac_hz_sd)),
        "respiration": float(rng.normal(nz.respiration_hz, nz.respiration_hz_sd)),
        "mayer": float(rng.normal(nz.mayer_hz, nz.mayer_hz_sd)),
    }
    osc = {k: wandering_oscillation(rng, n_times, sfreq, f, nz.frequency_wander_sd)
           for k, f in freqs.items()}
    cardiac = nz.cardiac_uM * osc["cardiac"]
    slow_sys = nz.respiration_uM * osc["respiration"] + nz.mayer_uM * osc["mayer"]
    short_idx = np.flatnonzero(short)
    regional = band_noise(rng, len(short_idx), n_times, sfreq) * (
        nz.regional_sd_ratio * slow_sys.std()
    )
    nearest = _nearest_short(montage)
    share = np.where(short, 1.0, rng.uniform(*nz.superficial_share_long, n_pairs))
    task_scalp = nz.task_superficial_uM * block_regressors(
        onsets, durations, demands[:, np.newaxis], n_times=n_times, sfreq=sfreq
    )[0]
    superficial_slow = slow_sys[np.newaxis, :] + regional[nearest] + task_scalp[np.newaxis, :]
    hbo += share[:, None] * (cardiac[None, :] + superficial_slow)
    hbr += share[:, None] * (nz.cardiac_hbr_ratio * cardiac[None, :]
                             + nz.systemic_hbr_ratio * superficial_slow)
    cerebral = np.where(short, 0.0, nz.cerebral_mayer_share * nz.mayer_uM)
    hbo += cerebral[:, None] * osc["mayer"][None, :]
    hbr += nz.systemic_hbr_ratio * cerebral[:, None] * osc["mayer"][None, :]
    rel = np.abs(rng.normal(1.0, nz.drift_uM_sd, n_pairs))[:, None]  # per-channel scale
    amp = np.asarray(nz.drift_uM, float)[None, :]
    for target, scale in ((hbo, 1.0), (hbr, 0.5)):
        shared = drift(rng, 1, n_times, sfreq, freqs_hz=nz.drift_hz, amplitude=amp)
        own = drift(rng, n_pairs, n_times, sfreq, freqs_hz=nz.drift_hz,
                    amplitude=np.repeat(amp, n_pairs, axis=0))
        target += scale * rel * (np.sqrt(nz.drift_shared) * shared
                                 + np.sqrt(1.0 - nz.drift_shared) * own)
    white_sd = np.abs(rng.normal(nz.white_uM, nz.white_uM_sd, n_pairs))
    hbo += white_sd[:, None] * rng.standard_normal((n_pairs, n_times))
    hbr += white_sd[:, None] / 2 * rng.standard_normal((n_pairs, n_times))

    return hbo, hbr, freqs


def _nearest_short(montage: Montage) -> np.ndarray:
    """Index (into the short channels) of the short channel nearest each pair, (n_pairs,)."""
    mids = montage.midpoints
    short_mids = mids[montage.short]
    d = np.linalg.norm(mids[:, None, :] - short_mids[None, :, :], axis=2)
    return np.argmin(d, axis=1)


def _make_raw(intensity, montage, config, participant_id, trials) -> mne.io.RawArray:
    info = make_info(montage, config.montage)
    info["subject_info"] = {"his_id": participant_id}
    raw = mne.io.RawArray(intensity, info, verbose="error")
    raw.set_meas_date(MEAS_DATE)
    raw.set_annotations(mne.Annotations(
        onset=[tr.onset_s for tr in trials], duration=[tr.duration_s for tr in trials],
        description=[tr.trial_type for tr in trials],
    ))
    return raw


def _events_table(trials: Sequence[TrialRecord]) -> pd.DataFrame:
    return pd.DataFrame({
        "onset": [round(tr.onset_s, 4) for tr in trials],
        "duration": [round(tr.duration_s, 4) for tr in trials],
        "trial_type": [tr.trial_type for tr in trials],
        "run": [tr.run for tr in trials],
        "modality": [tr.modality for tr in trials],
        "delay_s": [tr.delay_s for tr in trials],
    })


def _trial_demands(tr: TrialRecord, wl, sfreq: float):
    """The trial's demand series: from its log when it has one, else from its counts."""
    if tr.log_path is not None:
        from nirsflow.io.trial_log import read_trial_log

        series = demands_from_log(read_trial_log(tr.log_path), wl.demands, sfreq=sfreq)
        if series.t.size:
            return series
    return demands_from_counts(tr.onset_s, tr.duration_s, delay_s=tr.delay_s,
                               n_corrections=tr.n_corrections, n_near_misses=tr.n_near_misses,
                               collision_rate_pct=tr.collision_rate_pct, cfg=wl.demands,
                               sfreq=sfreq)


def _truth_table(trials, participant_id, loads, person, rois, ch_gain, pairs, bad,
                 config) -> pd.DataFrame:
    """Per trial × ROI truth (means over the trial); ``hbo_uM`` averages the ROI's
    well-coupled channels (the β of a unit-plateau trial regressor)."""
    wl = config.workload
    gain_of = {p: g for p, g, b in zip(pairs, ch_gain, bad) if not b}
    rows = []
    for tr, (series, w) in zip(trials, loads):
        res = series.mean()
        for roi in ROIS:
            good = [gain_of[c] for c in rois[roi] if c in gain_of]
            mean_ch = float(np.mean(good)) if good else float("nan")
            r = float(np.mean(w.roi_recruitment[roi])) if w.t.size else 0.0
            hbo = wl.hbo_per_unit_uM * person.roi_gain[roi] * mean_ch * r
            rows.append({
                "participant_id": participant_id, "run": tr.run, "modality": tr.modality,
                "delay_s": tr.delay_s, "trial_type": tr.trial_type, "roi": roi,
                "demand": float(np.mean(w.demand)) if w.t.size else 0.0,
                "roi_demand": float(np.mean(w.roi_demand[roi])) if w.t.size else 0.0,
                "capacity": person.capacity,
                "success": float(np.mean(w.success)) if w.t.size else 0.0,
                "engaged": float(np.mean(w.engaged)) if w.t.size else 0.0,
                "recruitment": r, "hbo_uM": hbo, "hbr_uM": wl.hbr_ratio * hbo,
                **{f"x_{k}": res[k] for k in RESOURCES},
                "from_log": series.from_log,
            })
    return pd.DataFrame(rows)
