"""The comparison as markdown, and :func:`compare`: results folder(s) + paper-values file.

Parts: (a) Table I cell by cell (paper mean ± SD | simulated mean ± SD
(ddof = 1) | n | ratio), (b) RMSE, (c) HbO Table II at every delay and ROI,
(d) a verdict for every claim (rules: :mod:`nirsflow.compare.verdicts`), with
its class (stated / implied / derived), its stability under a participant
bootstrap and across the results folders given (seeds), the emergent and the
calibrated claims counted apart, and (e) the paper's own inconsistencies.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from ._format import (
    ABBREV,
    MEASURES,
    PAIRS,
    ROI_ORDER,
    TABLE1_MEASURES,
    _delay,
    _f,
    _md,
    _mean_sd,
    _omnibus_text,
)
from .inconsistencies import paper_inconsistencies
from .paper import Claim, PaperValues, load_paper
from .results import load_results
from .stability import bootstrap_stability, seed_stability
from .verdicts import (
    VERDICTS,
    _pair_text,
    _paper_text,
    evaluate_claims,
    omnibus_row,
    pair_row,
    rmse_comparison,
    table1_comparison,
)

logger = logging.getLogger(__name__)

__all__ = ["TITLE", "compare", "fnirs_tables", "render_markdown"]

#: First line of every comparison (``nirsflow compare --out`` recognises its own files by it).
TITLE = "# Simulated study beside the paper"


def _fnirs_claims(paper: PaperValues, measure: str) -> list[Claim]:
    return [c for c in paper.claims if c.measure == measure and c.delay is not None]


def _covers(c: Claim, roi: str, delay: float) -> bool:
    return c.roi in (roi, "*") and np.isclose(c.delay, delay)


def fnirs_tables(paper: PaperValues, tests: pd.DataFrame, *, measure: str = "hbo_beta",
                 ) -> tuple[list[list[str]], list[list[str]]]:
    """Rows of the main-effect and pairwise tables of part (c), every ROI × delay simulated."""
    claims = _fnirs_claims(paper, measure)
    t = tests[(tests["measure"] == measure) & tests["delay"].notna()]
    rois = sorted(set(t["roi"]), key=lambda r: (ROI_ORDER.index(r) if r in ROI_ORDER else 99, r))
    omni, pairs = [], []
    for roi in rois:
        for d in sorted(set(t.loc[t["roi"] == roi, "delay"])):
            here = [c for c in claims if _covers(c, roi, d)]
            main = [c for c in here if c.kind in ("omnibus", "omnibus_ns")]
            omni.append([roi, _delay(d), _paper_text(main[0]) if main else "—",
                         _omnibus_text(omnibus_row(tests, measure, roi, d)),
                         ", ".join(c.id for c in main)])
            for m1, m2 in PAIRS:
                said = [c for c in here if (c.kind == "pair" and {c.lower, c.higher} == {m1, m2})
                        or (c.kind == "none_significant"
                            and (c.pairs is None or (m1, m2) in c.pairs
                                 or (m2, m1) in c.pairs))]
                ptext = "; ".join(_paper_text(c) + (" (implied)" if c.implied else "")
                                  for c in said) or "—"
                row = pair_row(tests, measure, roi, d, m1, m2)
                pairs.append([roi, _delay(d), f"{ABBREV[m1]}–{ABBREV[m2]}", ptext,
                              _pair_text(row) if row is not None else "—",
                              ", ".join(c.id for c in said)])
    return omni, pairs

def _cells_md(df: pd.DataFrame, measure: str) -> str:
    _, pdec, sdec = MEASURES.get(measure, (measure, 3, 3))
    rows = [[_delay(r.delay), r.modality.capitalize(), _mean_sd(r.paper_mean, r.paper_sd, pdec),
             _mean_sd(r.sim_mean, r.sim_sd, sdec), str(r.n), _f(r.ratio, 2)]
            for r in df.itertuples()]
    return _md(["Delay", "Modality", "Paper", "Simulated", "n", "Ratio sim/paper"], rows)


def _claims_md(verdicts: pd.DataFrame) -> str:
    rows = [[r.id, r.claim, r.paper, r.simulated, r.verdict] for r in verdicts.itertuples()]
    return _md(["Claim", "Where", "Paper", "Simulated", "Verdict"], rows)


def _summary(verdicts: pd.DataFrame) -> str:
    counts = verdicts["verdict"].value_counts()
    return ", ".join(f"{int(counts.get(v, 0))} {v}" for v in VERDICTS) + f" of {len(verdicts)}"


def render_markdown(paper: PaperValues, measures: pd.DataFrame, tests: pd.DataFrame, *,
                    results_label: str, paper_label: str, calibrated: Sequence[str] = (),
                    stability: pd.DataFrame | None = None,
                    seeds: pd.DataFrame | None = None) -> str:
    """The whole comparison as markdown (see the module docstring).

    ``calibrated`` names the measures whose modality effects the simulator sets
    by hand (their claims are counted apart from the emergent ones);
    ``stability`` is :func:`~nirsflow.compare.stability.bootstrap_stability`,
    ``seeds`` :func:`~nirsflow.compare.stability.seed_stability` (both optional).
    """
    verdicts = evaluate_claims(paper, tests, measures)
    part = ["A" if c.measure in TABLE1_MEASURES else "B" if c.measure == "rmse_m" else "C"
            for c in paper.claims]
    in_part = {k: verdicts[[x == k for x in part]] for k in "ABC"}
    n_sim = measures["participant"].nunique()
    out = [
        TITLE,
        "",
        f"Simulated: `{results_label}` ({n_sim} participants). Paper: `{paper_label}` "
        f"(section V, N = {paper.source.participants}). α = {paper.source.alpha:g}; paper p of "
        "pairwise contrasts are BH-adjusted and set beside the simulated p_adj. Simulated "
        "values are mean ± SD (ddof = 1) over participants; the ratio is simulated mean / "
        "paper mean; r and W are given with their bootstrap 95 % intervals where the results "
        "hold them. Verdict rules: `nirsflow.compare.verdicts`.",
        "",
        "## (a) Table I: behaviour (V-A)",
        "",
    ]
    t1 = table1_comparison(measures, paper)
    for k in TABLE1_MEASURES:
        out += [f"### {MEASURES[k][0]}", "", _cells_md(t1[t1["measure"] == k], k), ""]
    out += ["### Statements of V-A", "", _claims_md(in_part["A"]), "",
            "## (b) Trajectory deviation, RMSE (V-B, Fig. 4)", "",
            "The paper prints RMSE values only at 1.0 s.", "",
            _cells_md(rmse_comparison(measures, paper), "rmse_m"), "",
            "### Statements of V-B", "", _claims_md(in_part["B"]), "",
            "## (c) HbO activation, Table II at every delay (V-C)", ""]
    omni, pairs = fnirs_tables(paper, tests)
    if omni:
        out += ["### Main effect of modality (Friedman)", "",
                _md(["ROI", "Delay", "Paper", "Simulated", "Claim"], omni), "",
                "### Pairwise contrasts (Wilcoxon, BH-FDR per delay)", "",
                _md(["ROI", "Delay", "Pair", "Paper", "Simulated", "Claim"], pairs), ""]
    else:
        out += ["The results hold no HbO tests.", ""]
    out += ["### Statements of V-C", "", _claims_md(in_part["C"]), "",
            "## (d) Verdicts", ""]
    v = verdicts.copy()
    v["origin"] = ["calibrated" if m in set(calibrated) else "emergent"
                   for m in (c.measure for c in paper.claims)]
    header = ["Claim", "Section", "Class", "Origin", "Where", "Paper", "n", "Verdict"]
    if stability is not None:
        v = v.merge(stability, on="id", how="left")
        header += ["Same verdict (bootstrap)", "Reproduced (bootstrap)"]
    rows = []
    for _, r in v.iterrows():
        row = [r["id"], r["section"], r["class"], r["origin"], r["claim"], r["paper"],
               "—" if not np.isfinite(r["n"]) else str(int(r["n"])), r["verdict"]]
        if stability is not None:
            row += [_f(r["same_verdict"], 2), _f(r["reproduced_share"], 2)]
        rows.append(row)
    out += [_md(header, rows), ""]
    if stability is not None:
        out += [f"Bootstrap: {int(stability['n_boot'].iloc[0])} resamples of the participants; "
                "the tests are recomputed on each (Friedman + Wilcoxon + BH, RM-ANOVA for delay "
                "effects) and the size part of a verdict is left out there.", ""]
    out += ["Summary (all claims): " + _summary(v) + " claims.", ""]
    for origin in ("emergent", "calibrated"):
        for cls in ("stated", "implied", "derived"):
            sel = v[(v["origin"] == origin) & (v["class"] == cls)]
            if len(sel):
                out.append(f"- {origin}, {cls}: {_summary(sel)}")
    out.append("")
    if calibrated:
        out += ["Calibrated measures (their modality effects are set in the simulator, not "
                f"predicted by it): {', '.join(calibrated)}.", ""]
    if seeds is not None:
        labels = [c for c in seeds.columns if c not in ("id", "reproduced_share")]
        out += ["### Across study seeds", "",
                _md(["Claim", *labels, "Share reproduced"],
                    [[r["id"], *[r[lab] for lab in labels], _f(r["reproduced_share"], 2)]
                     for _, r in seeds.iterrows()]), ""]
    found = paper_inconsistencies(paper)
    if found:
        out += ["## (e) The paper's own inconsistencies", ""]
        out += [f"- {line}" for line in found] + [""]
    return "\n".join(out)


def compare(results: str | Path | Sequence[str | Path], paper_path: str | Path, *,
            calibrated: Sequence[str] = (), n_boot: int = 0, seed: int = 0,
            progress: bool = False) -> str:
    """Read analysed study/studies and a paper-values file; return the comparison markdown.

    Parameters
    ----------
    results : path or sequence of paths
        ``analyse-study`` results folder(s); the first is compared cell by
        cell, all of them (the same study run with different seeds) give the
        across-seed table when there are several.
    paper_path : path
        A paper-values TOML (:mod:`nirsflow.compare.paper`).
    calibrated : sequence of str
        Measures whose effects are calibrated (hand-set) in the simulator.
    n_boot : int, default=0
        Participant-bootstrap replicates of every verdict (0: none).
    seed : int, default=0
        Seed of the bootstrap.
    """
    folders = [results] if isinstance(results, (str, Path)) else list(results)
    paper = load_paper(paper_path)
    measures, tests = load_results(folders[0])
    logger.info("%d measures, %d tests from %s", len(measures), len(tests), folders[0])
    stability = None
    if n_boot > 0:
        stability = bootstrap_stability(paper, measures, evaluate_claims(paper, tests, measures),
                                        n_boot=n_boot, seed=seed, progress=progress)
    seeds = None
    if len(folders) > 1:
        all_v = {}
        for f in folders:
            m, t = load_results(f)
            all_v[str(f)] = evaluate_claims(paper, t, m)
        seeds = seed_stability(all_v)
    return render_markdown(paper, measures, tests, results_label=str(folders[0]),
                           paper_label=str(paper_path), calibrated=calibrated,
                           stability=stability, seeds=seeds)
