"""Omnibus tests: the 3 × 4 RM-ANOVA, Friedman with Kendall's W, Shapiro–Wilk (paper IV-D, V).

Thin, checked wrappers over pingouin (≥ 0.7.0: older versions compute the
interaction epsilon wrongly in two-way designs with both factors > 2 levels)
and scipy that return plain records, so that the orchestration in
``_run_tests`` never reads library-specific column names.
"""

from __future__ import annotations

import contextlib
import logging
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pingouin as pg
from scipy import stats as sps

from ._pairwise import percentile_interval

logger = logging.getLogger(__name__)

#: Fewest participants for which a repeated-measures ANOVA is computed.
MIN_ANOVA_N = 3

__all__ = [
    "AnovaEffect",
    "FriedmanResult",
    "bootstrap_w_ci",
    "friedman",
    "kendall_w_batch",
    "rm_anova",
    "shapiro",
    "shapiro_differences",
]


@contextlib.contextmanager
def _quiet_pingouin() -> Iterator[None]:
    """Silence pingouin 0.7.0's pandas ≥ 3 deprecation notices and 0/0 warnings."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.filterwarnings("ignore", category=DeprecationWarning, module="pingouin")
        warnings.filterwarnings("ignore", category=FutureWarning, module="pingouin")
        yield


@dataclass(frozen=True)
class AnovaEffect:
    """One effect of a repeated-measures ANOVA.

    Attributes
    ----------
    source : str
        The effect: a factor name, or ``"A * B"`` for the interaction (pingouin's naming).
    F : float
        F statistic.
    df1, df2 : float
        Uncorrected numerator and denominator degrees of freedom.
    p : float
        Greenhouse–Geisser corrected p-value (equal to the uncorrected one when eps = 1).
    p_unc : float
        Uncorrected p-value.
    eps : float
        Greenhouse–Geisser epsilon (1 for a two-level factor).
    np2 : float
        Partial eta squared, SS_effect / (SS_effect + SS_error).
    n : int
        Number of participants.
    """

    source: str
    F: float
    df1: float
    df2: float
    p: float
    p_unc: float
    eps: float
    np2: float
    n: int


@dataclass(frozen=True)
class FriedmanResult:
    """Friedman test of k related samples.

    Attributes
    ----------
    Q : float
        Tie-corrected Friedman chi-squared statistic.
    df : int
        k − 1.
    p : float
        Chi-squared p-value.
    W : float
        Kendall's W = Q / (n (k − 1)), tie-corrected.
    n : int
        Number of participants (blocks).
    """

    Q: float
    df: int
    p: float
    W: float
    n: int


def rm_anova(
    long: pd.DataFrame, *, dv: str, within: list[str], subject: str
) -> list[AnovaEffect]:
    """Repeated-measures ANOVA with Greenhouse–Geisser correction and partial η².

    Parameters
    ----------
    long : DataFrame
        Long format, complete: one row per subject and cell of ``within``.
    dv : str
        Column of the dependent variable.
    within : list of str
        One or two within-subject factors.
    subject : str
        Column identifying participants.

    Returns
    -------
    list of AnovaEffect
        One per effect, in pingouin's order (A, B, A * B). Fewer than
        :data:`MIN_ANOVA_N` participants, no variance, or a design pingouin
        cannot compute gives NaN statistics (with a warning in the last case).

    Notes
    -----
    ``pingouin.rm_anova(..., correction=True, effsize="np2")``; tested against
    pingouin's own documented two-way example (``rm_anova2``).
    """
    n = int(long[subject].nunique())
    two_way = len(within) > 1
    sources = [*within, " * ".join(within)] if two_way else list(within)
    values = long[dv].to_numpy(dtype=float)
    aov = None
    if n >= MIN_ANOVA_N and values.size and np.ptp(values) > 0:
        try:
            with _quiet_pingouin():
                aov = pg.rm_anova(data=long, dv=dv, within=within if two_way else within[0],
                                  subject=subject, correction=True, effsize="np2",
                                  detailed=two_way)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError) as err:
            logger.warning("RM-ANOVA %s not computable (%s); reported as NaN",
                           " × ".join(within), err)
    if aov is None:
        return [AnovaEffect(src, *([math.nan] * 7), n=n) for src in sources]
    effects = []
    for row in aov.to_dict("records"):
        p_unc = float(row["p_unc"])
        p_gg = float(row.get("p_GG_corr", math.nan))
        effects.append(AnovaEffect(
            source=str(row["Source"]), F=float(row["F"]), df1=float(row["ddof1"]),
            df2=float(row["ddof2"]), p=p_gg if np.isfinite(p_gg) else p_unc, p_unc=p_unc,
            eps=float(row.get("eps", math.nan)), np2=float(row["np2"]), n=n,
        ))
    return effects


def friedman(wide) -> FriedmanResult:
    """Friedman rank-sum test with Kendall's W.

    Parameters
    ----------
    wide : array-like of shape (n, k)
        One row per participant, one column per condition, no missing values.

    Returns
    -------
    FriedmanResult
        NaN statistics when every row is constant (no ranks to compare).

    Notes
    -----
    ``scipy.stats.friedmanchisquare`` (tie-corrected, identical to R's
    ``friedman.test`` and ``pingouin.friedman(method="chisq")``);
    W = Q / (n (k − 1)), Kendall's W with the same tie correction (as pingouin).
    """
    x = np.asarray(wide, dtype=float)
    if x.ndim != 2 or x.shape[1] < 3:
        raise ValueError(f"friedman needs an (n, k ≥ 3) array, got shape {x.shape}")
    n, k = x.shape
    if n < 2 or np.all(np.ptp(x, axis=1) == 0):
        return FriedmanResult(math.nan, k - 1, math.nan, math.nan, n)
    res = sps.friedmanchisquare(*x.T)
    q = float(res.statistic)
    return FriedmanResult(Q=q, df=k - 1, p=float(res.pvalue), W=q / (n * (k - 1)), n=n)


def shapiro(x) -> tuple[float, float, int]:
    """Shapiro–Wilk test of one cell.

    Parameters
    ----------
    x : array-like of shape (n,)
        The cell's values (NaN dropped).

    Returns
    -------
    (W, p, n) : (float, float, int)
        ``scipy.stats.shapiro``; W and p are NaN for n < 3 or constant data.
    """
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 3 or np.ptp(x) == 0:
        return math.nan, math.nan, int(x.size)
    res = sps.shapiro(x)
    return float(res.statistic), float(res.pvalue), int(x.size)


def shapiro_differences(wide) -> list[tuple[int, int, float, float, int]]:
    """Shapiro–Wilk of the paired differences of every pair of columns.

    The normality a paired t-test or a one-way RM-ANOVA assumes is that of the
    differences between conditions (equivalently of the ANOVA's residuals),
    not of each condition's raw values (Field 2013, Discovering Statistics,
    §9.6.5; Howell 2013, Statistical Methods for Psychology, §13.1).

    Parameters
    ----------
    wide : array-like of shape (n, k)
        One row per participant, one column per condition.

    Returns
    -------
    list of (i, j, W, p, n)
        One per column pair i < j, the test of column i − column j.
    """
    x = np.asarray(wide, dtype=float)
    out = []
    for i in range(x.shape[1]):
        for j in range(i + 1, x.shape[1]):
            w, p, n = shapiro(x[:, i] - x[:, j])
            out.append((i, j, w, p, n))
    return out


def kendall_w_batch(x: np.ndarray) -> np.ndarray:
    """Kendall's W (tie-corrected, as :func:`friedman`) of many (n, k) samples at once.

    Parameters
    ----------
    x : ndarray of shape (n_samples, n, k)

    Returns
    -------
    W : ndarray of shape (n_samples,)
        Q / (n (k − 1)) with Q the tie-corrected Friedman statistic
        Q = [12/(n k (k+1)) Σ_j R_j² − 3 n (k+1)] / [1 − Σ(t³ − t)/(n (k³ − k))]
        (Hollander, Wolfe & Chicken 2014, §7.1); NaN where every row is constant.
    """
    x = np.asarray(x, dtype=float)
    _, n, k = x.shape
    ranks = sps.rankdata(x, axis=2)
    rj = ranks.sum(axis=1)
    q_num = 12.0 / (n * k * (k + 1)) * (rj**2).sum(axis=1) - 3.0 * n * (k + 1)
    group = (x[:, :, :, None] == x[:, :, None, :]).sum(axis=3).astype(float)
    ties = (group**2 - 1.0).sum(axis=(1, 2))  # Σ over tie groups of t³ − t
    denom = 1.0 - ties / (n * (k**3 - k))
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q_num / denom
    q = np.where(denom > 0, q, np.nan)
    return q / (n * (k - 1))


def bootstrap_w_ci(
    wide, *, rng: np.random.Generator, n_boot: int = 2000, level: float = 0.95
) -> tuple[float, float]:
    """Percentile-bootstrap interval of Kendall's W, resampling participants (rows).

    Parameters
    ----------
    wide : array-like of shape (n, k)
    rng : numpy.random.Generator
        Seeded generator (same seed → same interval).
    n_boot : int, default=2000
    level : float, default=0.95

    Returns
    -------
    (low, high) : (float, float)
        NaN for fewer than 3 rows or no finite replicate.
    """
    x = np.asarray(wide, dtype=float)
    if x.ndim != 2 or x.shape[0] < 3:
        return math.nan, math.nan
    idx = rng.integers(0, x.shape[0], size=(n_boot, x.shape[0]))
    return percentile_interval(kendall_w_batch(x[idx]), level)
