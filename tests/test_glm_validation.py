"""Issue 3 point 6: the GLM against MNE-NIRS on a real recording, recovery of known
amplitudes, the false-positive rate under the null; and fit_glm / the command end to end."""

from __future__ import annotations

import logging

import mne
import numpy as np
import pandas as pd
import pytest
from _glm_sim import FS, ar_noise, block_events, haemo_raw, spikes
from numpy.testing import assert_allclose
from scipy import stats
from scipy.signal import lfilter

from nirsflow.config import GLMConfig
from nirsflow.errors import UserError
from nirsflow.glm import (
    RESULT_COLUMNS,
    condition_regressors,
    drift_regressors,
    fit_ar,
    fit_ar_irls,
    fit_glm,
    fit_ols,
    make_design_matrix,
)

logger = logging.getLogger(__name__)

# --- real data: MNE-NIRS run_glm on the same design ------------------------------------

#: Tolerances of the comparison with MNE-NIRS (see docs/glm.md):
#: OLS is the same estimator: agreement to rounding.
OLS_RTOL = 1e-8
#: AR(1): MNE-NIRS (nilearn) estimates ρ by Yule-Walker and whitens with zero initial
#: conditions; we estimate ρ by forward-backward least squares and start the filter
#: from the first sample (NIRS toolbox). On high-passed data these give betas within
#: 0.15 SE and SEs within 2 %.
AR1_BETA_SE = 0.15
AR1_SE_RTOL = 0.02


@pytest.fixture(scope="module")
def real_haemo(real_fnirs):
    path = real_fnirs / "snirf" / "snirfsamples_neuro_run01.snirf"
    raw = mne.io.read_raw_snirf(path, verbose=False).load_data()
    od = mne.preprocessing.nirs.optical_density(raw, verbose=False)
    hb = mne.preprocessing.nirs.beer_lambert_law(od, ppf=6.0)
    return hb.filter(0.01, 0.7, verbose=False)


@pytest.mark.parametrize(("ours", "theirs"), [("ols", "ols"), ("ar", "ar1")])
def test_real_recording_matches_mne_nirs_run_glm(real_haemo, ours, theirs):
    from mne_nirs.statistics import run_glm

    # the solvers' own (model-based) SE are what MNE-NIRS computes
    cfg = GLMConfig(method=ours, ar_order=1, short_channels="none", inference="model",
                    trim_filter_edges=False, ar_loading=0.0)
    design = make_design_matrix(real_haemo, None, cfg)
    assert list(design.columns) == ["1", "2", "drift_1", "constant"]
    # bins=10**6: no quantisation of the AR(1) coefficient (its default bins it by 1/n_channels)
    ref = run_glm(real_haemo, design, noise_model=theirs, bins=10**6).to_dataframe()
    ref = ref[ref["Condition"].isin(["1", "2"])]
    got = fit_glm(real_haemo, None, cfg).to_dataframe()
    both = ref.merge(got, left_on=["ch_name", "Condition"], right_on=["ch_name", "condition"])
    assert len(both) == 36  # 18 channels x 2 conditions
    if ours == "ols":
        assert_allclose(both["beta"], both["theta"], rtol=OLS_RTOL)
        assert_allclose(both["se_y"], both["se_x"], rtol=OLS_RTOL)
        assert_allclose(both["dof"], real_haemo.n_times - both["df"])  # its df is the model rank
    else:
        assert ((both["beta"] - both["theta"]).abs() / both["se_x"]).max() < AR1_BETA_SE
        assert_allclose(both["se_y"], both["se_x"], rtol=AR1_SE_RTOL)


# --- simulated channels: recovery and null ---------------------------------------------


