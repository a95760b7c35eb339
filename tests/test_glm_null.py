"""Issue 13 points 1-2: null calibration of first-level inference, and recovery of a
known response ratio, under both presets.

The recordings come from ``_glm_sim.null_recording`` (numpy/scipy only, not the GLM
code): coloured noise, cardiac, Mayer waves and respiration shared with the short
channels, a slow systemic drift, motion artefacts, one bad (noisy) pair. The paper
preset band-passes them with MNE's FIR (0.04-0.15 Hz), as the preprocessing does.
"""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd
import pytest
from _glm_sim import bandpass_like_paper, null_recording

from nirsflow.config import GLMConfig
from nirsflow.glm import fit_glm

logger = logging.getLogger(__name__)

#: (minutes, sampling rate) of the null recordings: two durations, two rates.
RECORDINGS = ((10.0, 10.0), (15.0, 5.0))
SEEDS = (11, 12)


def _prepared(preset: str, amplitudes=(0.0, 0.0, 0.0), minutes=10.0, sfreq=10.0, seed=11):
    raw, events = null_recording(seed, minutes=minutes, sfreq=sfreq, amplitudes=amplitudes)
    return (bandpass_like_paper(raw) if preset == "paper" else raw), events


@pytest.fixture(scope="module")
def null_fits():
    """p-values of every long channel x condition, per preset and method."""
    out: dict[tuple[str, str], list[float]] = {}
    for minutes, sfreq in RECORDINGS:
        for seed in SEEDS:
            for preset in ("paper", "barker2013"):
                raw, events = _prepared(preset, minutes=minutes, sfreq=sfreq, seed=seed)
                for method in ("ols", "ar", "ar-irls"):
                    df = fit_glm(raw, events, GLMConfig(preset=preset, method=method)).to_dataframe()
                    out.setdefault((preset, method), []).extend(df["p"])
    return {k: np.asarray(v) for k, v in out.items()}


#: On band-passed 10-15-min recordings the pooled-correlation sandwich gives AR-IRLS a
#: false-positive share of 0.079 (this suite, 480 tests, binomial SE 0.012; 0.72 with the
#: model-based SE): inside the target, but at its edge. With the FIR-padded ends left out
#: (``trim_filter_edges = true``) it was 0.083.
@pytest.mark.parametrize("preset", ["barker2013", "paper"])
def test_ar_irls_null_false_positive_share_is_nominal(null_fits, preset):
    for method in ("ols", "ar", "ar-irls"):
        p = null_fits[(preset, method)]
        logger.info("null %s %s: false-positive share %.3f over %d tests",
                    preset, method, np.mean(p < 0.05), p.size)
    p = null_fits[(preset, "ar-irls")]
    assert p.size >= 400
    assert 0.02 <= np.mean(p < 0.05) <= 0.08


def test_model_based_inference_is_what_the_issue_reported():
    """Without the robust covariance AR-IRLS on band-passed data is far off (issue 13)."""
    raw, events = _prepared("paper")
    df = fit_glm(raw, events, GLMConfig(preset="paper", inference="model")).to_dataframe()
    assert np.mean(df["p"] < 0.05) > 0.3


@pytest.mark.parametrize("preset", ["barker2013", "paper"])
def test_ar_irls_recovers_a_known_response_ratio(preset):
    """Injected hbo responses 1 : 0.5 : 0 µM: the mean betas keep the ratio within 20 %.

    Three 15-min recordings, betas averaged over their long channels (the noise shared
    by the channels of one recording does not average out within it).
    """
    rows = []
    for seed in (5, 6, 7):
        raw, events = _prepared(preset, amplitudes=(1.0, 0.5, 0.0), minutes=15.0, seed=seed)
        rows.append(fit_glm(raw, events, GLMConfig(preset=preset)).to_dataframe())
    df = pd.concat(rows)
    hbo = df[(df.chroma == "hbo") & (df.ch_name != "S4_D4 hbo")]  # S4_D4: the bad pair, no response
    b = hbo.groupby("condition")["beta"].mean()
    logger.info("%s: mean betas A %.3g B %.3g C %.3g", preset, b["A"], b["B"], b["C"])
    assert b["B"] / b["A"] == pytest.approx(0.5, rel=0.2)
    assert abs(b["C"]) < 0.2 * 0.5 * b["A"]  # 0 within 20 % of the smaller response
    power = np.mean(hbo[hbo.condition == "A"]["p"] < 0.05)
    logger.info("%s: power for A (1 µM) %.2f", preset, power)
    assert power > 0.5


def test_robust_covariance_of_ols_matches_the_exact_sandwich_under_ar1_noise():
    """OLS under AR(1) noise (ρ = 0.9): the pooled-correlation SE against the exact
    (XᵀX)⁻¹XᵀΣX(XᵀX)⁻¹ with the true Σ (scipy Toeplitz), and the model-based SE far off."""
    from scipy.linalg import toeplitz
    from scipy.signal import lfilter

    from nirsflow.glm import fit_ols

    rng = np.random.default_rng(3)
    n, m, rho = 3000, 60, 0.9
    t = np.arange(n)
    X = np.column_stack([np.sin(2 * np.pi * t / 400), np.cos(2 * np.pi * t / 170),
                         np.ones(n)])
    e = lfilter([1.0], [1.0, -rho], rng.standard_normal((n + 500, m)), axis=0)[500:]
    sigma = toeplitz(np.r_[rho ** np.arange(400), np.zeros(n - 400)]) / (1 - rho**2)
    xtx_inv = np.linalg.inv(X.T @ X)
    exact = np.sqrt(np.diag(xtx_inv @ X.T @ sigma @ X @ xtx_inv))
    robust = fit_ols(X, e, hac_lags=100)
    model = fit_ols(X, e)
    se = np.sqrt(np.einsum("mii->mi", robust.cov)).mean(axis=0)
    assert se[:2] == pytest.approx(exact[:2], rel=0.1)
    assert np.sqrt(model.cov[0, 0, 0]) < 0.5 * exact[0]
    assert (robust.dof > 100).all() and (robust.dof < n).all()
