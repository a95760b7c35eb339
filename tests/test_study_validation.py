"""Validation (issue 6, point 4): a GLM on the simulated HbO recovers the injected recruitment.

Simulated sessions (driven by trial records with the study's timing: 30 s
baseline, ~90 s trials, 2-min rests; no vehicle simulation) go through MNE's
optical density, SCI screening (< 0.5 excluded) and MNE's Beer-Lambert law;
then a plain OLS per long channel — one regressor per trial (boxcar ⊗
nilearn's SPM HRF), a DCT drift basis below 0.005 Hz, a constant and the
nearest short channel. (``nirsflow.glm.fit_glm`` does the same but takes
~13 s per session here, too slow for this test's budget.) ROI betas (mean over
the ROI's kept channels) must correlate with the true ROI HbO amplitude across
participant × condition at r ≥ 0.8.

The sessions have no trial logs, so their demands come from the counts alone
(``sim.physio.demands.demands_from_counts``), which spread little across
conditions. To test recovery over a known, wide range of truth the fixture
adds the validation-only condition effects of ``WorkloadConfig``
(``spatial_load_per_s`` · D + ``latency_load_per_s2`` · D²; 0 in the study
model) and raises the capacity so that the demand spans ~1-5 units: the
hardest conditions exceed it (effort withdrawn, recruitment at the floor), the
others are engaged. The thresholds test the analysis, not the workload model.

``test_nirsflow_pipeline_recovers_true_recruitment`` runs the project's own
analysis (paper preset) on the same sessions and holds it to the same bound.
"""

from __future__ import annotations

import mne
import numpy as np
import pandas as pd
import pytest
from nilearn.glm.first_level.hemodynamic_models import spm_hrf

from sim.physio.config import PhysioConfig, WorkloadConfig
from sim.physio.montage import make_montage, roi_map
from sim.physio.session import TrialRecord, simulate_session

CONDITIONS = [(m, d) for m in ("egocentric", "haptic", "exocentric") for d in (0.0, 0.2, 0.5, 1.0)]
N_PARTICIPANTS = 3
HIGH_PASS_HZ = 0.005
# validation-only injected effects (module docstring): a known spread of demand
VALIDATION_PHYSIO = PhysioConfig(workload=WorkloadConfig(
    spatial_load_per_s={"egocentric": 2.0, "haptic": 1.5, "exocentric": 0.5},
    latency_load_per_s2=1.0, capacity_mean=3.0))


def session_trials(index: int, duration=90.0, baseline=30.0, rest=120.0):
    """12 trials in a participant-specific rotation, with counts that vary a little."""
    rng = np.random.default_rng(index)
    order = [CONDITIONS[(k + index) % 12] for k in range(12)]
    trials, t = [], 0.0
    for run, (m, d) in enumerate(order, start=1):
        t += baseline
        trials.append(TrialRecord(run, m, d, t, duration + rng.uniform(-10, 10),
                                  n_corrections=int(rng.integers(10, 40)),
                                  n_near_misses=int(rng.integers(0, 4)),
                                  collision_rate_pct=float(rng.uniform(0, 0.1))))
        t += trials[-1].duration_s + rest
    return trials, t - rest + 30.0


def design(times: np.ndarray, events: pd.DataFrame, sfreq: float) -> np.ndarray:
    """Trial regressors (boxcar ⊗ SPM HRF), DCT drift below HIGH_PASS_HZ, constant."""
    hrf = spm_hrf(1.0 / sfreq, oversampling=1)
    cols = [np.convolve(((times >= on) & (times < on + du)).astype(float), hrf)[: len(times)]
            for on, du in zip(events["onset"], events["duration"])]
    n = len(times)
    k = int(np.floor(2 * n / sfreq * HIGH_PASS_HZ))
    u = (np.arange(n) + 0.5) / n
    cols += [np.cos(np.pi * j * u) for j in range(1, k + 1)]
    return np.column_stack([*cols, np.ones(n)])


