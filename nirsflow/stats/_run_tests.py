"""Every group test of the paper for every measure and ROI, as one tidy table (paper IV-D, V).

For each (measure, ROI):

1. the 3 × 4 repeated-measures ANOVA modality × delay (GG-corrected p, partial η²);
2. per delay: Shapiro–Wilk in each modality cell; the omnibus test across
   modalities (Friedman with Kendall's W, or a one-way RM-ANOVA on the
   parametric path); the pairwise tests of the three modality pairs
   (Wilcoxon signed-rank with r = |Z|/√N, or paired t), BH-adjusted over
   the pairs of that delay.

Participants missing a cell a test needs are dropped from that test, with a
warning naming them.
"""

from __future__ import annotations

import itertools
import logging
import math
from typing import assert_never

import numpy as np
import pandas as pd

from ..config.stats import StatsConfig
from ._design import (
    TESTS_COLUMNS,
    check_measures,
    complete_rows,
    complete_wide,
    modalities_present,
)
from ._omnibus import friedman, rm_anova, shapiro
from ._pairwise import bh_adjust, effect_size_label, paired_t, wilcoxon_r

logger = logging.getLogger(__name__)

__all__ = ["run_tests"]

#: ``test`` names of the RM-ANOVA rows, by pingouin's effect name.
_ANOVA_NAMES = {
    "modality": "rm_anova:modality",
    "delay": "rm_anova:delay",
    "modality * delay": "rm_anova:modality*delay",
}


def _name(measure: str, roi: str) -> str:
    """``hbo_beta APFC`` or ``rmse_m``: the outcome as warnings name it."""
    return f"{measure} {roi}" if roi else measure


def _row(measure: str, roi: str, delay: float, test: str, **fields) -> dict:
    row = dict.fromkeys(TESTS_COLUMNS, math.nan)
    row.update(measure=measure, roi=roi, delay=delay, test=test, a="", b="", label="", choice="")
    row.update(fields)
    return row


def _anova_rows(g: pd.DataFrame, measure: str, roi: str, config: StatsConfig) -> list[dict]:
    mods = modalities_present(g)
    delays = sorted(set(g["delay"]))
    if len(mods) < 2 or len(delays) < 2:
        return []
    cells = list(itertools.product(mods, delays))
    wide = complete_wide(g, ["modality", "delay"], cells, what=f"{_name(measure, roi)} RM-ANOVA")
    long = wide.stack(["modality", "delay"], future_stack=True).rename("value").reset_index()
    rows = []
    for eff in rm_anova(long, dv="value", within=["modality", "delay"], subject="participant"):
        rows.append(_row(
            measure, roi, math.nan, _ANOVA_NAMES[eff.source], statistic=eff.F, p=eff.p,
            effect_size=eff.np2, n=eff.n, df1=eff.df1, df2=eff.df2, eps=eff.eps,
            label=effect_size_label(eff.np2, config.np2_thresholds), choice="always",
        ))
    return rows


def _choose(shapiro_p: list[float], config: StatsConfig) -> tuple[bool, str]:
    """(parametric?, reason) for one delay, from its cells' Shapiro–Wilk p-values."""
    match config.tests:
        case "nonparametric":
            return False, "config"
        case "parametric":
            return True, "config"
        case "auto":
            if not shapiro_p or not all(np.isfinite(shapiro_p)):
                return False, "auto:untestable"
            if min(shapiro_p) < config.normality_alpha:
                return False, "auto:non-normal"
            return True, "auto:normal"
        case _:
            assert_never(config.tests)


def _delay_rows(
    gd: pd.DataFrame, measure: str, roi: str, delay: float, config: StatsConfig
) -> list[dict]:
    mods = modalities_present(gd)
    what = f"{_name(measure, roi)} delay {delay:g} s"
    cells = gd.pivot(index="participant", columns="modality", values="value")
    wide = complete_rows(cells, mods, what=f"{what} omnibus")
    rows = []
    sw_p = []
    for m in mods:
        w, p, n = shapiro(wide[m].to_numpy())
        sw_p.append(p)
        rows.append(_row(measure, roi, delay, "shapiro", a=m, statistic=w, p=p, n=n))
    parametric, reason = _choose(sw_p, config)

    if len(mods) >= 3:
        if parametric:
            long = wide.stack().rename("value").reset_index()
            (eff,) = rm_anova(long, dv="value", within=["modality"], subject="participant")
            rows.append(_row(
                measure, roi, delay, "rm_anova_oneway", statistic=eff.F, p=eff.p,
                effect_size=eff.np2, n=len(wide), df1=eff.df1, df2=eff.df2, eps=eff.eps,
                label=effect_size_label(eff.np2, config.np2_thresholds), choice=reason,
            ))
        else:
            fr = friedman(wide.to_numpy())
            rows.append(_row(
                measure, roi, delay, "friedman", statistic=fr.Q, p=fr.p, effect_size=fr.W,
                n=fr.n, df1=float(fr.df),
                label=effect_size_label(fr.W, config.effect_size_thresholds), choice=reason,
            ))

    pair_rows = []
    for a, b in itertools.combinations(mods, 2):
        pw = complete_rows(cells, [a, b], what=f"{what} {a} vs {b}")
        x, y = pw[a].to_numpy(), pw[b].to_numpy()
        if parametric:
            res, test = paired_t(x, y), "paired_t"
        else:
            res, test = wilcoxon_r(x, y, p_method=config.wilcoxon_p,
                                   correction=config.continuity_correction), "wilcoxon"
        pair_rows.append(_row(
            measure, roi, delay, test, a=a, b=b, statistic=res.statistic, p=res.p,
            effect_size=res.effect_size, n=res.n, df1=res.df, estimate=res.estimate,
            label=effect_size_label(res.effect_size, config.effect_size_thresholds),
            choice=reason,
        ))
    match config.fdr:
        case "bh":
            p_adj = bh_adjust([r["p"] for r in pair_rows])
        case _:
            assert_never(config.fdr)
    for r, q in zip(pair_rows, p_adj):
        r["p_adj"] = float(q)
    return rows + pair_rows


