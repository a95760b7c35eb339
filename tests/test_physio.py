"""Synthetic participants (sim.physio): montage, workload, HRF, noise, SNIRF output.

References are independent of the generator: MNE computes distances, SCI,
optical density and the Beer-Lambert law; nilearn provides SPM's HRF; the
truth is what the generator was told to inject.
"""

from __future__ import annotations

import hashlib
import tomllib

import mne
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nilearn.glm.first_level.hemodynamic_models import spm_hrf
from scipy import signal

from sim.physio.config import PhysioConfig, WorkloadConfig
from sim.physio.hemodynamics import block_regressors, canonical_hrf, convolve_hrf
from sim.physio.montage import make_info, make_montage, roi_map, roi_toml
from sim.physio.session import TrialRecord, simulate_session
from sim.physio.workload import recruitment
from sim.physio.writer import write_groundtruth, write_session

CONDITIONS = [(m, d) for m in ("egocentric", "haptic", "exocentric") for d in (0.0, 0.2, 0.5, 1.0)]


def make_trials(duration=60.0, baseline=10.0, rest=40.0):
    trials, t = [], 0.0
    for run, (m, d) in enumerate(CONDITIONS, start=1):
        t += baseline
        trials.append(TrialRecord(run, m, d, t, duration, n_corrections=20, n_near_misses=1,
                                  collision_rate_pct=0.02))
        t += duration + rest
    return trials, t - rest + 30.0


def quiet_config(**workload) -> PhysioConfig:
    """No noise, no artifacts, no bad channels: only the evoked response."""
    base = PhysioConfig()
    noise = base.noise.model_copy(update=dict(
        cardiac_uM=0.0, respiration_uM=0.0, mayer_uM=0.0, drift_uM=(0.0, 0.0), drift_uM_sd=0.0,
        white_uM=0.0, white_uM_sd=0.0, od_white_sd=0.0, regional_sd_ratio=0.0,
        task_superficial_uM=0.0))
    return base.model_copy(update=dict(
        noise=noise,
        artifacts=base.artifacts.model_copy(update=dict(spikes_per_min=0.0, shifts_per_min=0.0)),
        coupling=base.coupling.model_copy(update=dict(bad_fraction=0.0)),
        workload=base.workload.model_copy(update=dict(trial_demand_sd=0.0, **workload)),
    ))


@pytest.fixture(scope="module")
def session():
    trials, duration = make_trials()
    return simulate_session(trials, duration_s=duration, participant_index=3, study_seed=7)


# --- montage -------------------------------------------------------------------------------


def test_montage_matches_the_paper_setup():
    m = make_montage()
    info = make_info(m)
    assert len(m.sources) == 16
    assert len([d for d in m.detectors if int(d[1:]) <= 15]) == 15
    assert m.short.sum() == 8 and (~m.short).sum() >= 48
    dist = mne.preprocessing.nirs.source_detector_distances(info)[::2]  # MNE's own distances
    assert np.all((dist[~m.short] > 0.024) & (dist[~m.short] < 0.031))
    np.testing.assert_allclose(dist[m.short], 0.008, atol=2e-4)
    assert sorted({ch["loc"][9] for ch in info["chs"]}) == [760.0, 850.0]
    assert info["sfreq"] == 10.0
    # positions on the scalp, in front of the ears, above the eyes
    xyz = np.array([*m.sources.values(), *m.detectors.values()])
    assert np.all(xyz[:, 1] > 0.0) and np.all(xyz[:, 2] > -0.01)


def test_roi_map_is_prefrontal_and_lateralised():
    m = make_montage()
    rois = roi_map(m)
    assert set(rois) == {"APFC", "LDLPFC", "RDLPFC"}
    chans = [c for v in rois.values() for c in v]
    assert len(chans) == len(set(chans)) and all(len(v) >= 5 for v in rois.values())
    mid = dict(zip(m.pair_names, m.midpoints))
    assert all(mid[c][0] < -0.02 for c in rois["LDLPFC"])
    assert all(mid[c][0] > 0.02 for c in rois["RDLPFC"])
    assert all(abs(mid[c][0]) < 0.035 for c in rois["APFC"])
    apfc_y = np.mean([mid[c][1] for c in rois["APFC"]])
    for side in ("LDLPFC", "RDLPFC"):  # APFC (BA10) lies in front of DLPFC
        assert apfc_y > np.mean([mid[c][1] for c in rois[side]])
    parsed = tomllib.loads(roi_toml(rois))
    assert parsed == {"rois": rois}


