"""Pairwise post-hoc tests, their effect sizes and the BH adjustment (paper IV-D, V).

The paper's post-hoc tests are Wilcoxon signed-rank tests with
Benjamini–Hochberg adjustment and effect size r = |Z|/√N (Rosenthal 1991;
as rstatix ``wilcox_effsize``), labelled small / medium / large at
0.1 / 0.3 / 0.5 (Cohen 1988). The tests themselves are scipy's and
statsmodels'; computed here are only r, its label, the direction of a
Wilcoxon contrast (from the signed ranks, W+ − W−, and the Hodges–Lehmann
estimate — never from the median difference, which is 0 for zero-inflated
outcomes such as collision rates while p can be small), the rule choosing
exact or asymptotic p, and percentile-bootstrap intervals of r (resampling
participants, vectorised over the replicates).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests

__all__ = [
    "EXACT_MAX_N",
    "PairResult",
    "bh_adjust",
    "bootstrap_r_ci",
    "effect_size_label",
    "hodges_lehmann",
    "paired_t",
    "signed_rank_sums",
    "wilcoxon_p_method",
    "wilcoxon_r",
    "wilcoxon_r_batch",
]

#: Largest number of non-zero differences for which ``p_method="auto"`` takes the exact
#: p-value (and only without ties or zeros, where the exact null distribution holds);
#: above it the normal approximation is within 0.001 of the exact p (Lehmann 2006,
#: Nonparametrics, ch. 3; R's ``wilcox.test`` uses the same n < 50 rule).
EXACT_MAX_N = 50


@dataclass(frozen=True)
class PairResult:
    """One paired comparison of ``a`` against ``b``.

    Attributes
    ----------
    statistic : float
        Wilcoxon T = min(W+, W−), or the paired t.
    p : float
        Two-sided p-value (unadjusted).
    effect_size : float
        r (see :func:`wilcoxon_r` and :func:`paired_t`).
    n : int
        Number of pairs.
    estimate : float
        Hodges–Lehmann estimate (Wilcoxon) or mean (t) of the differences
        a − b.
    df : float
        Degrees of freedom of t; NaN for Wilcoxon.
    rank_diff : float
        W+ − W− (Wilcoxon; its sign is the direction of the effect: > 0 when
        a tends to exceed b), or t (paired t).
    p_method : str
        ``exact`` or ``asymptotic`` (Wilcoxon, as used), ``t`` (paired t).
    """

    statistic: float
    p: float
    effect_size: float
    n: int
    estimate: float
    df: float = math.nan
    rank_diff: float = math.nan
    p_method: str = ""

    @property
    def direction(self) -> int:
        """+1 when a tends to exceed b, −1 when b exceeds a, 0 when neither (or NaN)."""
        v = self.rank_diff
        return 0 if not np.isfinite(v) or v == 0 else int(np.sign(v))


def _as_pairs(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"a and b must be 1-D of the same length, got {a.shape} and {b.shape}")
    return a, b


def signed_rank_sums(d) -> tuple[float, float]:
    """W+ and W−: sums of the ranks of |d| over the positive and negative differences.

    Zero differences are dropped before ranking (Wilcoxon's method, as R and
    scipy's default ``zero_method="wilcox"``); tied |d| share their average rank.
    """
    d = np.asarray(d, dtype=float)
    d = d[d != 0]
    if d.size == 0:
        return 0.0, 0.0
    ranks = sps.rankdata(np.abs(d))
    return float(ranks[d > 0].sum()), float(ranks[d < 0].sum())


def hodges_lehmann(d) -> float:
    """Hodges–Lehmann estimate: the median of the Walsh averages (d_i + d_j)/2, i ≤ j.

    Taken over all differences, zeros included (Hodges & Lehmann 1963, Ann Math
    Stat 34:598; Hollander, Wolfe & Chicken 2014, Nonparametric Statistical
    Methods, §3.2). NaN for an empty sample.
    """
    d = np.asarray(d, dtype=float)
    if d.size == 0:
        return math.nan
    i, j = np.triu_indices(d.size)
    return float(np.median((d[i] + d[j]) / 2.0))


def wilcoxon_p_method(d, requested: Literal["asymptotic", "exact", "auto"]) -> str:
    """The p-value method used: ``requested``, or for ``"auto"`` the stated rule.

    Rule for ``"auto"``: exact when there are at most :data:`EXACT_MAX_N` non-zero
    differences and neither zeros nor tied |d| (the exact null distribution of W
    assumes both away); otherwise asymptotic (normal approximation, tie-corrected
    variance). ``"exact"`` requested with zeros or ties falls back to asymptotic
    too, as scipy does.
    """
    if requested == "asymptotic":
        return "asymptotic"
    d = np.asarray(d, dtype=float)
    nz = d[d != 0]
    clean = nz.size == d.size and np.unique(np.abs(nz)).size == nz.size
    if requested == "exact":
        return "exact" if clean else "asymptotic"
    return "exact" if clean and nz.size <= EXACT_MAX_N else "asymptotic"


def wilcoxon_r(
    a,
    b,
    *,
    p_method: Literal["asymptotic", "exact", "auto"] = "asymptotic",
    correction: bool = False,
) -> PairResult:
    """Wilcoxon signed-rank test of paired samples with effect size r = |Z|/√N.

    Parameters
    ----------
    a, b : array-like of shape (n,)
        Paired observations (one per participant).
    p_method : {"asymptotic", "exact", "auto"}, default="asymptotic"
        How the p-value is computed; ``"auto"`` follows the rule of
        :func:`wilcoxon_p_method` (the method used is in ``p_method`` of the result).
    correction : bool, default=False
        Continuity correction of the normal approximation (applies to Z and,
        with the asymptotic method, to p).

    Returns
    -------
    PairResult
        ``statistic`` T = min(W+, W−); ``effect_size`` r = |Z|/√N with Z from
        ``scipy.stats.wilcoxon(method="asymptotic").zstatistic`` (zero
        differences dropped, as R's ``wilcox.test``) and N the number of pairs
        (zeros included, as rstatix ``wilcox_effsize``); ``rank_diff`` W+ − W−
        (the direction); ``estimate`` the Hodges–Lehmann estimate of a − b.
        NaN when every difference is zero or fewer than 2 pairs remain.

    Notes
    -----
    Z = (T − n'(n'+1)/4) / σ_T with σ_T tie-corrected (n' non-zero pairs).
    r can slightly exceed 1 for tiny N (|Z|max/√N = √(3(N+1)/(2N+1))).
    Unlike ``pingouin.pairwise_tests(effsize="r")`` (a Pearson correlation),
    this is the Rosenthal r of the Wilcoxon test.

    References
    ----------
    Rosenthal R (1991) Meta-analytic procedures for social research, p. 19.
    Tomczak M, Tomczak E (2014) Trends Sport Sci 21(1):19–25.
    """
    a, b = _as_pairs(a, b)
    n = a.size
    d = a - b
    if n < 2 or np.all(d == 0):
        return PairResult(math.nan, math.nan, math.nan, n, hodges_lehmann(d), rank_diff=0.0)
    asym = sps.wilcoxon(a, b, method="asymptotic", correction=correction)
    z = float(asym.zstatistic)
    used = wilcoxon_p_method(d, p_method)
    if used == "asymptotic":
        p = float(asym.pvalue)
    else:
        p = float(sps.wilcoxon(a, b, method="exact").pvalue)
    w_plus, w_minus = signed_rank_sums(d)
    return PairResult(
        statistic=float(asym.statistic), p=p, effect_size=abs(z) / math.sqrt(n), n=n,
        estimate=hodges_lehmann(d), rank_diff=w_plus - w_minus, p_method=used,
    )


def wilcoxon_r_batch(d: np.ndarray) -> np.ndarray:
    """r = |Z|/√N of many samples of differences at once (no continuity correction).

    Parameters
    ----------
    d : ndarray of shape (n_samples, n)
        One sample of paired differences per row.

    Returns
    -------
    r : ndarray of shape (n_samples,)
        As :func:`wilcoxon_r`'s ``effect_size`` for each row (NaN where every
        difference is zero).

    Notes
    -----
    Zeros tie at the lowest |d|, so a non-zero difference's rank among the
    non-zero ones is its average rank among all minus the number of zeros.
    The tie correction Σ(t³ − t)/48 is Σ_i (t_i² − 1)/48 over the non-zero
    elements, t_i the size of element i's tie group.
    """
    d = np.asarray(d, dtype=float)
    n = d.shape[1]
    absd = np.abs(d)
    zero = d == 0
    n0 = zero.sum(axis=1)
    nn = (n - n0).astype(float)
    ranks = sps.rankdata(absd, axis=1) - n0[:, None]
    w_plus = np.where(d > 0, ranks, 0.0).sum(axis=1)
    group = (absd[:, :, None] == absd[:, None, :]).sum(axis=2)
    ties = np.where(zero, 0.0, group.astype(float) ** 2 - 1.0).sum(axis=1)
    mean = nn * (nn + 1) / 4.0
    var = nn * (nn + 1) * (2 * nn + 1) / 24.0 - ties / 48.0
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (w_plus - mean) / np.sqrt(var)
    z = np.where(var > 0, z, np.nan)
    return np.abs(z) / math.sqrt(n)


def bootstrap_r_ci(
    d,
    *,
    rng: np.random.Generator,
    n_boot: int = 2000,
    level: float = 0.95,
    parametric: bool = False,
) -> tuple[float, float]:
    """Percentile-bootstrap interval of r, resampling participants (pairs) with replacement.

    Parameters
    ----------
    d : array-like of shape (n,)
        Paired differences a − b.
    rng : numpy.random.Generator
        Seeded generator (same seed → same interval).
    n_boot : int, default=2000
    level : float, default=0.95
    parametric : bool, default=False
        Interval of the paired-t r = √(t²/(t²+df)) instead of the Wilcoxon r.

    Returns
    -------
    (low, high) : (float, float)
        NaN when fewer than 3 pairs or no replicate gives a finite r.

    References
    ----------
    Efron B, Tibshirani RJ (1993) An Introduction to the Bootstrap, ch. 13.
    """
    d = np.asarray(d, dtype=float)
    d = d[np.isfinite(d)]
    if d.size < 3:
        return math.nan, math.nan
    idx = rng.integers(0, d.size, size=(n_boot, d.size))
    sample = d[idx]
    if parametric:
        sd = sample.std(axis=1, ddof=1)
        df = d.size - 1.0
        with np.errstate(invalid="ignore", divide="ignore"):
            t = sample.mean(axis=1) / (sd / math.sqrt(d.size))
            r = np.where(sd > 0, np.sqrt(t * t / (t * t + df)), np.nan)
    else:
        r = wilcoxon_r_batch(sample)
    return percentile_interval(r, level)


def percentile_interval(replicates: np.ndarray, level: float) -> tuple[float, float]:
    """Percentile bootstrap interval of the finite ``replicates`` (NaN, NaN if none)."""
    finite = replicates[np.isfinite(replicates)]
    if finite.size == 0:
        return math.nan, math.nan
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(finite, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def paired_t(a, b) -> PairResult:
    """Paired t-test with effect size r = √(t² / (t² + df)).

    Parameters
    ----------
    a, b : array-like of shape (n,)
        Paired observations.

    Returns
    -------
    PairResult
        ``statistic`` t of a − b (``scipy.stats.ttest_rel``), ``df`` = n − 1,
        ``effect_size`` r = √(t²/(t²+df)) (Rosenthal 1991), on the same scale as
        the Wilcoxon r so that the same labels apply; NaN when the
        differences are constant.
    """
    a, b = _as_pairs(a, b)
    n = a.size
    d = a - b
    if n < 2 or np.ptp(d) == 0:
        return PairResult(math.nan, math.nan, math.nan, n,
                          float(np.mean(d)) if n else math.nan, n - 1.0, p_method="t")
    res = sps.ttest_rel(a, b)
    t = float(res.statistic)
    df = float(n - 1)
    return PairResult(statistic=t, p=float(res.pvalue), effect_size=math.sqrt(t * t / (t * t + df)),
                      n=n, estimate=float(np.mean(d)), df=df, rank_diff=t, p_method="t")


def bh_adjust(p) -> np.ndarray:
    """Benjamini–Hochberg adjusted p-values; NaN entries are left out of the family.

    Parameters
    ----------
    p : array-like of shape (m,)
        Unadjusted p-values.

    Returns
    -------
    ndarray of shape (m,)
        p_adj(i) = min over j ≥ i of m·p_(j)/j, capped at 1 (``statsmodels``
        ``multipletests(method="fdr_bh")``, as R's ``p.adjust(method="BH")``);
        m counts the finite p only.

    References
    ----------
    Benjamini Y, Hochberg Y (1995) J R Stat Soc B 57(1):289–300.
    """
    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.isfinite(p)
    if ok.any():
        out[ok] = multipletests(p[ok], method="fdr_bh")[1]
    return out


def effect_size_label(value: float, thresholds: tuple[float, float, float]) -> str:
    """"negligible", "small", "medium" or "large"; "" for NaN.

    Parameters
    ----------
    value : float
        An effect size (r, Kendall's W or partial η²); its absolute value is used.
    thresholds : tuple of 3 floats
        Lower bounds of small, medium and large.
    """
    if not np.isfinite(value):
        return ""
    v = abs(value)
    if v >= thresholds[2]:
        return "large"
    if v >= thresholds[1]:
        return "medium"
    if v >= thresholds[0]:
        return "small"
    return "negligible"
