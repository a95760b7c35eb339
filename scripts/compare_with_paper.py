"""Set an analysed study beside the paper's Table I, Fig. 4 (RMSE) and Table II, cell by cell.

::

    .venv/bin/python scripts/compare_with_paper.py RESULTS_DIR \\
        [--paper studies/subsea-davs/paper_values.toml] [--out FILE.md] [-v | -q]

``RESULTS_DIR`` is the ``--out`` folder of ``analyse-study`` (its
``tables/measures.csv`` and ``tables/tests.csv`` are read; a folder holding the
two CSVs directly, like ``studies/quick/expected/``, works too). The paper's
numbers come from ``studies/subsea-davs/paper_values.toml`` (a transcription of
section V, for comparison only). The markdown goes to ``--out`` (written
atomically) or to stdout. It has four parts:

(a) Table I cell by cell: paper mean ± SD | simulated mean ± SD (ddof = 1) | n |
    ratio of the means (simulated / paper), and the V-A statements;
(b) RMSE per delay × modality with the paper's values where V-B gives them
    (1.0 s), and each V-B statement beside the simulated test;
(c) HbO (Table II) at every delay and ROI: paper vs simulated Friedman χ², p, W,
    then every pairwise contrast, paper vs simulated BH p_adj and r;
(d) a verdict for every claim of the paper.

Verdict rules (α = ``[source] alpha`` of the paper file, 0.05; simulated p of a
pairwise test is its BH-adjusted ``p_adj``, of a main effect its ``p``):

- ``pair`` (paper: ``lower`` < ``higher``, significant). The simulated direction
  is the sign of ``estimate`` (median, or for a paired t the mean, of a − b,
  turned to lower − higher). *reproduced*: same direction and p_adj < α;
  *direction only*: same direction, p_adj ≥ α; *not reproduced*: opposite
  direction or no difference (estimate 0), significant or not.
- ``omnibus`` (significant main effect of modality at a delay): *reproduced* if
  the simulated Friedman (or one-way RM-ANOVA) p < α, else *not reproduced*;
  a main effect has no direction.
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

import argparse
import logging
import sys
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
from pydantic import Field, ValidationError, model_validator

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cli._common import OneLineParser, add_verbosity, main_for  # noqa: E402
from nirsflow.config import StrictModel, read_toml  # noqa: E402
from nirsflow.errors import UserError  # noqa: E402
from nirsflow.io._atomic import atomic_write_text  # noqa: E402
from nirsflow.stats import MODALITIES, check_measures  # noqa: E402

logger = logging.getLogger("compare_with_paper")

DEFAULT_PAPER = ROOT / "studies" / "subsea-davs" / "paper_values.toml"
Modality = Literal["egocentric", "haptic", "exocentric"]
ClaimKind = Literal["pair", "omnibus", "omnibus_ns", "none_significant", "delay_effect"]
OMNIBUS_TESTS = ("friedman", "rm_anova_oneway")
PAIR_TESTS = ("wilcoxon", "paired_t")
TESTS_NEEDED = ("measure", "roi", "delay", "test", "a", "b", "statistic", "p", "p_adj",
                "effect_size", "n", "df1", "df2", "estimate")
ABBREV = {"egocentric": "Ego", "haptic": "Hap", "exocentric": "Exo"}
PAIRS = (("egocentric", "haptic"), ("egocentric", "exocentric"), ("haptic", "exocentric"))
ROI_ORDER = ("APFC", "LDLPFC", "RDLPFC")
#: measure → (title, decimals of the paper's values, decimals of the simulated ones)
MEASURES = {
    "completion_time_s": ("Completion time (s)", 2, 2),
    "average_speed_m_s": ("Average speed (m/s)", 3, 3),
    "collision_rate_pct": ("Collision rate (%)", 3, 3),
    "rmse_m": ("RMSE (m)", 2, 3),
    "hbo_beta": ("HbO β", 3, 3),
}
TABLE1_MEASURES = ("completion_time_s", "average_speed_m_s", "collision_rate_pct")
REPRODUCED, DIRECTION_ONLY, NOT_REPRODUCED, NOT_TESTED = (
    "reproduced", "direction only", "not reproduced", "not tested")


# ---------------------------------------------------------------- paper values
class MeanSD(StrictModel):
    mean: float
    sd: float = Field(ge=0)


class Table1Cell(StrictModel):
    delay: float
    modality: Modality
    completion_time_s: MeanSD
    average_speed_m_s: MeanSD
    collision_rate_pct: MeanSD


class RmseCell(StrictModel):
    delay: float
    modality: Modality
    mean: float
    sd: float = Field(ge=0)


class Table1(StrictModel):
    section: str
    cells: list[Table1Cell]


class Rmse(StrictModel):
    section: str
    cells: list[RmseCell]


class Claim(StrictModel):
    """One significance statement of the paper (kinds: see the module docstring)."""

    id: str
    section: str
    measure: str
    kind: ClaimKind
    text: str
    roi: str = ""
    delay: float | None = None
    lower: Modality | None = None
    higher: Modality | None = None
    pairs: list[tuple[Modality, Modality]] | None = None
    direction: Literal["increase", "decrease"] | None = None
    statistic: float | None = None
    df: int | None = None
    p: float | None = Field(default=None, ge=0, le=1)
    r: float | None = None
    effect_size: float | None = None
    implied: bool = False

    @model_validator(mode="after")
    def _fields_of_kind(self) -> Claim:
        if self.kind == "delay_effect":
            if self.direction is None or self.delay is not None:
                raise ValueError(f"claim {self.id}: delay_effect needs direction and no delay")
        elif self.delay is None:
            raise ValueError(f"claim {self.id}: {self.kind} needs a delay")
        if self.kind == "pair" and (self.lower is None or self.higher is None
                                    or self.lower == self.higher):
            raise ValueError(f"claim {self.id}: pair needs two different modalities lower, higher")
        return self


class Source(StrictModel):
    paper: str
    sections: str
    participants: int
    alpha: float = Field(gt=0, lt=1)


class PaperValues(StrictModel):
    """The whole of ``paper_values.toml``."""

    source: Source
    notes: dict[str, str] = {}
    table1: Table1
    rmse: Rmse
    claims: list[Claim]

    @model_validator(mode="after")
    def _unique(self) -> PaperValues:
        ids = [c.id for c in self.claims]
        if len(set(ids)) != len(ids):
            raise ValueError("claim ids must be unique")
        cells = [(c.delay, c.modality) for c in self.table1.cells]
        if len(set(cells)) != len(cells):
            raise ValueError("table1 has a delay × modality cell twice")
        return self


def load_paper(path: str | Path) -> PaperValues:
    """Read and check ``paper_values.toml``; any problem is a one-line :class:`UserError`."""
    data = read_toml(path, what="paper values file")
    try:
        return PaperValues.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(x) for x in first["loc"]) or "<root>"
        raise UserError(f"invalid paper values: '{loc}': {first['msg']}", path=path) from None


# ---------------------------------------------------------------- results
def find_results(results_dir: str | Path) -> tuple[Path, Path]:
    """``(measures.csv, tests.csv)`` in ``RESULTS_DIR/tables/`` or ``RESULTS_DIR/``."""
    d = Path(results_dir)
    if not d.is_dir():
        raise UserError("results folder not found", path=d,
                        hint="give the --out folder of analyse-study")
    for base in (d / "tables", d):
        m, t = base / "measures.csv", base / "tests.csv"
        if m.is_file() and t.is_file():
            return m, t
    raise UserError("no measures.csv and tests.csv in this folder or its tables/", path=d,
                    hint="run analyse-study STUDY --out RESULTS_DIR first")


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path, dtype={"participant": str, "roi": str, "a": str, "b": str,
                                        "test": str, "measure": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise UserError(f"not a readable CSV ({err})", path=path) from None


def load_results(results_dir: str | Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The measures and tests tables of an analysed study, checked and typed."""
    mpath, tpath = find_results(results_dir)
    try:
        measures = check_measures(_read_csv(mpath))
    except UserError as err:
        raise UserError(err.message, path=mpath, hint=err.hint) from None
    tests = _read_csv(tpath)
    missing = [c for c in TESTS_NEEDED if c not in tests.columns]
    if missing:
        raise UserError(f"tests table lacks column(s) {', '.join(missing)}", path=tpath,
                        hint="use the tests.csv written by analyse-study")
    for col in ("roi", "a", "b"):
        tests[col] = tests[col].fillna("").astype(str)
    return measures, tests