def run_tests(measures: pd.DataFrame, config: StatsConfig | None = None) -> pd.DataFrame:
    """Run the paper's group statistics on a tidy measures table.

    Parameters
    ----------
    measures : DataFrame
        Columns participant, modality, delay (s), measure, roi ("" for
        behavioural measures), value; one row per participant and cell. Any
        measures, ROIs, delays and subset of the three modalities.
    config : StatsConfig, optional
        Test choice, alpha, FDR and effect-size labels; defaults to
        ``StatsConfig()`` (the paper's nonparametric post-hoc path).

    Returns
    -------
    DataFrame
        One row per test, columns :data:`~nirsflow.stats.TESTS_COLUMNS`:

        ``measure``, ``roi``
            The outcome tested.
        ``delay``
            Seconds; NaN for the 3 × 4 RM-ANOVA rows.
        ``test``
            ``rm_anova:modality``, ``rm_anova:delay``, ``rm_anova:modality*delay``
            (3 × 4 RM-ANOVA), ``shapiro`` (one modality cell), ``friedman`` or
            ``rm_anova_oneway`` (omnibus across modalities at one delay),
            ``wilcoxon`` or ``paired_t`` (one pair of modalities).
        ``a``, ``b``
            The two modalities of a pairwise test (``a`` the cell of a Shapiro
            row); "" for omnibus tests.
        ``statistic``
            F (RM-ANOVA), Shapiro W, Friedman χ² (Q), Wilcoxon T = min(W+, W−), or t.
        ``p``
            Unadjusted p; Greenhouse–Geisser corrected for RM-ANOVA rows.
        ``p_adj``
            BH-adjusted p over the pairwise tests of one (measure, ROI, delay);
            NaN for the other rows.
        ``effect_size``
            Partial η² (RM-ANOVA), Kendall's W (Friedman), r = |Z|/√N
            (Wilcoxon) or r = √(t²/(t²+df)) (paired t); NaN for Shapiro rows.
        ``n``
            Participants in the test (complete cases).
        ``df1``, ``df2``
            Degrees of freedom: F's (uncorrected; multiply by ``eps`` for the
            GG-corrected ones), χ²'s (df1 = k − 1), t's (df1 = n − 1).
        ``eps``
            Greenhouse–Geisser epsilon of RM-ANOVA rows.
        ``estimate``
            Pairwise rows: median (Wilcoxon) or mean (t) of a − b; its sign is
            the direction of the effect.
        ``label``
            negligible / small / medium / large (r and W at
            ``config.effect_size_thresholds``, η² at ``config.np2_thresholds``).
        ``choice``
            Why this test was run: ``always`` (RM-ANOVA), ``config`` (forced by
            ``config.tests``), ``auto:normal``, ``auto:non-normal`` or
            ``auto:untestable`` (Shapiro–Wilk could not be computed; falls back
            to nonparametric); "" for Shapiro rows.

        Rows are ordered by measure, ROI, then the RM-ANOVA rows, then by delay:
        Shapiro rows, the omnibus row and the pairs (egocentric–haptic,
        egocentric–exocentric, haptic–exocentric).

    Raises
    ------
    UserError
        The table breaks the contract (see ``check_measures``).
    """
    config = StatsConfig() if config is None else config
    df = check_measures(measures)
    rows: list[dict] = []
    for (measure, roi), g in df.groupby(["measure", "roi"], sort=True):
        rows += _anova_rows(g, measure, roi, config)
        for delay in sorted(set(g["delay"])):
            rows += _delay_rows(g[g["delay"] == delay], measure, roi, float(delay), config)
    out = pd.DataFrame(rows, columns=list(TESTS_COLUMNS))
    out = out.astype({"delay": float, "statistic": float, "p": float, "p_adj": float,
                      "effect_size": float, "df1": float, "df2": float, "eps": float,
                      "estimate": float})
    out["n"] = out["n"].fillna(0).astype(int)
    return out
