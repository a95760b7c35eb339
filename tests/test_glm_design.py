"""Design matrix: HRF regressors against nilearn, drift bases against scipy's DCT and
Legendre definitions, events from annotations, short-channel regressors, presets, plot."""

from __future__ import annotations

import logging

import mne
import numpy as np
import pandas as pd
import pytest
from _glm_sim import haemo_raw
from numpy.testing import assert_allclose
from scipy.fft import dct

from nirsflow.config import GLMConfig, PreprocessConfig
from nirsflow.errors import UserError
from nirsflow.glm import (
    condition_regressors,
    design_groups,
    drift_regressors,
    events_table,
    make_design_matrix,
    plot_design_matrix,
    preprocess_config_for,
)
from nirsflow.glm._hrf import hrf as hrf_function
from nirsflow.glm._hrf import hrf_integral


@pytest.mark.parametrize("model", ["spm", "glover"])
def test_condition_regressors_match_nilearn(model):
    from nilearn.glm.first_level import compute_regressor

    frame_times = np.arange(0, 150, 0.5)  # nilearn convolves on a 50x finer grid: keep it short
    events = pd.DataFrame(
        {"onset": [10.0, 50.3, 90.0], "duration": [5.0, 0.0, 30.0], "trial_type": ["a", "b", "a"]}
    )
    ours = condition_regressors(events, frame_times, hrf=model)
    assert list(ours.columns) == ["a", "b"]
    for cond in ("a", "b"):
        rows = events[events.trial_type == cond]
        triplets = np.vstack([rows.onset, rows.duration, np.ones(len(rows))])
        ref, _ = compute_regressor(triplets, model, frame_times, oversampling=50)
        # nilearn snaps onsets to its 1/(50 fs) grid: agreement to 0.2 % of the peak
        assert_allclose(ours[cond], ref[:, 0], atol=2e-3 * np.abs(ref).max())


def test_hrf_shape_and_plateau():
    t = np.linspace(0, 32, 32001)
    h = hrf_function(t, model="spm")
    assert 4.5 < t[np.argmax(h)] < 5.5  # SPM canonical peak ~5 s
    assert 14.0 < t[np.argmin(h)] < 17.0  # undershoot
    assert_allclose(np.trapezoid(h, t), 1.0, atol=1e-4)
    assert_allclose(hrf_integral(np.array([-1.0, 0.0, 40.0])), [0.0, 0.0, 1.0])
    block = condition_regressors(
        pd.DataFrame({"onset": [0.0], "duration": [100.0], "trial_type": ["x"]}), np.arange(0, 120, 1.0)
    )
    assert_allclose(block["x"].iloc[40:100], 1.0, atol=1e-9)


def test_legendre_drift_is_orthogonal_and_matches_numpy_legendre():
    t = np.arange(1001) / 10.0
    d = drift_regressors(t, drift="polynomial", order=3)
    assert list(d.columns) == ["drift_1", "drift_2", "drift_3", "constant"]
    x = np.linspace(-1, 1, 1001)
    assert_allclose(d["drift_2"], (3 * x**2 - 1) / 2, atol=1e-12)
    gram = d.to_numpy().T @ d.to_numpy() / 1001
    assert np.abs(gram - np.diag(np.diag(gram))).max() < 0.01


def test_dct_drift_matches_scipy_dct_basis_and_spm_order():
    fs, n = 2.0, 1000
    t = np.arange(n) / fs
    d = drift_regressors(t, drift="dct", high_pass=0.01)
    n_basis = int(np.floor(2 * n * 0.01 / fs))  # spm_dctmtx: K = fix(2 T f_c), T = n / fs
    assert d.shape[1] == n_basis + 1
    basis = dct(np.eye(n), type=2, axis=0)  # row k = 2 cos(pi k (2i+1) / (2n))
    for k in range(1, n_basis + 1):
        assert_allclose(d[f"drift_{k}"], basis[k] / 2.0, atol=1e-10)


def _raw(n=3000, annotations=None):
    rng = np.random.default_rng(0)
    raw = haemo_raw(rng.standard_normal((4, n)) * 1e-7, [(1, 1), (2, 2)])
    if annotations is not None:
        raw.set_annotations(annotations)
    return raw


def test_events_from_annotations_skip_bad_and_shift_first_time():
    raw = _raw()
    raw.set_annotations(mne.Annotations([10.0, 20.0, 30.0], [5.0, 1.0, 5.0], ["A", "BAD_motion", "B"]))
    cropped = raw.copy().crop(tmin=5.0)  # first_time = 5 s: onsets move 5 s earlier
    table = events_table(cropped)
    assert list(table.trial_type) == ["A", "B"]
    assert_allclose(table.onset, [5.0, 25.0])
    assert_allclose(table.duration, [5.0, 5.0])
    assert_allclose(events_table(cropped, stim_duration=2.0).duration, [2.0, 2.0])