# ---------------------------------------------------------------- formatting
def _f(x: float | None, dec: int) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.{dec}f}"


def _p(p: float | None) -> str:
    return "—" if p is None or not np.isfinite(p) else f"{p:.3g}"


def _mean_sd(mean: float, sd: float, dec: int) -> str:
    if not np.isfinite(mean):
        return "—"
    return f"{mean:.{dec}f} ± {_f(sd, dec)}"


def _delay(d: float) -> str:
    return f"{d:.1f} s"


def _md(header: list[str], rows: list[list[str]]) -> str:
    def line(cells: list[str]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([line(header), line(["---"] * len(header))] + [line(r) for r in rows])


def _omnibus_text(row: pd.Series | None) -> str:
    if row is None or not np.isfinite(row["statistic"]):
        return "—"
    n = f", n = {int(row['n'])}" if np.isfinite(row["n"]) else ""
    if row["test"] == "friedman":
        return (f"χ²({int(row['df1'])}) = {row['statistic']:.2f}, p = {_p(row['p'])}, "
                f"W = {row['effect_size']:.3f}{n}")
    return (f"F({row['df1']:g}, {row['df2']:g}) = {row['statistic']:.2f}, p = {_p(row['p'])}, "
            f"ηp² = {row['effect_size']:.3f}{n}")


# ---------------------------------------------------------------- selections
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


def _lower_minus_higher(row: pd.Series, lower: str) -> float:
    est = float(row["estimate"])
    return est if row["a"] == lower else -est


def _pair_text(row: pd.Series) -> str:
    """``Hap < Ego, p_adj = 0.021, r = 0.62, n = 30`` (the lower of the two first)."""
    est = float(row["estimate"])
    a, b = ABBREV.get(row["a"], row["a"]), ABBREV.get(row["b"], row["b"])
    if not np.isfinite(est):
        order = f"{a} ? {b}"
    elif est == 0:
        order = f"{a} = {b}"
    else:
        order = f"{a} < {b}" if est < 0 else f"{b} < {a}"
    n = f", n = {int(row['n'])}" if np.isfinite(row["n"]) else ""
    return f"{order}, p_adj = {_p(row['p_adj'])}, r = {_f(row['effect_size'], 3)}{n}"


def _cell_stats(measures: pd.DataFrame, measure: str, roi: str, delay: float,
                modality: str) -> tuple[float, float, int]:
    sel = ((measures["measure"] == measure) & (measures["roi"] == roi)
           & np.isclose(measures["delay"].to_numpy(dtype=float), delay, atol=1e-9)
           & (measures["modality"] == modality))
    x = measures.loc[sel, "value"].to_numpy(dtype=float)
    mean = float(x.mean()) if x.size else np.nan
    sd = float(x.std(ddof=1)) if x.size > 1 else np.nan
    return mean, sd, int(x.size)


# ---------------------------------------------------------------- (a), (b) cells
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


# ---------------------------------------------------------------- (d) verdicts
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
    if not np.isfinite(row["estimate"]):
        return NOT_TESTED, "no estimate (degenerate test)", row["n"]
    d, p = _lower_minus_higher(row, c.lower), float(row["p_adj"])
    sig = np.isfinite(p) and p < alpha
    if d < 0:
        verdict = REPRODUCED if sig else DIRECTION_ONLY
    else:
        verdict = NOT_REPRODUCED
    note = " (reversed)" if d > 0 else (" (no difference)" if d == 0 else "")
    return verdict, _pair_text(row) + note, row["n"]


def _verdict_omnibus(c: Claim, tests: pd.DataFrame, alpha: float) -> tuple[str, str, float]:
    row = omnibus_row(tests, c.measure, c.roi, c.delay)
    if row is None or not np.isfinite(row["p"]):
        return NOT_TESTED, "no such test", np.nan
    sig = row["p"] < alpha
    ok = sig if c.kind == "omnibus" else not sig
    return (REPRODUCED if ok else NOT_REPRODUCED), _omnibus_text(row), row["n"]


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
    return {"id": claim.id, "section": claim.section, "claim": _claim_label(claim),
            "paper": _paper_text(claim), "simulated": sim, "n": n, "verdict": verdict}


def evaluate_claims(paper: PaperValues, tests: pd.DataFrame,
                    measures: pd.DataFrame) -> pd.DataFrame:
    """:func:`evaluate_claim` for every claim of ``paper``, one row each, in file order."""
    return pd.DataFrame([evaluate_claim(c, tests, measures, alpha=paper.source.alpha)
                         for c in paper.claims])


# ---------------------------------------------------------------- (c) fNIRS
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


# ---------------------------------------------------------------- markdown
def _cells_md(df: pd.DataFrame, measure: str) -> str:
    _, pdec, sdec = MEASURES.get(measure, (measure, 3, 3))
    rows = [[_delay(r.delay), r.modality.capitalize(), _mean_sd(r.paper_mean, r.paper_sd, pdec),
             _mean_sd(r.sim_mean, r.sim_sd, sdec), str(r.n), _f(r.ratio, 2)]
            for r in df.itertuples()]
    return _md(["Delay", "Modality", "Paper", "Simulated", "n", "Ratio sim/paper"], rows)


def _claims_md(verdicts: pd.DataFrame) -> str:
    rows = [[r.id, r.claim, r.paper, r.simulated, r.verdict] for r in verdicts.itertuples()]
    return _md(["Claim", "Where", "Paper", "Simulated", "Verdict"], rows)


def render_markdown(paper: PaperValues, measures: pd.DataFrame, tests: pd.DataFrame, *,
                    results_label: str, paper_label: str) -> str:
    """The whole comparison as markdown (parts (a)-(d), see the module docstring)."""
    verdicts = evaluate_claims(paper, tests, measures)
    part = ["A" if c.measure in TABLE1_MEASURES else "B" if c.measure == "rmse_m" else "C"
            for c in paper.claims]
    in_part = {k: verdicts[[x == k for x in part]] for k in "ABC"}
    n_sim = measures["participant"].nunique()
    out = [
        "# Simulated study beside the paper",
        "",
        f"Simulated: `{results_label}` ({n_sim} participants). Paper: `{paper_label}` "
        f"(section V, N = {paper.source.participants}). α = {paper.source.alpha:g}; paper p of "
        "pairwise contrasts are BH-adjusted and set beside the simulated p_adj. Simulated "
        "values are mean ± SD (ddof = 1) over participants; the ratio is simulated mean / "
        "paper mean. Verdict rules: `scripts/compare_with_paper.py`.",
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
    rows = [[r.id, r.section, r.claim, r.paper, "—" if not np.isfinite(r.n) else str(int(r.n)),
             r.verdict] for r in verdicts.itertuples()]
    out += [_md(["Claim", "Section", "Where", "Paper", "n", "Verdict"], rows), ""]
    counts = verdicts["verdict"].value_counts()
    out += ["Summary: " + ", ".join(
        f"{int(counts.get(v, 0))} {v}" for v in (REPRODUCED, DIRECTION_ONLY, NOT_REPRODUCED,
                                                  NOT_TESTED)) + f" of {len(verdicts)} claims.",
            ""]
    if paper.notes:
        out += ["## Notes on the paper's numbers", ""]
        out += [f"- *{key}*: {text}" for key, text in paper.notes.items()] + [""]
    return "\n".join(out)


def compare(results_dir: str | Path, paper_path: str | Path = DEFAULT_PAPER) -> str:
    """Read an analysed study and the paper's values; return the comparison markdown."""
    paper = load_paper(paper_path)
    measures, tests = load_results(results_dir)
    logger.info("%d measures, %d tests from %s", len(measures), len(tests), results_dir)
    try:
        paper_label = Path(paper_path).resolve().relative_to(ROOT)
    except ValueError:
        paper_label = Path(paper_path)
    return render_markdown(paper, measures, tests, results_label=str(results_dir),
                           paper_label=str(paper_label))


# ---------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="compare_with_paper.py", description=__doc__.splitlines()[0])
    parser.add_argument("results", metavar="RESULTS_DIR",
                        help="analyse-study's --out folder (or a folder with the two CSVs)")
    parser.add_argument("--paper", default=str(DEFAULT_PAPER), metavar="TOML",
                        help="the paper's values (default: studies/subsea-davs/paper_values.toml)")
    parser.add_argument("--out", metavar="FILE.md", help="write the markdown here (else stdout)")
    add_verbosity(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    text = compare(args.results, args.paper)
    if args.out:
        atomic_write_text(args.out, text)
        logger.info("wrote %s", args.out)
    else:
        sys.stdout.write(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    return main_for(build_parser, run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
