"""Verdicts: each claim of a paper against an analysed study's tests.

Verdict rules (α = ``[source] alpha`` of the paper file, 0.05; simulated p of a
pairwise test is its BH-adjusted ``p_adj``, of a main effect its ``p``). A
verdict needs direction, significance and size:

- ``pair`` (paper: ``lower`` < ``higher``, significant). The simulated direction
  is the sign of the signed ranks W+ − W− (``rank_diff``; t for a paired t),
  turned to lower − higher — never the median difference. *reproduced*: same
  direction, p_adj < α, and the paper's r (where printed) inside the simulated
  r's bootstrap 95 % interval (``ci_low``–``ci_high``); *size differs*: same
  direction and significant, the paper's r outside that interval; *direction
  only*: same direction, p_adj ≥ α; *not reproduced*: opposite direction or no
  difference (W+ = W−), significant or not.
- ``omnibus`` (significant main effect of modality at a delay): *reproduced* if
  the simulated Friedman (or one-way RM-ANOVA) p < α and the paper's W (where
  printed) inside the simulated W's interval; *size differs* if p < α but W
  outside; else *not reproduced*.
- ``omnibus_ns`` (main effect not significant): *reproduced* if p ≥ α, else
  *not reproduced*.
- ``none_significant`` (no contrast significant, "all p_adj > 0.05"):
  *reproduced* if every named simulated contrast (every ROI for ``roi = "*"``)
  has p_adj ≥ α, else *not reproduced*, naming the significant ones. With few
  participants nothing can reach significance, so these verdicts mean little
  below about 10: the verdict table gives n.
- ``delay_effect`` (measure rises or falls with delay): the direction holds when
  every modality's mean at the largest delay lies above (``increase``) or below
  (``decrease``) its mean at the smallest; *reproduced*: direction holds and the
  3 × 4 RM-ANOVA delay effect has p < α; *direction only*: it holds, p ≥ α;
  *not reproduced*: it does not hold.
- *not tested*: the simulated results hold no test for that measure, ROI and delay.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..stats import MODALITIES
from ._format import (
    ABBREV,
    MEASURES,
    PAIRS,
    ROI_ORDER,
    TABLE1_MEASURES,
    _delay,
    _f,
    _omnibus_text,
    _p,
)
from .paper import Claim, PaperValues

__all__ = ["DIRECTION_ONLY", "NOT_REPRODUCED", "NOT_TESTED", "REPRODUCED", "SIZE_DIFFERS",
           "VERDICTS", "cell_comparison", "direction", "evaluate_claim", "evaluate_claims",
           "omnibus_row", "pair_row", "rmse_comparison", "size_check", "table1_comparison"]

OMNIBUS_TESTS = ("friedman", "rm_anova_oneway")
PAIR_TESTS = ("wilcoxon", "paired_t")
REPRODUCED, SIZE_DIFFERS, DIRECTION_ONLY, NOT_REPRODUCED, NOT_TESTED = (
    "reproduced", "size differs", "direction only", "not reproduced", "not tested")
VERDICTS = (REPRODUCED, SIZE_DIFFERS, DIRECTION_ONLY, NOT_REPRODUCED, NOT_TESTED)


def _at(tests: pd.DataFrame, measure: str, roi: str, delay: float | None) -> pd.DataFrame:
    sel = (tests["measure"] == measure) & (tests["roi"] == roi)
    if delay is None:
        sel &= tests["delay"].isna()
    else:
        sel &= np.isclose(tests["delay"].to_numpy(dtype=float), delay, atol=1e-9)
    return tests[sel]


def omnibus_row(tests: pd.DataFrame, measure: str, roi: str, delay: float) -> pd.Series | None:
    """The simulated main-effect test of modality at one delay, or None."""
    t = _at(tests, measure, roi, delay)
    t = t[t["test"].isin(OMNIBUS_TESTS)]
    return t.iloc[0] if len(t) else None


def pair_row(tests: pd.DataFrame, measure: str, roi: str, delay: float,
             m1: str, m2: str) -> pd.Series | None:
    """The simulated pairwise test of ``m1`` and ``m2`` (either order), or None."""
    t = _at(tests, measure, roi, delay)
    t = t[t["test"].isin(PAIR_TESTS) & (((t["a"] == m1) & (t["b"] == m2))
                                        | ((t["a"] == m2) & (t["b"] == m1)))]
    return t.iloc[0] if len(t) else None


def direction(row: pd.Series) -> float:
    """Sign of a − b of a pairwise test: from ``rank_diff`` (W+ − W−, or t) when the
    results have it, else from ``estimate`` (results of older analyses); NaN when unknown."""
    for col in ("rank_diff", "estimate"):
        if col in row.index:
            v = float(row[col]) if row[col] is not None else np.nan
            if np.isfinite(v):
                return float(np.sign(v))
    return np.nan


def _lower_minus_higher(row: pd.Series, lower: str) -> float:
    d = direction(row)
    return d if row["a"] == lower else -d


def _ci(row: pd.Series) -> tuple[float, float]:
    lo = float(row["ci_low"]) if "ci_low" in row.index else np.nan
    hi = float(row["ci_high"]) if "ci_high" in row.index else np.nan
    return lo, hi


def _pair_text(row: pd.Series) -> str:
    """``Hap < Ego, p_adj = 0.021, r = 0.62 [0.41, 0.78], n = 30`` (the lower first)."""
    d = direction(row)
    a, b = ABBREV.get(row["a"], row["a"]), ABBREV.get(row["b"], row["b"])
    if not np.isfinite(d):
        order = f"{a} ? {b}"
    elif d == 0:
        order = f"{a} = {b}"
    else:
        order = f"{a} < {b}" if d < 0 else f"{b} < {a}"
    n = f", n = {int(row['n'])}" if np.isfinite(row["n"]) else ""
    lo, hi = _ci(row)
    ci = f" [{lo:.3f}, {hi:.3f}]" if np.isfinite(lo) and np.isfinite(hi) else ""
    return f"{order}, p_adj = {_p(row['p_adj'])}, r = {_f(row['effect_size'], 3)}{ci}{n}"


def size_check(paper_value: float | None, row: pd.Series) -> str:
    """``inside`` / ``outside``: the paper's r or W against the simulated 95 % interval;
    ``—`` when either is missing."""
    if paper_value is None or row is None:
        return "—"
    lo, hi = _ci(row)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "—"
    return "inside" if lo <= paper_value <= hi else "outside"


def _cell_stats(measures: pd.DataFrame, measure: str, roi: str, delay: float,
                modality: str) -> tuple[float, float, int]:
    sel = ((measures["measure"] == measure) & (measures["roi"] == roi)
           & np.isclose(measures["delay"].to_numpy(dtype=float), delay, atol=1e-9)
           & (measures["modality"] == modality))
    x = measures.loc[sel, "value"].to_numpy(dtype=float)
    mean = float(x.mean()) if x.size else np.nan
    sd = float(x.std(ddof=1)) if x.size > 1 else np.nan
    return mean, sd, int(x.size)

def cell_comparison(measures: pd.DataFrame, cells: list[tuple[str, float, str, float, float]],
                    ) -> pd.DataFrame:
    """Paper vs simulated mean ± SD for ``cells`` = [(measure, delay, modality, mean, sd)].

    Returns
    -------
    DataFrame
        Columns measure, delay, modality, paper_mean, paper_sd, sim_mean,
        sim_sd (ddof = 1), n, ratio (sim_mean / paper_mean; NaN when the paper's
        mean is 0 or the cell is missing), one row per cell in the order given.
    """
    rows = []
    for measure, delay, modality, pm, psd in cells:
        sm, ssd, n = _cell_stats(measures, measure, "", delay, modality)
        ratio = sm / pm if np.isfinite(pm) and pm != 0 and np.isfinite(sm) else np.nan
        rows.append({"measure": measure, "delay": delay, "modality": modality,
                     "paper_mean": pm, "paper_sd": psd, "sim_mean": sm, "sim_sd": ssd,
                     "n": n, "ratio": ratio})
    return pd.DataFrame(rows)


def table1_comparison(measures: pd.DataFrame, paper: PaperValues) -> pd.DataFrame:
    """Table I cell by cell (12 cells × 3 measures), see :func:`cell_comparison`."""
    cells = [(k, c.delay, c.modality, getattr(c, k).mean, getattr(c, k).sd)
             for k in TABLE1_MEASURES for c in paper.table1.cells]
    return cell_comparison(measures, cells)


def rmse_comparison(measures: pd.DataFrame, paper: PaperValues) -> pd.DataFrame:
    """RMSE at every simulated delay × modality, with the paper's cells where it has them."""
    given = {(round(c.delay, 6), c.modality): (c.mean, c.sd) for c in paper.rmse.cells}
    sub = measures[measures["measure"] == "rmse_m"]
    delays = sorted(set(sub["delay"]) | {d for d, _ in given})
    cells = [("rmse_m", d, m, *given.get((round(d, 6), m), (np.nan, np.nan)))
             for d in delays for m in MODALITIES]
    return cell_comparison(measures, cells)