def _simulation(seed: int, m: int, effect: bool):
    """Two conditions of 10-s blocks, AR(2) noise, motion spikes; 300 s at 10 Hz."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    n = int(300 * FS)
    t = np.arange(n) / FS
    events = block_events(rng, 300.0)
    X = np.hstack([condition_regressors(events, t).to_numpy(), drift_regressors(t).to_numpy()])
    beta = np.zeros((m, X.shape[1]))
    if effect:
        beta[:, :2] = rng.normal(2.0, 1.0, (m, 2))
    noise = ar_noise(rng, n, m, phi=(0.9, -0.2)) + spikes(rng, n, m, rate=0.005, sd=30.0)
    return X, X @ beta.T + noise, beta


def _summary(res, beta):
    err = res.beta[:, :2] - beta[:, :2]
    se = np.sqrt(np.stack([res.cov[:, 0, 0], res.cov[:, 1, 1]], axis=1))
    half = stats.t.ppf(0.975, res.dof)[:, None] * se
    p = 2 * stats.t.sf(np.abs(res.beta[:, :2] / se), res.dof[:, None])
    return np.sqrt(np.mean(err**2)), np.mean(np.abs(err) <= half), np.mean(p < 0.05)


def test_recovery_ar_irls_beats_ols_and_ar_with_nominal_coverage():
    X, Y, beta = _simulation(2013, 200, effect=True)
    pmax = int(4 * FS)
    rmse_ols, _, _ = _summary(fit_ols(X, Y), beta)
    rmse_ar, cover_ar, _ = _summary(fit_ar(X, Y, pmax=pmax), beta)
    rmse_irls, cover_irls, _ = _summary(fit_ar_irls(X, Y, pmax=pmax), beta)
    logger.info("RMSE ols %.4f ar %.4f ar-irls %.4f; coverage ar %.3f ar-irls %.3f",
                rmse_ols, rmse_ar, rmse_irls, cover_ar, cover_irls)
    assert rmse_irls < 0.95 * rmse_ols
    assert rmse_irls <= rmse_ar
    assert 0.92 <= cover_irls <= 0.98  # 400 intervals: ±2.2 % is one binomial SE x 2


def test_null_false_positive_rate_ar_irls_vs_ols():
    X, Y, beta = _simulation(1366, 500, effect=False)
    _, _, fpr_ols = _summary(fit_ols(X, Y), beta)
    _, _, fpr_irls = _summary(fit_ar_irls(X, Y, pmax=int(4 * FS)), beta)
    logger.info("false-positive rate at 0.05 over 1000 tests: OLS %.3f, AR-IRLS %.3f", fpr_ols, fpr_irls)
    assert 0.02 <= fpr_irls <= 0.08
    assert fpr_ols > 0.10  # serially correlated noise inflates OLS (Barker et al.: up to 37 %)


# --- fit_glm end to end ----------------------------------------------------------------


def _recording(seed=7, bads=()):
    """4 long pairs + 2 short pairs; a superficial signal shared with the nearest short."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    n = int(400 * FS)
    t = np.arange(n) / FS
    events = block_events(rng, 400.0)
    X = condition_regressors(events, t).to_numpy()
    pos, pairs = {}, []
    for i in range(4):
        pos[i] = ([0.1 * i, 0, 0], [0.1 * i + 0.03, 0, 0])
        pairs.append((i + 1, i + 1))
    for j, x in enumerate((0.05, 0.25)):  # short pairs near the long pairs {1, 2} and {3, 4}
        pos[4 + j] = ([x, 0.01, 0], [x + 0.008, 0.01, 0])
        pairs.append((5 + j, 5 + j))
    scalp = lfilter([1.0], [1.0, -0.95], rng.standard_normal((n, 2)), axis=0) * 3.0
    truth = {"A": (1.0, -0.3), "B": (0.5, -0.15)}  # hbo, hbr
    rows = []
    for i in range(6):
        for c in range(2):  # hbo, hbr
            sc = scalp[:, 0 if i in (0, 1, 4) else 1]
            brain = 0.0 if i >= 4 else X @ np.array([truth["A"][c], truth["B"][c]])
            rows.append(brain + sc + 0.3 * ar_noise(rng, n, 1)[:, 0])
    raw = haemo_raw(np.array(rows) * 1e-6, pairs, positions=pos, bads=list(bads))
    return raw, events, truth