# --- workload and HRF -------------------------------------------------------------------


def test_recruitment_is_an_inverted_u():
    cfg = WorkloadConfig()
    d = np.linspace(0.5, 4.0, 200)
    r, s = recruitment(d, 1.8, cfg)
    below = d < 1.8 - 8 * cfg.collapse_width
    np.testing.assert_allclose(r[below], d[below], rtol=2e-3)  # engaged: r = demand
    above = d > 1.8 + 8 * cfg.collapse_width
    np.testing.assert_allclose(r[above], cfg.collapse_floor, atol=2e-3)  # collapsed to floor
    assert d[np.argmax(r)] == pytest.approx(1.8, abs=0.2)
    assert np.all(np.diff(s) < 0)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 10.0), st.floats(0.1, 5.0))
def test_recruitment_bounded_by_demand_and_floor(d, capacity):
    cfg = WorkloadConfig()
    r, s = recruitment(d, capacity, cfg)
    assert 0.0 <= s <= 1.0
    assert min(d, cfg.collapse_floor) - 1e-12 <= r <= max(d, cfg.collapse_floor) + 1e-12


def test_hrf_is_spm_canonical():
    sfreq = 10.0
    ours = canonical_hrf(sfreq)
    fine = spm_hrf(1.0 / sfreq, oversampling=50, time_length=32.0)  # nilearn's time grid:
    ref = np.interp(np.arange(len(ours)) / sfreq, np.linspace(0.0, 32.0, len(fine)), fine)
    np.testing.assert_allclose(ours / ours.max(), ref / ref.max(), atol=2e-3)
    assert np.argmax(ours) / sfreq == pytest.approx(5.0, abs=0.15)  # SPM's peak near 5 s
    assert ours.sum() == pytest.approx(1.0)


def test_convolved_series_equals_block_regressor_for_a_constant():
    t = np.arange(2000) / 10.0
    box = ((t >= 10.0) & (t < 110.0)).astype(float)
    ref = block_regressors([10.0], [100.0], np.array([[0.7]]), n_times=2000, sfreq=10.0)
    np.testing.assert_allclose(convolve_hrf(0.7 * box[None, :], 10.0), ref, atol=1e-12)


def test_block_regressor_plateau_equals_amplitude():
    resp = block_regressors([10.0], [100.0], np.array([[0.5, -0.2]]), n_times=2000, sfreq=10.0)
    np.testing.assert_allclose(resp[:, 800], [0.5, -0.2], rtol=1e-3)  # 70 s into the block
    assert abs(resp[0, 1900]) < 1e-3  # back to baseline 80 s after the end


# --- the session -------------------------------------------------------------------------


def test_inverse_mbll_roundtrips_through_mne():
    """No noise: MNE's OD + Beer-Lambert give back the injected HbO plateau per channel."""
    trials, duration = make_trials(duration=90.0)
    cfg = quiet_config()
    s = simulate_session(trials, duration_s=duration, participant_index=1, study_seed=1,
                         config=cfg)
    hb = mne.preprocessing.nirs.beer_lambert_law(
        mne.preprocessing.nirs.optical_density(s.raw), ppf=cfg.coupling.ppf)
    hbo = hb.copy().pick("hbo").get_data() * 1e6  # µM
    t_rest = int((trials[0].onset_s - 1) * 10)
    hbo -= hbo[:, [t_rest]]  # OD is relative to the mean: reference to pre-trial rest
    gains = np.array(list(s.params["channel_gain"].values()))
    rois = roi_map(make_montage())
    roi_of = {c: r for r, chans in rois.items() for c in chans}
    pairs = list(s.params["channel_gain"])
    truth = s.truth.set_index(["run", "roi"])["recruitment"]
    for tr in trials[:4]:
        mid = int((tr.onset_s + 70.0) * 10)
        per_roi = {roi: truth[tr.run, roi] for roi in rois}
        mean = np.mean(list(per_roi.values()))
        r = np.array([per_roi.get(roi_of.get(p), mean) for p in pairs])
        expected = cfg.workload.hbo_per_unit_uM * r * gains
        # the block has settled to its plateau; the previous trial has decayed
        np.testing.assert_allclose(hbo[:, mid], expected, rtol=0.02, atol=2e-3)