def test_design_matrix_columns_and_errors(caplog):
    raw = _raw()
    events = pd.DataFrame({"onset": [10.0, 100.0, 500.0], "duration": 10.0, "trial_type": ["B", "A", "A"]})
    with caplog.at_level(logging.WARNING):
        design = make_design_matrix(raw, events, GLMConfig())
    assert "outside the recording" in caplog.text
    assert list(design.columns) == ["A", "B", "drift_1", "constant"]
    assert_allclose(design.index.to_numpy(), raw.times)
    with pytest.raises(UserError, match="lack column"):
        make_design_matrix(raw, events.drop(columns="duration"))
    with pytest.raises(UserError, match="no events within"):
        make_design_matrix(raw, events.assign(onset=[1e5, 2e5, 3e5]))
    with pytest.raises(UserError, match="reserved"):
        make_design_matrix(raw, events.assign(trial_type="constant"))


def _montage_raw():
    """3 long pairs and 2 short pairs (8 mm) at known places; pair 5's short is bad."""
    rng = np.random.default_rng(1)
    pos = {
        0: ([0.0, 0, 0], [0.03, 0, 0]),
        1: ([0.1, 0, 0], [0.13, 0, 0]),
        2: ([0.2, 0, 0], [0.23, 0, 0]),
        3: ([0.01, 0.01, 0], [0.018, 0.01, 0]),  # short, near pair 0
        4: ([0.19, 0.01, 0], [0.198, 0.01, 0]),  # short, near pair 2 (and nearer pair 1 than 3 is)
    }
    pairs = [(1, 1), (2, 2), (3, 3), (4, 4), (5, 5)]
    return haemo_raw(rng.standard_normal((10, 2000)), pairs, positions=pos)


def test_nearest_short_channel_groups():
    raw = _montage_raw()
    groups = design_groups(raw, mode="nearest")
    got = {}
    data = raw.get_data()
    for g in groups:
        for p in g.picks:
            reg = g.extra["short_nearest"].to_numpy()
            corr = [abs(np.corrcoef(reg, data[q])[0, 1]) for q in range(10)]
            got[raw.ch_names[p]] = raw.ch_names[int(np.argmax(corr))]
    assert got == {
        "S1_D1 hbo": "S4_D4 hbo", "S1_D1 hbr": "S4_D4 hbr",
        "S2_D2 hbo": "S5_D5 hbo", "S2_D2 hbr": "S5_D5 hbr",
        "S3_D3 hbo": "S5_D5 hbo", "S3_D3 hbr": "S5_D5 hbr",
    }
    raw.info["bads"] = ["S5_D5 hbo", "S5_D5 hbr", "S3_D3 hbo", "S3_D3 hbr"]
    groups = design_groups(raw, mode="nearest")
    assert sorted(raw.ch_names[p] for g in groups for p in g.picks) == [
        "S1_D1 hbo", "S1_D1 hbr", "S2_D2 hbo", "S2_D2 hbr"
    ]
    for g in groups:  # only S4_D4 is left as a short channel
        assert abs(np.corrcoef(g.extra["short_nearest"], data[6 if "hbo" in raw.ch_names[g.picks[0]] else 7])[0, 1]) > 0.999


def test_mean_and_pca_short_regressors():
    raw = _montage_raw()
    data = raw.get_data()
    mean = design_groups(raw, mode="mean")
    assert len(mean) == 2  # one group per chroma
    for g in mean:
        rows = [6, 8] if raw.get_channel_types()[g.picks[0]] == "hbo" else [7, 9]
        z = (data[rows].T - data[rows].mean(1)) / data[rows].std(1)
        ref = z.mean(1)
        assert_allclose(g.extra["short_mean"], (ref - ref.mean()) / ref.std(), atol=1e-10)
    pca = design_groups(raw, mode="pca", n_components=5)
    assert all(list(g.extra.columns) == ["short_pc1", "short_pc2"] for g in pca)  # capped at 2 shorts
    none = design_groups(raw, mode="none")
    assert len(none) == 1 and none[0].extra.shape[1] == 0 and none[0].picks.size == 6


def test_presets_fill_defaults_and_explicit_keys_win():
    assert GLMConfig().drift_order == 1 and GLMConfig().bandpass_before_glm
    barker = GLMConfig(preset="barker2013")
    assert barker.drift_order == 3 and not barker.bandpass_before_glm
    assert GLMConfig(preset="barker2013", drift_order=5).drift_order == 5
    assert GLMConfig().tukey_c == 4.685 and GLMConfig().max_iter == 10 and GLMConfig().pmax_s == 4.0
    assert preprocess_config_for(GLMConfig()) == PreprocessConfig()
    assert not preprocess_config_for(barker).filter.enabled


def test_plot_design_matrix():
    raw = _raw()
    events = pd.DataFrame({"onset": [10.0, 100.0], "duration": 10.0, "trial_type": ["B", "A"]})
    design = make_design_matrix(raw, events)
    fig = plot_design_matrix(design)
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == list(design.columns)
    import matplotlib.pyplot as plt

    plt.close(fig)