def _paper_text(c: Claim) -> str:
    if c.kind == "pair":
        r = f", r = {c.r:.3f}" if c.r is not None else ""
        return f"{ABBREV[c.lower]} < {ABBREV[c.higher]}, p = {_p(c.p)}{r}"
    if c.kind in ("omnibus", "omnibus_ns"):
        parts = ["significant" if c.kind == "omnibus" else "not significant"]
        if c.statistic is not None:
            parts.append(f"χ²({c.df if c.df is not None else 2}) = {c.statistic:.2f}")
        if c.p is not None:
            parts.append(f"p = {_p(c.p)}")
        if c.effect_size is not None:
            parts.append(f"W = {c.effect_size:.3f}")
        return ", ".join(parts)
    if c.kind == "none_significant":
        return "all p_adj > 0.05" + (f" (p ≥ {_p(c.p)})" if c.p is not None else "")
    return f"{c.direction}s with delay"


def _claim_label(c: Claim) -> str:
    title = MEASURES.get(c.measure, (c.measure,))[0]
    where = f"{c.roi} " if c.roi not in ("", "*") else ("every ROI " if c.roi == "*" else "")
    at = f", {_delay(c.delay)}" if c.delay is not None else ""
    return f"{where}{title}{at}" + (" (implied)" if c.implied else "")