def test_fit_glm_recovers_amplitudes_with_short_channel_regression():
    raw, events, truth = _recording(bads=["S2_D2 hbo", "S2_D2 hbr"])
    with_short = fit_glm(raw, events, GLMConfig(method="ar-irls")).to_dataframe()
    without = fit_glm(raw, events, GLMConfig(method="ar-irls", short_channels="none")).to_dataframe()
    assert list(with_short.columns) == list(RESULT_COLUMNS)
    # bad and short channels are not fitted; rows follow the recording's channel order
    assert list(dict.fromkeys(with_short["ch_name"])) == [
        "S1_D1 hbo", "S1_D1 hbr", "S3_D3 hbo", "S3_D3 hbr", "S4_D4 hbo", "S4_D4 hbr"
    ]
    assert (with_short["method"] == "ar-irls").all()

    def truth_of(df):
        return df.apply(lambda r: truth[r["condition"]][0 if r["chroma"] == "hbo" else 1] * 1e-6, axis=1)

    def error(df):
        return np.sqrt(np.mean((df["beta"] - truth_of(df)) ** 2))

    assert error(with_short) < 0.2 * error(without)
    assert (np.abs(with_short["beta"] - truth_of(with_short)) / with_short["se"]).max() < 3.5


def test_contrasts_are_linear_combinations_of_the_betas():
    raw, events, _ = _recording()
    res = fit_glm(raw, events, GLMConfig(method="ols"), contrasts={"A-B": {"A": 1.0, "B": -1.0}})
    df = res.to_dataframe()
    a = df[df.condition == "A"].set_index("ch_name")
    b = df[df.condition == "B"].set_index("ch_name")
    con = df[df.condition == "A-B"].set_index("ch_name")
    assert_allclose(con["beta"], a["beta"] - b["beta"], rtol=1e-10)
    g = res.groups[0]
    i, j = g.regressors.index("A"), g.regressors.index("B")
    var = g.solver.cov[:, i, i] + g.solver.cov[:, j, j] - 2 * g.solver.cov[:, i, j]
    assert_allclose(con.loc[list(g.ch_names), "se"], np.sqrt(var), rtol=1e-10)
    assert_allclose(con["p"], 2 * stats.t.sf(np.abs(con["t"]), con["dof"]))
    with pytest.raises(UserError, match="unknown condition"):
        fit_glm(raw, events, GLMConfig(method="ols"), contrasts={"x": {"C": 1.0}})
    nuisance = res.to_dataframe(nuisance=True)
    assert {"drift_1", "constant", "short_nearest"} <= set(nuisance["condition"])


def test_fit_glm_user_errors():
    raw, events, _ = _recording()
    od_like = mne.io.RawArray(np.zeros((2, 100)), mne.create_info(["a", "b"], 10.0, "misc"), verbose=False)
    with pytest.raises(UserError, match="no hbo/hbr"):
        fit_glm(od_like, events.assign(onset=1.0))
    nan = raw.copy()
    nan._data[0, 5] = np.nan
    with pytest.raises(UserError, match="NaN"):
        fit_glm(nan, events, GLMConfig(method="ols"))


# --- the command -----------------------------------------------------------------------


def test_glm_command_writes_the_table(real_fnirs, tmp_path):
    from cli.nirsflow_cmd import main
    from nirsflow.io import write_events

    events = tmp_path / "events.tsv"
    write_events(pd.DataFrame({"onset": [158.5, 194.3, 231.4], "duration": 5.0,
                               "trial_type": ["1", "2", "1"]}), events)
    out = tmp_path / "betas.csv"
    src = real_fnirs / "snirf" / "snirfsamples_neuro_run01.snirf"
    assert main(["glm", str(src), "--events", str(events), "--out", str(out), "--method", "ols", "-q"]) == 0
    table = pd.read_csv(out, dtype={"condition": str})
    assert list(table.columns) == list(RESULT_COLUMNS)
    assert set(table["condition"]) == {"1", "2"} and (table["method"] == "ols").all()
    assert np.isfinite(table[["beta", "se", "t", "p", "dof"]].to_numpy()).all()


def test_glm_command_bad_input_is_one_line_exit_2(real_fnirs, tmp_path, capsys):
    from cli.nirsflow_cmd import main

    bad = tmp_path / "events.tsv"
    bad.write_text("onset\tduration\n1\t2\n")
    out = tmp_path / "betas.csv"
    src = real_fnirs / "snirf" / "snirfsamples_neuro_run01.snirf"
    assert main(["glm", str(src), "--events", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "trial_type" in err and "\n" not in err
    assert not out.exists()
    assert main(["glm", str(tmp_path / "missing.snirf"), "--out", str(out)]) == 2
    cfg = tmp_path / "glm.toml"
    cfg.write_text('method = "fast"\n')
    assert main(["glm", str(src), "--out", str(out), "--config", str(cfg)]) == 2
    assert not out.exists()