def test_snirf_roundtrip_and_quality(session, tmp_path):
    snirf, events = write_session(session, tmp_path / "sub-03")
    raw = mne.io.read_raw_snirf(snirf, verbose="error")
    np.testing.assert_allclose(raw.get_data(), session.raw.get_data(), rtol=1e-12)
    assert raw.ch_names == session.raw.ch_names
    np.testing.assert_allclose(
        mne.preprocessing.nirs.source_detector_distances(raw.info),
        mne.preprocessing.nirs.source_detector_distances(session.raw.info), atol=1e-9)
    assert list(raw.annotations.description) == list(session.events["trial_type"])
    np.testing.assert_allclose(raw.annotations.onset, session.events["onset"])
    sci = mne.preprocessing.nirs.scalp_coupling_index(mne.preprocessing.nirs.optical_density(raw))
    pair_sci = dict(zip([c.split(" ")[0] for c in raw.ch_names[::2]], sci[::2]))
    bad = set(session.params["bad_channels"])
    assert bad, "the default configuration couples some channels poorly"
    assert all(pair_sci[c] < 0.5 for c in bad)
    good = [v for c, v in pair_sci.items() if c not in bad]
    assert np.mean(np.array(good) > 0.5) >= 0.95
    text = events.read_text()
    assert text.splitlines()[0].split("\t") == ["onset", "duration", "trial_type", "run",
                                                "modality", "delay_s"]
    assert "exocentric/0.5" in text


def test_nirsflow_reader_reads_it(session, tmp_path):
    from nirsflow.io import read_raw

    snirf, _ = write_session(session, tmp_path / "sub-03")
    raw = read_raw(snirf)
    assert raw.info["sfreq"] == 10.0 and len(raw.ch_names) == 116


def test_same_seed_same_bytes_other_participant_differs(session, tmp_path):
    trials, duration = make_trials()
    again = simulate_session(trials, duration_s=duration, participant_index=3, study_seed=7)
    other = simulate_session(trials, duration_s=duration, participant_index=4, study_seed=7)
    digests = []
    for i, s in enumerate((session, again, other)):
        snirf, _ = write_session(s, tmp_path / f"s{i}")
        tsv, js = write_groundtruth(s, tmp_path / f"s{i}")
        digests.append(tuple(hashlib.sha256(p.read_bytes()).hexdigest() for p in (snirf, tsv, js)))
    assert digests[0] == digests[1]
    assert all(a != b for a, b in zip(digests[0], digests[2]))


def test_physiology_spectrum_and_short_channels(session):
    raw = session.raw
    od = mne.preprocessing.nirs.optical_density(raw).get_data()
    names = [c.split(" ")[0] for c in raw.ch_names]
    bad = set(session.params["bad_channels"])
    short = [i for i, c in enumerate(raw.ch_names) if c.endswith("850")
             and int(c.split("_D")[1].split(" ")[0]) > 15]
    good_long = [i for i, c in enumerate(raw.ch_names) if c.endswith("850")
                 and i not in short and names[i] not in bad]
    f, p = signal.welch(od[good_long], fs=10.0, nperseg=1024)
    f_card = session.params["physiology_hz"]["cardiac"]
    band = (f > 0.6) & (f < 1.8)
    peak = f[band][np.argmax(p[:, band].mean(axis=0))]
    assert peak == pytest.approx(f_card, abs=0.08)
    # superficial signal: short channels correlate strongly but not perfectly (Wyser 2020)
    sos = signal.butter(2, (0.01, 0.15), btype="bandpass", fs=10.0, output="sos")
    low = signal.sosfiltfilt(sos, od[short], axis=1)
    r = np.corrcoef(low)[np.triu_indices(len(short), 1)]
    assert 0.6 < np.median(r) < 0.97


def test_motion_artifacts_land_where_recorded(session):
    spikes = [a for a in session.params["artifacts"] if a["kind"] == "spike"
              and abs(np.max(np.abs(a["amplitude_sd"]))) > 3.0
              and not set(a["channels"]) & set(session.params["bad_channels"])]
    assert spikes, "the default configuration injects spikes"
    od = mne.preprocessing.nirs.optical_density(session.raw)
    a = spikes[0]
    ch = a["channels"][int(np.argmax(np.abs(a["amplitude_sd"])))]
    x = od.copy().pick([f"{ch} 850"]).get_data()[0]
    i = int(a["onset_s"] * 10)
    dev = np.abs(x - np.median(x))
    assert dev[max(0, i - 5): i + 6].max() > np.percentile(dev, 99)