def _verdict_pair(c: Claim, tests: pd.DataFrame, alpha: float) -> tuple[str, str, float]:
    row = pair_row(tests, c.measure, c.roi, c.delay, c.lower, c.higher)
    if row is None:
        return NOT_TESTED, "no such test", np.nan
    d, p = _lower_minus_higher(row, c.lower), float(row["p_adj"])
    if not np.isfinite(d):
        return NOT_TESTED, "no estimate (degenerate test)", row["n"]
    sig = np.isfinite(p) and p < alpha
    size = size_check(c.r, row)
    if d < 0:
        verdict = (SIZE_DIFFERS if size == "outside" else REPRODUCED) if sig else DIRECTION_ONLY
    else:
        verdict = NOT_REPRODUCED
    note = " (reversed)" if d > 0 else (" (no difference)" if d == 0 else "")
    if size != "—":
        note += f"; paper r {size} the 95 % CI"
    return verdict, _pair_text(row) + note, row["n"]


def _verdict_omnibus(c: Claim, tests: pd.DataFrame, alpha: float) -> tuple[str, str, float]:
    row = omnibus_row(tests, c.measure, c.roi, c.delay)
    if row is None or not np.isfinite(row["p"]):
        return NOT_TESTED, "no such test", np.nan
    sig = row["p"] < alpha
    ok = sig if c.kind == "omnibus" else not sig
    text = _omnibus_text(row)
    lo, hi = _ci(row)
    if np.isfinite(lo) and np.isfinite(hi):
        text += f", W 95 % CI [{lo:.3f}, {hi:.3f}]"
    size = size_check(c.effect_size, row) if c.kind == "omnibus" else "—"
    if size != "—":
        text += f"; paper W {size}"
    verdict = (SIZE_DIFFERS if size == "outside" else REPRODUCED) if ok else NOT_REPRODUCED
    return verdict, text, row["n"]


def _rois(tests: pd.DataFrame, c: Claim) -> list[str]:
    if c.roi != "*":
        return [c.roi]
    found = set(tests.loc[tests["measure"] == c.measure, "roi"])
    return sorted(found, key=lambda r: (ROI_ORDER.index(r) if r in ROI_ORDER else 99, r))


