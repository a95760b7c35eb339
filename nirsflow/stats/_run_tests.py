"""Every group test of the paper for every measure and ROI, as one tidy table (paper IV-D, V).

For each (measure, ROI):

1. the 3 × 4 repeated-measures ANOVA modality × delay (GG-corrected p, partial η²);
2. per delay: Shapiro–Wilk in each modality cell; the omnibus test across
   modalities (Friedman with Kendall's W, or a one-way RM-ANOVA on the
   parametric path); the pairwise tests of the three modality pairs
   (Wilcoxon signed-rank with r = |Z|/√N, or paired t), BH-adjusted over
   the pairs of that delay. Normality (``auto``) is judged by Shapiro–Wilk
   on each pair's paired differences, not on the raw cells; pairwise rows
   after a non-significant omnibus test are flagged (``after_ns_omnibus``);
   r and W get seeded percentile-bootstrap 95 % intervals (participants
   resampled; the seed is :data:`BOOTSTRAP_SEED` and the test's name).

Participants missing a cell a test needs are dropped from that test, with a
warning naming them.
"""

from __future__ import annotations

import itertools
import logging
import math
import zlib
from typing import assert_never

import numpy as np
import pandas as pd

from ..config.design import PAPER_DESIGN, DesignConfig
from ..config.stats import StatsConfig
from ._design import (
    TESTS_COLUMNS,
    check_measures,
    complete_rows,
    complete_wide,
    modalities_present,
)
from ._omnibus import bootstrap_w_ci, friedman, rm_anova, shapiro_differences
from ._pairwise import bh_adjust, bootstrap_r_ci, effect_size_label, paired_t, wilcoxon_r

logger = logging.getLogger(__name__)

__all__ = ["BOOTSTRAP_N", "BOOTSTRAP_SEED", "run_tests"]

#: Bootstrap replicates and base seed of the r and W intervals.
BOOTSTRAP_N = 2000
BOOTSTRAP_SEED = 20260105


def _boot_rng(*key) -> np.random.Generator:
    """Generator seeded by :data:`BOOTSTRAP_SEED` and a test's name (same test → same bytes)."""
    tag = zlib.crc32("|".join(str(k) for k in key).encode())
    return np.random.default_rng(np.random.SeedSequence([BOOTSTRAP_SEED, tag]))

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
    row.update(measure=measure, roi=roi, delay=delay, test=test, a="", b="", label="", choice="",
               p_method="", after_ns_omnibus=False)
    row.update(fields)
    return row


def _present(g: pd.DataFrame, levels) -> list:
    """The compared levels of ``g`` (internal column ``modality``) in ``levels`` order."""
    if levels is None:
        return modalities_present(g)
    have = set(g["modality"])
    known = [lv for lv in levels if lv in have]
    return known + sorted(have - set(known))


