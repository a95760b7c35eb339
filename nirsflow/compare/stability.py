"""How stable each verdict is: participants bootstrapped, and across study seeds.

A verdict from one simulated study of n participants can flip with another
draw of the same population. Two measures of that:

- :func:`bootstrap_stability`: resample the participants with replacement
  (``n_boot`` times, seeded), recompute the tests each claim needs from the
  resampled ``measures`` (per delay: Friedman with Kendall's W and the three
  Wilcoxon signed-rank contrasts, BH-adjusted — the paper's nonparametric
  path; for ``delay_effect`` the 3 × 4 RM-ANOVA), judge the claim again, and
  report the share of replicates giving the observed verdict and the share
  giving *reproduced*. The replicates carry no bootstrap intervals of their
  own, so the size part of a verdict is left out there: *size differs*
  counts as *reproduced* in these shares (Efron & Tibshirani 1993, ch. 6, on
  bootstrap replicates of a decision).
- :func:`seed_stability`: the verdicts of several results folders (the same
  study run with different seeds) side by side, with the share reproduced.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from ..stats import MODALITIES, bh_adjust, friedman, rm_anova, wilcoxon_r
from .paper import PaperValues
from .verdicts import REPRODUCED, SIZE_DIFFERS, evaluate_claim

__all__ = ["bootstrap_stability", "claim_tests", "seed_stability"]


def _outcomes(paper: PaperValues) -> tuple[set[tuple[str, str, float]], set[tuple[str, str]]]:
    """(measure, roi, delay) the per-delay claims need; (measure, roi) of delay effects."""
    per_delay, anova = set(), set()
    for c in paper.claims:
        if c.kind == "delay_effect":
            anova.add((c.measure, c.roi))
        else:
            per_delay.add((c.measure, c.roi, float(c.delay)))
    return per_delay, anova


def claim_tests(measures: pd.DataFrame, paper: PaperValues) -> pd.DataFrame:
    """The tests the claims of ``paper`` read, computed from ``measures`` (no intervals).

    Rows in ``tests.csv`` form (measure, roi, delay, test, a, b, statistic, p,
    p_adj, effect_size, n, df1, df2, estimate, rank_diff); complete cases
    only. ``roi = "*"`` claims take every ROI of their measure.
    """
    per_delay, anova = _outcomes(paper)
    rows = []
    rois_of = measures.groupby("measure")["roi"].unique().to_dict()
    wanted = set()
    for measure, roi, delay in per_delay:
        for r in (rois_of.get(measure, []) if roi == "*" else [roi]):
            wanted.add((measure, r, delay))
    for measure, roi, delay in sorted(wanted):
        g = measures[(measures["measure"] == measure) & (measures["roi"] == roi)
                     & np.isclose(measures["delay"].to_numpy(float), delay)]
        wide = g.pivot_table(index="participant", columns="modality", values="value",
                             aggfunc="first")
        mods = [m for m in MODALITIES if m in wide.columns]
        wide = wide[mods].dropna()
        base = {"measure": measure, "roi": roi, "delay": delay, "a": "", "b": "",
                "p_adj": np.nan, "df1": np.nan, "df2": np.nan, "estimate": np.nan,
                "rank_diff": np.nan}
        if len(mods) >= 3:
            fr = friedman(wide.to_numpy())
            rows.append({**base, "test": "friedman", "statistic": fr.Q, "p": fr.p,
                         "effect_size": fr.W, "n": fr.n, "df1": float(fr.df)})
        pair_rows = []
        for a, b in itertools.combinations(mods, 2):
            res = wilcoxon_r(wide[a].to_numpy(), wide[b].to_numpy())
            pair_rows.append({**base, "test": "wilcoxon", "a": a, "b": b,
                              "statistic": res.statistic, "p": res.p,
                              "effect_size": res.effect_size, "n": res.n,
                              "estimate": res.estimate, "rank_diff": res.rank_diff})
        for r, q in zip(pair_rows, bh_adjust([r["p"] for r in pair_rows])):
            r["p_adj"] = float(q)
        rows += pair_rows
    for measure, roi in sorted(anova):
        g = measures[(measures["measure"] == measure) & (measures["roi"] == roi)]
        wide = g.pivot_table(index="participant", columns=["modality", "delay"],
                             values="value", aggfunc="first").dropna()
        long = wide.stack(["modality", "delay"], future_stack=True).rename("value").reset_index()
        for eff in rm_anova(long, dv="value", within=["modality", "delay"],
                            subject="participant"):
            if eff.source == "delay":
                rows.append({"measure": measure, "roi": roi, "delay": np.nan,
                             "test": "rm_anova:delay", "a": "", "b": "", "statistic": eff.F,
                             "p": eff.p, "p_adj": np.nan, "effect_size": eff.np2, "n": eff.n,
                             "df1": eff.df1, "df2": eff.df2, "estimate": np.nan,
                             "rank_diff": np.nan})
    return pd.DataFrame(rows)


def _resample(measures: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    ids = np.array(sorted(measures["participant"].unique()))
    pick = rng.choice(ids, size=ids.size, replace=True)
    parts = [measures[measures["participant"] == pid].assign(participant=f"{pid}#{k}")
             for k, pid in enumerate(pick)]
    return pd.concat(parts, ignore_index=True)


def _size_free(verdict: str) -> str:
    return REPRODUCED if verdict == SIZE_DIFFERS else verdict


def bootstrap_stability(
    paper: PaperValues,
    measures: pd.DataFrame,
    observed: pd.DataFrame,
    *,
    n_boot: int = 200,
    seed: int = 0,
    progress: bool = False,
) -> pd.DataFrame:
    """Share of participant-bootstrap replicates that keep each claim's verdict.

    Parameters
    ----------
    paper : PaperValues
    measures : DataFrame
        The study's tidy measures.
    observed : DataFrame
        :func:`~nirsflow.compare.verdicts.evaluate_claims` of the study (its ``id``
        and ``verdict``).
    n_boot : int, default=200
    seed : int, default=0
        Seed of the resampling (same seed → same shares).
    progress : bool, default=False

    Returns
    -------
    DataFrame
        ``id``, ``same_verdict`` (share of replicates with the observed verdict,
        size left out), ``reproduced_share``, ``n_boot``.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x424F4F54]))
    obs = {r.id: _size_free(r.verdict) for r in observed.itertuples()}
    same = dict.fromkeys(obs, 0)
    repro = dict.fromkeys(obs, 0)
    for _ in tqdm(range(n_boot), desc="bootstrap", disable=not progress):
        sample = _resample(measures, rng)
        tests = claim_tests(sample, paper)
        for c in paper.claims:
            v = _size_free(evaluate_claim(c, tests, sample, alpha=paper.source.alpha)["verdict"])
            same[c.id] += v == obs[c.id]
            repro[c.id] += v == REPRODUCED
    return pd.DataFrame({"id": list(obs), "same_verdict": [same[k] / n_boot for k in obs],
                         "reproduced_share": [repro[k] / n_boot for k in obs],
                         "n_boot": n_boot})


def seed_stability(verdicts: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Verdicts of several results folders side by side.

    Parameters
    ----------
    verdicts : dict of str to DataFrame
        Label (e.g. the folder) → :func:`evaluate_claims` of that study.

    Returns
    -------
    DataFrame
        ``id``, one column per label with its verdict, ``reproduced_share`` (share
        of folders whose verdict is *reproduced*, size included).
    """
    labels = list(verdicts)
    out = verdicts[labels[0]][["id"]].copy()
    for label in labels:
        out[label] = out["id"].map(verdicts[label].set_index("id")["verdict"])
    out["reproduced_share"] = (out[labels] == REPRODUCED).mean(axis=1)
    return out
