"""Pairwise post-hoc tests, their effect sizes and the BH adjustment (paper IV-D, V).

The paper's post-hoc tests are Wilcoxon signed-rank tests with
Benjamini–Hochberg adjustment and effect size r = |Z|/√N (Rosenthal 1991;
as rstatix ``wilcox_effsize``), labelled small / medium / large at
0.1 / 0.3 / 0.5 (Cohen 1988). The tests themselves are scipy's and
statsmodels'; only r and its label are computed here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests

__all__ = ["PairResult", "bh_adjust", "effect_size_label", "paired_t", "wilcoxon_r"]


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
        Median (Wilcoxon) or mean (t) of the differences a − b: its sign
        gives the direction of the effect.
    df : float
        Degrees of freedom of t; NaN for Wilcoxon.
    """

    statistic: float
    p: float
    effect_size: float
    n: int
    estimate: float
    df: float = math.nan


def _as_pairs(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"a and b must be 1-D of the same length, got {a.shape} and {b.shape}")
    return a, b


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
        scipy's ``method`` for the p-value.
    correction : bool, default=False
        Continuity correction of the normal approximation (applies to Z and,
        with the asymptotic method, to p).

    Returns
    -------
    PairResult
        ``statistic`` T = min(W+, W−); ``effect_size`` r = |Z|/√N with Z from
        ``scipy.stats.wilcoxon(method="asymptotic").zstatistic`` (zero
        differences dropped, as R's ``wilcox.test``) and N the number of pairs
        (zeros included, as rstatix ``wilcox_effsize``). NaN when every
        difference is zero or fewer than 2 pairs remain.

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
        return PairResult(math.nan, math.nan, math.nan, n, float(np.median(d)) if n else math.nan)
    asym = sps.wilcoxon(a, b, method="asymptotic", correction=correction)
    z = float(asym.zstatistic)
    if p_method == "asymptotic":
        p = float(asym.pvalue)
    else:
        p = float(sps.wilcoxon(a, b, method=p_method, correction=correction).pvalue)
    return PairResult(
        statistic=float(asym.statistic), p=p, effect_size=abs(z) / math.sqrt(n), n=n,
        estimate=float(np.median(d)),
    )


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
                          float(np.mean(d)) if n else math.nan, n - 1.0)
    res = sps.ttest_rel(a, b)
    t = float(res.statistic)
    df = float(n - 1)
    return PairResult(statistic=t, p=float(res.pvalue), effect_size=math.sqrt(t * t / (t * t + df)),
                      n=n, estimate=float(np.mean(d)), df=df)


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