def _anova_rows(g: pd.DataFrame, measure: str, roi: str, config: StatsConfig, *,
                levels=None, two_way: bool = True) -> list[dict]:
    mods = _present(g, levels)
    delays = sorted(set(g["delay"]))
    if not two_way:  # one-factor design: the one-way RM-ANOVA over its levels, always run
        if len(mods) < 2:
            return []
        wide = complete_wide(g, "modality", mods, what=f"{_name(measure, roi)} RM-ANOVA")
        long = wide.stack().rename("value").reset_index()
        (eff,) = rm_anova(long, dv="value", within=["modality"], subject="participant")
        return [_row(measure, roi, math.nan, _ANOVA_NAMES["modality"], statistic=eff.F, p=eff.p,
                     effect_size=eff.np2, n=eff.n, df1=eff.df1, df2=eff.df2, eps=eff.eps,
                     label=effect_size_label(eff.np2, config.np2_thresholds), choice="always")]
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
    gd: pd.DataFrame, measure: str, roi: str, delay: float, config: StatsConfig, *,
    levels=None, where: str | None = None,
) -> list[dict]:
    mods = _present(gd, levels)
    what = f"{_name(measure, roi)} {f'delay {delay:g} s' if where is None else where}".rstrip()
    cells = gd.pivot(index="participant", columns="modality", values="value")
    wide = complete_rows(cells, mods, what=f"{what} omnibus")
    rows = []
    sw_p = []
    for i, j, w, p, n in shapiro_differences(wide[mods].to_numpy()):
        sw_p.append(p)
        rows.append(_row(measure, roi, delay, "shapiro", a=mods[i], b=mods[j], statistic=w, p=p,
                         n=n))
    parametric, reason = _choose(sw_p, config)
    omnibus_p = math.nan

    if len(mods) >= 3:
        if parametric:
            long = wide.stack().rename("value").reset_index()
            (eff,) = rm_anova(long, dv="value", within=["modality"], subject="participant")
            omnibus_p = eff.p
            rows.append(_row(
                measure, roi, delay, "rm_anova_oneway", statistic=eff.F, p=eff.p,
                effect_size=eff.np2, n=len(wide), df1=eff.df1, df2=eff.df2, eps=eff.eps,
                label=effect_size_label(eff.np2, config.np2_thresholds), choice=reason,
                p_method="F",
            ))
        else:
            fr = friedman(wide.to_numpy())
            omnibus_p = fr.p
            lo, hi = bootstrap_w_ci(wide[mods].to_numpy(), rng=_boot_rng(measure, roi, delay),
                                    n_boot=BOOTSTRAP_N)
            rows.append(_row(
                measure, roi, delay, "friedman", statistic=fr.Q, p=fr.p, effect_size=fr.W,
                n=fr.n, df1=float(fr.df),
                label=effect_size_label(fr.W, config.effect_size_thresholds), choice=reason,
                p_method="asymptotic", ci_low=lo, ci_high=hi,
            ))
    # post-hoc tests after an omnibus test that did not reject (or could not be computed)
    after_ns = len(mods) >= 3 and not (np.isfinite(omnibus_p) and omnibus_p < config.alpha)

    pair_rows = []
    for a, b in itertools.combinations(mods, 2):
        pw = complete_rows(cells, [a, b], what=f"{what} {a} vs {b}")
        x, y = pw[a].to_numpy(), pw[b].to_numpy()
        if parametric:
            res, test = paired_t(x, y), "paired_t"
        else:
            res, test = wilcoxon_r(x, y, p_method=config.wilcoxon_p,
                                   correction=config.continuity_correction), "wilcoxon"
        lo, hi = bootstrap_r_ci(x - y, rng=_boot_rng(measure, roi, delay, a, b),
                                n_boot=BOOTSTRAP_N, parametric=parametric)
        pair_rows.append(_row(
            measure, roi, delay, test, a=a, b=b, statistic=res.statistic, p=res.p,
            effect_size=res.effect_size, n=res.n, df1=res.df, estimate=res.estimate,
            label=effect_size_label(res.effect_size, config.effect_size_thresholds),
            choice=reason, rank_diff=res.rank_diff, p_method=res.p_method, ci_low=lo,
            ci_high=hi, after_ns_omnibus=after_ns,
        ))
    match config.fdr:
        case "bh":
            p_adj = bh_adjust([r["p"] for r in pair_rows])
        case _:
            assert_never(config.fdr)
    for r, q in zip(pair_rows, p_adj):
        r["p_adj"] = float(q)
    return rows + pair_rows


