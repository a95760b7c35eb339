"""Omnibus tests against R's and pingouin's documented examples."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from numpy.testing import assert_allclose
from scipy import stats as sps

from nirsflow.stats import friedman, rm_anova, shapiro

# R `?friedman.test` example: RoundingTimes (Hollander & Wolfe 1973, p. 140),
# 22 players × 3 methods (Round Out, Narrow Angle, Wide Angle).
ROUNDING_TIMES = np.array([
    [5.40, 5.50, 5.55], [5.85, 5.70, 5.75], [5.20, 5.60, 5.50], [5.55, 5.50, 5.40],
    [5.90, 5.85, 5.70], [5.45, 5.55, 5.60], [5.40, 5.40, 5.35], [5.45, 5.50, 5.35],
    [5.25, 5.15, 5.00], [5.85, 5.80, 5.70], [5.25, 5.20, 5.10], [5.65, 5.55, 5.45],
    [5.60, 5.35, 5.45], [5.05, 5.00, 4.95], [5.50, 5.50, 5.40], [5.45, 5.55, 5.50],
    [5.55, 5.55, 5.35], [5.45, 5.50, 5.55], [5.50, 5.45, 5.25], [5.65, 5.60, 5.40],
    [5.70, 5.65, 5.55], [6.30, 6.30, 6.25],
])


def test_friedman_r_roundingtimes():
    # R: Friedman chi-squared = 11.143, df = 2, p-value = 0.003805
    res = friedman(ROUNDING_TIMES)
    assert_allclose(res.Q, 11.142857, atol=1e-6)
    assert res.df == 2
    assert_allclose(res.p, 0.003805041, rtol=1e-6)
    assert_allclose(res.W, 0.253247, atol=1e-6)
    assert res.n == 22
    # Kendall's W = Q / (n (k − 1))
    assert_allclose(res.W, res.Q / (22 * 2), rtol=1e-12)


def test_friedman_matches_pingouin_with_ties():
    rng = np.random.default_rng(4)
    x = rng.integers(0, 4, size=(15, 3)).astype(float)  # many ties
    long = pd.DataFrame({"s": np.repeat(np.arange(15), 3), "c": np.tile(list("abc"), 15),
                         "v": x.ravel()})
    ref = pg.friedman(long, dv="v", within="c", subject="s", method="chisq")
    res = friedman(x)
    assert_allclose([res.Q, res.p, res.W],
                    [ref["Q"].iloc[0], ref["p_unc"].iloc[0], ref["W"].iloc[0]], rtol=1e-10)


def test_friedman_degenerate_and_shape():
    res = friedman(np.ones((5, 3)))
    assert math.isnan(res.Q) and math.isnan(res.W)
    with pytest.raises(ValueError, match="k ≥ 3"):
        friedman(np.ones((5, 2)))


def test_rm_anova_pingouin_two_way_example():
    # pingouin docs, rm_anova two-way example on read_dataset('rm_anova2').
    df = pg.read_dataset("rm_anova2")
    effects = rm_anova(df, dv="Performance", within=["Time", "Metric"], subject="Subject")
    assert [e.source for e in effects] == ["Time", "Metric", "Time * Metric"]
    assert_allclose([e.F for e in effects], [33.85228, 26.95919, 12.63227], atol=1e-5)
    assert_allclose([e.np2 for e in effects], [0.78998, 0.74972, 0.58395], atol=1e-5)
    assert_allclose([e.eps for e in effects], [1.0, 0.96910, 0.72717], atol=1e-5)
    assert [(e.df1, e.df2) for e in effects] == [(1, 9), (2, 18), (2, 18)]
    # GG-corrected p: the F tail at eps-scaled degrees of freedom
    inter = effects[2]
    p_gg = sps.f.sf(inter.F, inter.eps * inter.df1, inter.eps * inter.df2)
    assert_allclose(inter.p, p_gg, rtol=1e-6)
    assert inter.p > inter.p_unc
    assert all(e.n == 10 for e in effects)


def test_rm_anova_one_way_matches_textbook_sums_of_squares():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(12, 3)) + np.array([0.0, 0.5, 1.0])
    n, k = x.shape
    grand = x.mean()
    ss_cond = n * ((x.mean(0) - grand) ** 2).sum()
    ss_subj = k * ((x.mean(1) - grand) ** 2).sum()
    ss_err = ((x - grand) ** 2).sum() - ss_cond - ss_subj
    f = (ss_cond / (k - 1)) / (ss_err / ((k - 1) * (n - 1)))
    long = pd.DataFrame({"s": np.repeat(np.arange(n), k), "c": np.tile(list("abc"), n),
                         "v": x.ravel()})
    (eff,) = rm_anova(long, dv="v", within=["c"], subject="s")
    assert_allclose(eff.F, f, rtol=1e-10)
    assert_allclose(eff.np2, ss_cond / (ss_cond + ss_err), rtol=1e-10)
    assert (eff.df1, eff.df2) == (2, 22)


def test_shapiro_matches_scipy_and_handles_small_cells():
    x = np.array([2.1, 3.4, 1.9, 5.6, 4.4, 3.3, 2.8, 9.9, np.nan])
    w, p, n = shapiro(x)
    ref = sps.shapiro(x[:-1])
    assert (w, p, n) == (ref.statistic, ref.pvalue, 8)
    assert all(math.isnan(v) for v in shapiro([1.0, 2.0])[:2])
    assert math.isnan(shapiro([1.0, 1.0, 1.0, 1.0])[1])


def test_kendall_w_batch_matches_friedman_with_ties():
    from nirsflow.stats._omnibus import kendall_w_batch
    rng = np.random.default_rng(5)
    x = np.round(rng.normal(0.0, 1.0, (200, 12, 3)))
    ref = []
    for a in x:
        if np.all(np.ptp(a, axis=1) == 0):
            ref.append(np.nan)
        else:
            q = sps.friedmanchisquare(*a.T).statistic
            ref.append(q / (12 * 2))
    np.testing.assert_allclose(kendall_w_batch(x), ref, rtol=1e-12)


def test_bootstrap_w_ci_seeded_and_covers():
    from nirsflow.stats._omnibus import bootstrap_w_ci
    rng = np.random.default_rng(2)
    x = rng.normal(0.0, 1.0, (30, 3)) + np.array([0.0, 0.4, 0.8])
    lo, hi = bootstrap_w_ci(x, rng=np.random.default_rng(1))
    assert (lo, hi) == bootstrap_w_ci(x, rng=np.random.default_rng(1))
    assert lo < friedman(x).W < hi


def test_shapiro_on_paired_differences_not_cells():
    from nirsflow.stats._omnibus import shapiro_differences
    rng = np.random.default_rng(4)
    # cells are skewed (log-normal person level) but the differences are normal
    person = rng.lognormal(0.0, 1.0, 40)
    x = person[:, None] + rng.normal(0.0, 0.1, (40, 3))
    assert sps.shapiro(x[:, 0]).pvalue < 0.01
    out = shapiro_differences(x)
    assert [(i, j) for i, j, *_ in out] == [(0, 1), (0, 2), (1, 2)]
    for i, j, w, p, n in out:
        ref = sps.shapiro(x[:, i] - x[:, j])
        assert (w, p, n) == (ref.statistic, ref.pvalue, 40)