def _verdict_none(c: Claim, tests: pd.DataFrame, alpha: float) -> tuple[str, str, float]:
    rows = [(roi, r) for roi in _rois(tests, c) for m1, m2 in (c.pairs or PAIRS)
            if (r := pair_row(tests, c.measure, roi, c.delay, m1, m2)) is not None
            and np.isfinite(r["p_adj"])]
    if not rows:
        return NOT_TESTED, "no such test", np.nan
    sig = [(roi, r) for roi, r in rows if r["p_adj"] < alpha]
    n = max(r["n"] for _, r in rows)
    if sig:
        text = "; ".join(f"{roi + ' ' if roi else ''}{_pair_text(r)}" for roi, r in sig)
        return NOT_REPRODUCED, f"significant: {text}", n
    low = min(r["p_adj"] for _, r in rows)
    tests_n = f"{len(rows)} test" + ("s" if len(rows) > 1 else "")
    return REPRODUCED, f"none significant, min p_adj = {_p(low)} ({tests_n})", n


def _verdict_delay(c: Claim, tests: pd.DataFrame, measures: pd.DataFrame,
                   alpha: float) -> tuple[str, str, float]:
    sub = measures[(measures["measure"] == c.measure) & (measures["roi"] == c.roi)]
    if sub.empty:
        return NOT_TESTED, "measure absent", np.nan
    lo, hi = float(sub["delay"].min()), float(sub["delay"].max())
    diffs = {m: _cell_stats(measures, c.measure, c.roi, hi, m)[0]
             - _cell_stats(measures, c.measure, c.roi, lo, m)[0] for m in MODALITIES}
    diffs = {m: v for m, v in diffs.items() if np.isfinite(v)}
    sign = 1 if c.direction == "increase" else -1
    holds = bool(diffs) and all(sign * v > 0 for v in diffs.values())
    t = _at(tests, c.measure, c.roi, None)
    t = t[t["test"] == "rm_anova:delay"]
    p = float(t.iloc[0]["p"]) if len(t) else np.nan
    dec = MEASURES.get(c.measure, ("", 3, 3))[2]
    text = (f"RM-ANOVA delay p = {_p(p)}; {_delay(hi)} − {_delay(lo)}: "
            + ", ".join(f"{ABBREV[m]} {v:+.{dec}f}" for m, v in diffs.items()))
    n = float(t.iloc[0]["n"]) if len(t) else np.nan
    if not holds:
        return NOT_REPRODUCED, text, n
    return (REPRODUCED if np.isfinite(p) and p < alpha else DIRECTION_ONLY), text, n


def evaluate_claim(claim: Claim, tests: pd.DataFrame, measures: pd.DataFrame,
                   *, alpha: float = 0.05) -> dict:
    """Verdict of one claim against the simulated tests (rules in the module docstring).

    Returns
    -------
    dict
        id, section, claim (what and where), paper (the paper's numbers),
        simulated (the simulated test), n (participants in it), verdict.
    """
    if claim.kind == "pair":
        verdict, sim, n = _verdict_pair(claim, tests, alpha)
    elif claim.kind in ("omnibus", "omnibus_ns"):
        verdict, sim, n = _verdict_omnibus(claim, tests, alpha)
    elif claim.kind == "none_significant":
        verdict, sim, n = _verdict_none(claim, tests, alpha)
    else:
        verdict, sim, n = _verdict_delay(claim, tests, measures, alpha)
    return {"id": claim.id, "section": claim.section, "class": claim.claim_class,
            "claim": _claim_label(claim), "paper": _paper_text(claim), "simulated": sim, "n": n,
            "verdict": verdict}


def evaluate_claims(paper: PaperValues, tests: pd.DataFrame,
                    measures: pd.DataFrame) -> pd.DataFrame:
    """:func:`evaluate_claim` for every claim of ``paper``, one row each, in file order."""
    return pd.DataFrame([evaluate_claim(c, tests, measures, alpha=paper.source.alpha)
                         for c in paper.claims],
                        columns=["id", "section", "class", "claim", "paper", "simulated", "n",
                                 "verdict"])