def run_tests(measures: pd.DataFrame, config: StatsConfig | None = None,
              design: DesignConfig | None = None) -> pd.DataFrame:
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
    design : DesignConfig, optional
        The within-subject factors (default the paper's modality × delay).
        Below, "modality" stands for the design's first factor (the one
        compared pairwise) and "delay" for its second; ``tests.csv`` names
        them as the design does (column ``delay`` → the second factor's
        name; ``rm_anova:modality`` → ``rm_anova:<first>``). A one-factor
        design has no such column: its one-way RM-ANOVA row
        (``rm_anova:<factor>``), Shapiro rows, omnibus row and pairs are
        computed once.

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
            (3 × 4 RM-ANOVA), ``shapiro`` (the paired differences of one pair), ``friedman`` or
            ``rm_anova_oneway`` (omnibus across modalities at one delay),
            ``wilcoxon`` or ``paired_t`` (one pair of modalities).
        ``a``, ``b``
            The two modalities of a pairwise test, or of the paired
            differences a − b a Shapiro row tests; "" for omnibus tests.
        ``statistic``
            F (RM-ANOVA), Shapiro W (of the paired differences), Friedman χ² (Q),
            Wilcoxon T = min(W+, W−), or t.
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
            Pairwise rows: Hodges–Lehmann estimate (Wilcoxon) or mean (t) of a − b.
        ``label``
            negligible / small / medium / large (r and W at
            ``config.effect_size_thresholds``, η² at ``config.np2_thresholds``).
        ``choice``
            Why this test was run: ``always`` (RM-ANOVA), ``config`` (forced by
            ``config.tests``), ``auto:normal``, ``auto:non-normal`` or
            ``auto:untestable`` (Shapiro–Wilk could not be computed; falls back
            to nonparametric); "" for Shapiro rows.
        ``rank_diff``
            Pairwise rows: W+ − W− (Wilcoxon) or t; its sign is the direction
            of the effect (> 0: a exceeds b).
        ``p_method``
            How p was computed: ``exact`` / ``asymptotic`` (Wilcoxon, rule in
            :func:`~nirsflow.stats.wilcoxon_p_method`), ``t``, ``F``, ``asymptotic`` (Friedman).
        ``ci_low``, ``ci_high``
            Percentile-bootstrap 95 % interval of ``effect_size`` for pairwise
            rows (r) and Friedman rows (W): :data:`BOOTSTRAP_N` resamples of
            the participants, seeded.
        ``after_ns_omnibus``
            Pairwise rows run although the delay's omnibus test did not reject
            at ``config.alpha`` (or could not be computed): a post-hoc test
            the procedure would not run; False elsewhere.

        Rows are ordered by measure, ROI, then the RM-ANOVA rows, then by delay:
        Shapiro rows, the omnibus row and the pairs (egocentric–haptic,
        egocentric–exocentric, haptic–exocentric).

    Raises
    ------
    UserError
        The table breaks the contract (see ``check_measures``).
    """
    config = StatsConfig() if config is None else config
    design = PAPER_DESIGN if design is None else design
    comp, by = design.compared, design.by
    # internal names: the compared factor is "modality", the other "delay" (a float:
    # the level itself, or a named level's position)
    df = check_measures(measures, design).rename(columns={comp.name: "modality"})
    if by is None:
        df["delay"] = 0.0
    else:
        df = df.rename(columns={by.name: "delay"})
        if not by.numeric:
            df["delay"] = df["delay"].map(by.rank).astype(float)

    def where(code: float) -> str:
        if by is None:
            return ""
        return f"{by.name} {by.fmt(by.levels[int(code)] if not by.numeric else code)}"

    levels = None if design == PAPER_DESIGN else list(comp.levels)
    rows: list[dict] = []
    for (measure, roi), g in df.groupby(["measure", "roi"], sort=True):
        rows += _anova_rows(g, measure, roi, config, levels=levels, two_way=by is not None)
        for delay in sorted(set(g["delay"])):
            rows += _delay_rows(g[g["delay"] == delay], measure, roi, float(delay), config,
                                levels=levels,
                                where=None if design == PAPER_DESIGN else where(delay))
    out = pd.DataFrame(rows, columns=list(TESTS_COLUMNS))
    out = out.astype({"delay": float, "statistic": float, "p": float, "p_adj": float,
                      "effect_size": float, "df1": float, "df2": float, "eps": float,
                      "estimate": float, "rank_diff": float, "ci_low": float,
                      "ci_high": float, "after_ns_omnibus": bool})
    out["n"] = out["n"].fillna(0).astype(int)
    if design == PAPER_DESIGN:
        return out
    return _design_names(out, design)


def _design_names(out: pd.DataFrame, design: DesignConfig) -> pd.DataFrame:
    """The internal tests table under the design's names (see :func:`run_tests`)."""
    comp, by = design.compared, design.by
    names = {"rm_anova:modality": f"rm_anova:{comp.name}"}
    if by is not None:
        names |= {"rm_anova:delay": f"rm_anova:{by.name}",
                  "rm_anova:modality*delay": f"rm_anova:{comp.name}*{by.name}"}
    out["test"] = out["test"].replace(names)
    for col in ("a", "b"):
        out[col] = [v if isinstance(v, str) else comp.token(v) for v in out[col]]
    if by is None:
        out = out.drop(columns="delay")
    elif not by.numeric:
        out["delay"] = [by.levels[int(c)] if np.isfinite(c) else "" for c in out["delay"]]
    return out.rename(columns={"delay": by.name} if by is not None else {}).reset_index(drop=True)
