"""Validation (issue 6, point 4): the analysis recovers the injected recruitment.

Simulated sessions (driven by trial records, no vehicle simulation) go through
MNE's optical density, SCI screening (< 0.5 excluded), MNE's Beer-Lambert law
and the project's first-level GLM (``nirsflow.glm.fit_glm``, AR-IRLS with the
nearest short channel and DCT drift); ROI betas (mean over the ROI's kept
channels) must correlate with the true ROI HbO amplitude across participant ×
condition at r ≥ 0.8.
"""

from __future__ import annotations

import mne
import numpy as np
import pandas as pd
import pytest

from nirsflow.config import GLMConfig
from nirsflow.glm import fit_glm
from sim.physio.montage import make_montage, roi_map
from sim.physio.session import TrialRecord, simulate_session

CONDITIONS = [(m, d) for m in ("egocentric", "haptic", "exocentric") for d in (0.0, 0.2, 0.5, 1.0)]
N_PARTICIPANTS = 4


def session_trials(index: int, duration=75.0, baseline=15.0, rest=45.0):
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


def roi_betas(session, rois) -> pd.DataFrame:
    raw_od = mne.preprocessing.nirs.optical_density(session.raw)
    sci = mne.preprocessing.nirs.scalp_coupling_index(raw_od)
    raw_od.info["bads"] = [c for c, s in zip(raw_od.ch_names, sci) if s < 0.5]
    hb = mne.preprocessing.nirs.beer_lambert_law(raw_od, ppf=6.0)
    cfg = GLMConfig(method="ar-irls", drift="dct", high_pass=0.004, short_channels="nearest")
    betas = fit_glm(hb, session.events[["onset", "duration", "trial_type"]], cfg).to_dataframe()
    betas = betas[betas["chroma"] == "hbo"].assign(pair=lambda d: d["ch_name"].str.split(" ").str[0])
    rows = []
    for roi, chans in rois.items():
        sel = betas[betas["pair"].isin(chans)]
        for cond, beta in sel.groupby("condition")["beta"].mean().items():
            rows.append({"roi": roi, "trial_type": cond, "beta": beta})
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def recovered():
    rois = roi_map(make_montage())
    frames = []
    for index in range(1, N_PARTICIPANTS + 1):
        trials, duration = session_trials(index)
        s = simulate_session(trials, duration_s=duration, participant_index=index, study_seed=11)
        est = roi_betas(s, rois)
        truth = s.truth[["roi", "trial_type", "hbo_uM", "recruitment"]]
        frames.append(est.merge(truth, on=["roi", "trial_type"]).assign(participant=index))
    return pd.concat(frames, ignore_index=True)


def test_roi_betas_recover_true_recruitment(recovered):
    assert len(recovered) == N_PARTICIPANTS * 12 * 3
    for roi, part in recovered.groupby("roi"):
        r = np.corrcoef(part["beta"], part["hbo_uM"])[0, 1]
        assert r >= 0.8, f"{roi}: r = {r:.3f}"
    r_all = np.corrcoef(recovered["beta"], recovered["hbo_uM"])[0, 1]
    assert r_all >= 0.8


def test_collapse_is_visible_in_the_betas(recovered):
    """Trials past capacity (recruitment at the floor) give smaller APFC betas than engaged ones."""
    apfc = recovered[recovered["roi"] == "APFC"]
    engaged = apfc[apfc["recruitment"] > 1.2]["beta"]
    collapsed = apfc[apfc["recruitment"] < 0.8]["beta"]
    assert len(engaged) and len(collapsed)
    assert engaged.mean() > collapsed.mean()