def roi_betas(session, rois) -> pd.DataFrame:
    raw_od = mne.preprocessing.nirs.optical_density(session.raw)
    good = mne.preprocessing.nirs.scalp_coupling_index(raw_od)[::2] >= 0.5
    hbo = mne.preprocessing.nirs.beer_lambert_law(raw_od, ppf=6.0).pick("hbo")
    data = hbo.get_data() * 1e6  # µM
    pairs = [c.split(" ")[0] for c in hbo.ch_names]
    short = mne.preprocessing.nirs.source_detector_distances(hbo.info) < 0.015
    X = design(hbo.times, session.events, hbo.info["sfreq"])
    mids = np.array([ch["loc"][:3] for ch in hbo.info["chs"]])
    short_good = np.flatnonzero(short & good)
    n_trials = len(session.events)
    beta = {}
    for i in np.flatnonzero(~short & good):
        j = short_good[np.argmin(np.linalg.norm(mids[short_good] - mids[i], axis=1))]
        coef = np.linalg.lstsq(np.column_stack([X, data[j]]), data[i], rcond=None)[0]
        beta[pairs[i]] = coef[:n_trials]
    rows = []
    for roi, chans in rois.items():
        mean = np.mean([beta[c] for c in chans if c in beta], axis=0)
        rows += [{"roi": roi, "trial_type": t, "beta": b}
                 for t, b in zip(session.events["trial_type"], mean)]
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def sessions():
    out = []
    for index in range(1, N_PARTICIPANTS + 1):
        trials, duration = session_trials(index)
        out.append((index, simulate_session(trials, duration_s=duration,
                                            participant_index=index, study_seed=11,
                                            config=VALIDATION_PHYSIO)))
    return out


@pytest.fixture(scope="module")
def recovered(sessions):
    rois = roi_map(make_montage())
    frames = []
    for index, s in sessions:
        truth = s.truth[["roi", "trial_type", "hbo_uM", "recruitment"]]
        frames.append(roi_betas(s, rois).merge(truth, on=["roi", "trial_type"])
                      .assign(participant=index))
    return pd.concat(frames, ignore_index=True)


def test_roi_betas_recover_true_recruitment(recovered):
    assert len(recovered) == N_PARTICIPANTS * 12 * 3
    r_all = np.corrcoef(recovered["beta"], recovered["hbo_uM"])[0, 1]
    assert r_all >= 0.8, f"pooled r = {r_all:.3f}"
    r = {roi: np.corrcoef(p["beta"], p["hbo_uM"])[0, 1] for roi, p in recovered.groupby("roi")}
    assert r["APFC"] >= 0.8 and r["RDLPFC"] >= 0.8, r
    assert r["LDLPFC"] >= 0.6, r  # half the gain of the others by design (WorkloadConfig)


def test_collapse_is_visible_in_the_betas(recovered):
    """Trials past capacity (recruitment at the floor) give smaller APFC betas than engaged ones."""
    apfc = recovered[recovered["roi"] == "APFC"]
    engaged = apfc[apfc["recruitment"] > 1.2]["beta"]
    collapsed = apfc[apfc["recruitment"] < 0.8]["beta"]
    assert len(engaged) and len(collapsed)
    assert engaged.mean() > collapsed.mean()


def test_nirsflow_pipeline_recovers_true_recruitment(sessions):
    """The analysis itself (paper preset: SCI -> wavelet -> 0.04-0.15 Hz FIR -> MBLL ->
    AR-IRLS GLM with short channels -> SCI-weighted ROI betas) recovers the truth."""
    from nirsflow.glm import fit_glm
    from nirsflow.preprocess import preprocess
    from nirsflow.roi import roi_betas as nirsflow_roi_betas

    rois = roi_map(make_montage())
    frames = []
    for index, s in sessions:
        result = preprocess(s.raw)
        glm = fit_glm(result.haemo, s.events).to_dataframe()
        rb = nirsflow_roi_betas(glm, result.qc, rois)
        rb = rb[rb["chroma"] == "hbo"].rename(columns={"condition": "trial_type"})
        truth = s.truth[["roi", "trial_type", "hbo_uM"]]
        frames.append(rb.merge(truth, on=["roi", "trial_type"]).assign(participant=index))
    got = pd.concat(frames, ignore_index=True)
    assert len(got) == N_PARTICIPANTS * 12 * 3
    r_all = np.corrcoef(got["beta"], got["hbo_uM"])[0, 1]
    assert r_all >= 0.8, f"pooled r = {r_all:.3f}"
    r = {roi: np.corrcoef(p["beta"], p["hbo_uM"])[0, 1] for roi, p in got.groupby("roi")}
    assert r["APFC"] >= 0.8, r
