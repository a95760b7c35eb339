"""Pairwise tests, r = |Z|/√N, labels and BH, against scipy's, R's and hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests

from nirsflow.stats import bh_adjust, effect_size_label, paired_t, wilcoxon_r
from nirsflow.stats._pairwise import (
    EXACT_MAX_N,
    bootstrap_r_ci,
    hodges_lehmann,
    wilcoxon_p_method,
    wilcoxon_r_batch,
)

# scipy's wilcoxon documentation/accuracy example (scipy.stats.wilcoxon tests).
X = [120, 114, 181, 188, 180, 146, 121, 191, 132, 113, 127, 112]
Y = [133, 143, 119, 189, 112, 199, 198, 113, 115, 121, 142, 187]


def test_wilcoxon_scipy_accuracy_example():
    res = wilcoxon_r(X, Y)
    assert res.statistic == 34.0
    assert_allclose(res.p, 0.6948866023724735, rtol=1e-10)
    assert res.n == 12
    # Hand computation: no zeros or ties, n = 12:
    # Z = (T − n(n+1)/4) / √(n(n+1)(2n+1)/24) = (34 − 39) / √162.5
    z = (34 - 12 * 13 / 4) / math.sqrt(12 * 13 * 25 / 24)
    assert_allclose(res.effect_size, abs(z) / math.sqrt(12), rtol=1e-12)
    assert_allclose(res.effect_size, 0.1132277034144596, rtol=1e-9)
    # Hodges–Lehmann: median of the 78 Walsh averages, by a plain double loop
    d = np.subtract(X, Y)
    walsh = [(d[i] + d[j]) / 2 for i in range(12) for j in range(i, 12)]
    assert res.estimate == float(np.median(walsh)) == -6.25
    # direction from the signed ranks: W+ from scipy's one-sided statistic, W− = n(n+1)/2 − W+
    w_plus = sps.wilcoxon(X, Y, alternative="greater").statistic
    assert res.rank_diff == w_plus - (78 - w_plus) == -10.0
    assert res.p_method == "asymptotic"


def test_wilcoxon_continuity_and_exact_p():
    assert_allclose(wilcoxon_r(X, Y, correction=True).p, 0.7240816609153895, rtol=1e-10)
    assert_allclose(wilcoxon_r(X, Y, p_method="exact").p, 0.7333984375, rtol=1e-10)
    # Z (hence r) stays the asymptotic one whatever the p method
    assert wilcoxon_r(X, Y, p_method="exact").effect_size == wilcoxon_r(X, Y).effect_size


def test_wilcoxon_zero_differences_kept_in_n():
    a = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
    b = a - np.array([0.0, 0.0, 1.5, -0.5, 2.5, 3.5, 4.5, 5.5])
    res = wilcoxon_r(a, b)
    # 6 non-zero differences, ranks of |d| = 0.5, 1.5, ... → T = W− = 1
    n_nz = 6
    z = (1 - n_nz * (n_nz + 1) / 4) / math.sqrt(n_nz * (n_nz + 1) * (2 * n_nz + 1) / 24)
    assert res.statistic == 1.0
    assert_allclose(res.effect_size, abs(z) / math.sqrt(8), rtol=1e-12)


def test_wilcoxon_degenerate_is_nan():
    res = wilcoxon_r([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert math.isnan(res.p) and math.isnan(res.effect_size)
    with pytest.raises(ValueError, match="same length"):
        wilcoxon_r([1.0, 2.0], [1.0])


def test_paired_t_against_formula():
    a = np.array([5.1, 4.9, 6.2, 5.8, 6.0, 5.5, 5.3])
    b = np.array([4.8, 5.0, 5.6, 5.1, 5.9, 5.0, 5.2])
    d = a - b
    t = d.mean() / (d.std(ddof=1) / math.sqrt(d.size))
    res = paired_t(a, b)
    assert_allclose(res.statistic, t, rtol=1e-12)
    assert res.df == 6.0
    assert_allclose(res.effect_size, math.sqrt(t * t / (t * t + 6)), rtol=1e-12)
    assert_allclose(res.estimate, d.mean())


def test_bh_hand_computed():
    # sorted 0.005, 0.01, 0.03, 0.04 (m = 4): m·p/i = 0.02, 0.02, 0.04, 0.04
    assert_allclose(bh_adjust([0.01, 0.04, 0.03, 0.005]), [0.02, 0.04, 0.04, 0.02])
    # step-down minimum: 0.04·3/2 = 0.06 is replaced by min(0.06, 0.05·3/3) = 0.05
    assert_allclose(bh_adjust([0.01, 0.04, 0.05]), [0.03, 0.05, 0.05])
    # NaN stays NaN and is not counted in m
    assert_allclose(bh_adjust([0.01, np.nan, 0.04]), [0.02, np.nan, 0.04])


def test_bh_1995_paper_example():
    # Benjamini & Hochberg (1995), section 4: 15 p-values, q* = 0.05 rejects the 4 smallest.
    p = np.array([0.0001, 0.0004, 0.0019, 0.0095, 0.0201, 0.0278, 0.0298, 0.0344,
                  0.0459, 0.3240, 0.4262, 0.5719, 0.6528, 0.7590, 1.0000])
    adj = bh_adjust(p)
    assert int((adj <= 0.05).sum()) == 4
    assert_allclose(adj, multipletests(p, method="fdr_bh")[1])


def _bh_step_up_reject(p: np.ndarray, q: float) -> np.ndarray:
    """Independent reference: reject p_(1..k), k = max{i : p_(i) ≤ i q / m}."""
    m = p.size
    order = np.argsort(p)
    ok = np.nonzero(p[order] <= np.arange(1, m + 1) * q / m)[0]
    reject = np.zeros(m, bool)
    if ok.size:
        reject[order[: ok[-1] + 1]] = True
    return reject


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20), st.floats(0.001, 0.2))
def test_bh_properties(p, q):
    p = np.array(p)
    adj = bh_adjust(p)
    assert np.all(adj >= p - 1e-15) and np.all(adj <= 1.0)
    order = np.argsort(p, kind="stable")
    assert np.all(np.diff(adj[order]) >= -1e-15)  # order-preserving
    assert np.array_equal(adj <= q, _bh_step_up_reject(p, q))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.integers(-50, 50), st.integers(-50, 50)), min_size=3, max_size=25),
    st.integers(1, 10), st.integers(-100, 100),
)
def test_wilcoxon_r_symmetric_and_scale_free(pairs, scale, shift):
    # integers: the affine transform below is exact, so ranks cannot change
    a = np.array([x for x, _ in pairs], dtype=float)
    b = np.array([y for _, y in pairs], dtype=float)
    r = wilcoxon_r(a, b)
    if math.isnan(r.p):
        assert np.all(a == b)
        return
    swapped = wilcoxon_r(b, a)
    assert_allclose([swapped.effect_size, swapped.p], [r.effect_size, r.p], rtol=1e-9)
    moved = wilcoxon_r(a * scale + shift, b * scale + shift)
    assert_allclose([moved.effect_size, moved.p], [r.effect_size, r.p], rtol=1e-9)
    assert 0.0 <= r.p <= 1.0
    n = a.size
    assert r.effect_size <= math.sqrt(3 * (n + 1) / (2 * n + 1)) + 1e-12


@pytest.mark.parametrize(
    ("value", "label"),
    [(0.05, "negligible"), (0.1, "small"), (0.299, "small"), (0.3, "medium"),
     (0.451, "medium"), (0.5, "large"), (0.540, "large"), (-0.6, "large"), (math.nan, "")],
)
def test_effect_size_label(value, label):
    # The paper's Table II: 0.540 (Large), 0.451 (Medium).
    assert effect_size_label(value, (0.1, 0.3, 0.5)) == label


def test_zero_inflated_direction_from_signed_ranks_not_median():
    # collision-rate-like outcome: most pairs 0 − 0, a few where b collided more
    a = np.zeros(20)
    b = np.zeros(20)
    b[[1, 4, 7, 11, 15, 18]] = [2.0, 1.0, 3.0, 0.5, 4.0, 1.5]
    a[3] = 0.2
    res = wilcoxon_r(a, b)
    assert np.median(a - b) == 0.0  # the median difference says "no direction"
    w_plus = sps.wilcoxon(a, b, alternative="greater").statistic  # scipy's W+
    n_nz = 7
    assert res.rank_diff == w_plus - (n_nz * (n_nz + 1) / 2 - w_plus) < 0
    assert res.direction == -1
    assert res.p < 0.05
    # Hodges–Lehmann from its definition (Walsh averages, zeros included)
    d = a - b
    walsh = [(d[i] + d[j]) / 2 for i in range(20) for j in range(i, 20)]
    assert res.estimate == float(np.median(walsh))
    assert hodges_lehmann(d) == res.estimate


def test_exact_p_rule():
    d_clean = np.arange(1.0, 13.0) * np.array([1, -1] * 6) + 0.1
    assert wilcoxon_p_method(d_clean, "auto") == "exact"
    assert wilcoxon_p_method(np.append(d_clean, 0.0), "auto") == "asymptotic"  # a zero
    assert wilcoxon_p_method(np.append(d_clean, d_clean[0]), "auto") == "asymptotic"  # a tie
    big = np.arange(1.0, EXACT_MAX_N + 2)
    assert wilcoxon_p_method(big, "auto") == "asymptotic"
    assert wilcoxon_p_method(big[:EXACT_MAX_N], "auto") == "exact"
    # auto on the clean example gives scipy's exact p
    res = wilcoxon_r(X, Y, p_method="auto")
    assert res.p_method == "exact"
    assert_allclose(res.p, 0.7333984375, rtol=1e-10)


def test_batch_r_matches_scipy_with_ties_and_zeros():
    rng = np.random.default_rng(3)
    d = np.round(rng.normal(0.4, 1.0, (300, 15)))  # many ties and zeros
    ref = np.array([
        abs(sps.wilcoxon(row, method="asymptotic").zstatistic) / math.sqrt(15)
        if np.any(row != 0) else np.nan for row in d
    ])
    assert_allclose(wilcoxon_r_batch(d), ref, rtol=1e-12)


def test_bootstrap_r_ci_seeded_and_covers():
    rng = np.random.default_rng(0)
    d = rng.normal(0.5, 1.0, 30)
    lo, hi = bootstrap_r_ci(d, rng=np.random.default_rng(7))
    assert (lo, hi) == bootstrap_r_ci(d, rng=np.random.default_rng(7))
    r = wilcoxon_r(d, np.zeros(30)).effect_size
    assert lo < r < hi
    # a percentile interval from resampled statistics, checked by a scipy loop
    idx = np.random.default_rng(7).integers(0, 30, size=(2000, 30))
    ref = [abs(sps.wilcoxon(d[i], method="asymptotic").zstatistic) / math.sqrt(30) for i in idx]
    assert_allclose((lo, hi), np.quantile(ref, [0.025, 0.975]), rtol=1e-12)
    lo_t, hi_t = bootstrap_r_ci(d, rng=np.random.default_rng(7), parametric=True)
    assert lo_t < paired_t(d, np.zeros(30)).effect_size < hi_t
