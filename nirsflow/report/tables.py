"""The paper's tables (V-A, V-B, V-C) and the two tidy CSVs, as CSV, Markdown and LaTeX.

- Table I: completion time, average speed and collision rate, mean ± SD per
  delay × modality (paper Table I);
- the RMSE table: trajectory RMSE mean ± SD per delay × modality, with the
  per-delay omnibus test and the significant BH contrasts (paper V-B);
- Table II: per ROI and delay, the Friedman main effect, the significant
  BH-adjusted pairwise contrasts and their r (paper Table II, every delay,
  for HbO and, where present, HbR);
- ``measures.csv`` and ``tests.csv``: every number a test used, and every test.

Every file is written atomically and deterministically (sorted rows, fixed
float format), so two runs on the same input give byte-identical files.

Every function takes the study's ``design`` (:class:`nirsflow.config.DesignConfig`,
default the paper's modality × delay): the rows run over the levels of its
second factor (the paper's delays), the columns/cells over its first; a
one-factor design has one row block and no second-factor column.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd

from ..config.design import PAPER_DESIGN, DesignConfig
from ..config.stats import StatsConfig
from ..io import atomic_write_text
from ..stats import check_measures, measures_columns, tests_columns
from ._render import (
    ROI_NAMES,
    fmt_contrast,
    fmt_effect,
    fmt_mean_sd,
    fmt_omnibus,
    fmt_p,
    to_csv,
    to_latex,
    to_markdown,
)

logger = logging.getLogger(__name__)

__all__ = [
    "TABLE1_MEASURES",
    "rmse_table",
    "sort_measures",
    "sort_tests",
    "table1",
    "table2",
    "write_tables",
]

#: Table I columns: (measure, column title, decimals), as the paper prints them.
TABLE1_MEASURES: tuple[tuple[str, str, int], ...] = (
    ("completion_time_s", "Completion Time (s)", 2),
    ("average_speed_m_s", "Average Speed (m/s)", 3),
    ("collision_rate_pct", "Collision Rate (%)", 3),
)
RMSE_MEASURE, RMSE_DECIMALS = "rmse_m", 3
OMNIBUS_TESTS = ("friedman", "rm_anova_oneway")
PAIR_TESTS = ("wilcoxon", "paired_t")
_TEST_RANK = {"rm_anova:modality": 0, "rm_anova:delay": 1, "rm_anova:modality*delay": 2,
              "shapiro": 3, "friedman": 4, "rm_anova_oneway": 4, "wilcoxon": 5, "paired_t": 5}


def _rank_keys(df: pd.DataFrame, design: DesignConfig) -> dict[str, pd.Series]:
    """Sort keys of the factor columns: design order for named levels, value for numbers."""
    return {f.name: (df[f.name].astype(float) if f.numeric else df[f.name].map(f.rank))
            for f in design.factors}


def sort_measures(measures: pd.DataFrame, design: DesignConfig = PAPER_DESIGN) -> pd.DataFrame:
    """Checked measures in ``measures.csv`` order: measure, roi, second factor, first, participant.

    (For the paper: measure, roi, delay, modality, participant.)
    """
    df = check_measures(measures, design)
    keys = _rank_keys(df, design)
    order = [f.name for f in reversed(design.factors)]
    tmp = df.assign(**{f"_{n}": keys[n] for n in order})
    tmp = tmp.sort_values(["measure", "roi", *[f"_{n}" for n in order], "participant"],
                          kind="mergesort")
    return tmp.reset_index(drop=True)[list(measures_columns(design))]


def sort_tests(tests: pd.DataFrame, design: DesignConfig = PAPER_DESIGN) -> pd.DataFrame:
    """``tests`` in ``tests.csv`` column and row order (RM-ANOVA rows first in each outcome)."""
    columns = tests_columns(design)
    missing = [c for c in columns if c not in tests.columns]
    if missing:
        raise ValueError(f"tests table lacks column(s) {missing}; use nirsflow.stats.run_tests")
    df = tests.loc[:, list(columns)].copy()
    df["a"] = df["a"].fillna("").astype(str)
    df["b"] = df["b"].fillna("").astype(str)
    df["roi"] = df["roi"].fillna("").astype(str)
    comp, by = design.compared, design.by
    if by is None:
        d = pd.Series(0.0, index=df.index)
    elif by.numeric:
        d = df[by.name].astype(float).fillna(-np.inf)
    else:
        df[by.name] = df[by.name].fillna("").astype(str)
        d = df[by.name].map(lambda v: -1 if v == "" else by.rank(v))

    def level_rank(v: str) -> float:
        if v == "":
            return -1
        try:
            return comp.rank(comp.parse(v))
        except ValueError:
            return len(comp.levels)

    rank = _TEST_RANK | {k.replace("modality", comp.name).replace("delay", by.name if by else
                                                                   "delay"): v
                         for k, v in _TEST_RANK.items() if k.startswith("rm_anova:")}
    keys = pd.DataFrame({
        "measure": df["measure"], "roi": df["roi"], "d": d,
        "t": df["test"].map(rank).fillna(len(rank)), "test": df["test"],
        "a": df["a"].map(level_rank), "b": df["b"].map(level_rank),
    })
    order = keys.sort_values(list(keys.columns), kind="mergesort").index
    return df.loc[order].reset_index(drop=True)


def _by_levels(m: pd.DataFrame, design: DesignConfig) -> list:
    """Levels of the second factor present in ``m`` (``[None]`` for a one-factor design)."""
    by = design.by
    if by is None:
        return [None]
    present = set(m[by.name].dropna()) - {""}
    return sorted(present) if by.numeric else [lv for lv in by.levels if lv in present]


def _comp_levels(m: pd.DataFrame, design: DesignConfig) -> list:
    """Levels of the first factor present in ``m``, in the design's order."""
    comp = design.compared
    present = set(m[comp.name])
    return sorted(present) if comp.numeric else [lv for lv in comp.levels if lv in present]


def _at(df: pd.DataFrame, design: DesignConfig, level) -> pd.Series:
    """Rows of ``df`` at ``level`` of the second factor (all rows for a one-factor design)."""
    if design.by is None:
        return pd.Series(True, index=df.index)
    return df[design.by.name] == level


def _by_title(design: DesignConfig) -> str:
    """Column title of the second factor: ``Delay`` for the paper."""
    return design.by.name.replace("_", " ").capitalize() if design.by is not None else ""


def _by_cell(design: DesignConfig, level) -> dict:
    """``{"Delay": "0.5 s"}`` for a row at ``level``; {} for a one-factor design."""
    if design.by is None:
        return {}
    return {_by_title(design): design.by.title(level)}


def _cell_values(m: pd.DataFrame, measure: str, level, comp_level,
                 design: DesignConfig = PAPER_DESIGN) -> np.ndarray:
    sel = ((m["measure"] == measure) & _at(m, design, level)
           & (m[design.compared.name] == comp_level))
    return m.loc[sel, "value"].to_numpy()


def table1(measures: pd.DataFrame, design: DesignConfig = PAPER_DESIGN) -> pd.DataFrame | None:
    """Table I: mean ± SD (ddof = 1) of the behavioural measures per delay × modality.

    Returns
    -------
    DataFrame or None
        Columns Delay, Modality (the design's factor names, capitalised),
        then one per measure of :data:`TABLE1_MEASURES` present; None when
        none is present.
    """
    m = check_measures(measures, design)
    cols = [(k, title, dec) for k, title, dec in TABLE1_MEASURES if k in set(m["measure"])]
    if not cols:
        return None
    sub = m[m["measure"].isin([k for k, _, _ in cols])]
    comp = design.compared
    rows = []
    for d in _by_levels(sub, design):
        for lv in _comp_levels(sub, design):
            row = {**_by_cell(design, d), comp.name.replace("_", " ").capitalize(): comp.title(lv)}
            for k, title, dec in cols:
                row[title] = fmt_mean_sd(_cell_values(sub, k, d, lv, design), dec)
            rows.append(row)
    return pd.DataFrame(rows)


def _pairs_at(tests: pd.DataFrame, measure: str, roi: str, level,
              design: DesignConfig = PAPER_DESIGN) -> pd.DataFrame:
    sel = ((tests["measure"] == measure) & (tests["roi"] == roi) & _at(tests, design, level)
           & tests["test"].isin(PAIR_TESTS))
    return tests[sel]


def _omnibus_at(tests: pd.DataFrame, measure: str, roi: str, level,
                design: DesignConfig = PAPER_DESIGN) -> pd.Series | None:
    sel = ((tests["measure"] == measure) & (tests["roi"] == roi) & _at(tests, design, level)
           & tests["test"].isin(OMNIBUS_TESTS))
    return tests[sel].iloc[0] if sel.any() else None


def _contrast(row: pd.Series, design: DesignConfig) -> str:
    comp = design.compared
    return fmt_contrast(row, title=lambda v: comp.title(comp.parse(v)) if comp.numeric
                        else comp.title(v))


def rmse_table(
    measures: pd.DataFrame, tests: pd.DataFrame, *, alpha: float = 0.05,
    design: DesignConfig = PAPER_DESIGN,
) -> pd.DataFrame | None:
    """Trajectory RMSE (m): mean ± SD per delay (rows) × modality, omnibus test, BH contrasts.

    Returns
    -------
    DataFrame or None
        Columns Delay, one per modality, Main effect, Significant contrasts
        (BH-FDR, ``p_adj < alpha``, joined by "; "); None without ``rmse_m``.
    """
    m = check_measures(measures, design)
    sub = m[m["measure"] == RMSE_MEASURE]
    if sub.empty:
        return None
    t = sort_tests(tests, design)
    comp = design.compared
    rows = []
    for d in _by_levels(sub, design):
        row = _by_cell(design, d)
        for lv in _comp_levels(sub, design):
            row[f"{comp.title(lv)} (m)"] = fmt_mean_sd(
                _cell_values(sub, RMSE_MEASURE, d, lv, design), RMSE_DECIMALS)
        row["Main effect"] = fmt_omnibus(_omnibus_at(t, RMSE_MEASURE, "", d, design))
        pairs = _pairs_at(t, RMSE_MEASURE, "", d, design)
        sig = pairs[pairs["p_adj"] < alpha]
        row["Significant contrasts (BH-FDR)"] = (
            "; ".join(_contrast(r, design) for _, r in sig.iterrows()) or "none")
        rows.append(row)
    return pd.DataFrame(rows)


def table2(tests: pd.DataFrame, *, measure: str = "hbo_beta",
           alpha: float = 0.05, design: DesignConfig = PAPER_DESIGN) -> pd.DataFrame | None:
    """Table II: per ROI and delay, omnibus main effect, significant BH contrasts and r.

    One row per significant contrast (``p_adj < alpha``); an ROI × delay with
    none has one row reading "none".

    Returns
    -------
    DataFrame or None
        Columns Region of Interest (ROI), Delay (the second factor; absent
        for a one-factor design), Main effect, Significant pairwise contrasts
        (BH-FDR), Effect size (r); None without ``measure``.
    """
    t = sort_tests(tests, design)
    t = t[t["measure"] == measure]
    if t.empty:
        return None
    rows = []
    for roi in sorted(set(t["roi"])):
        at_roi = t[(t["roi"] == roi) & t["test"].isin((*OMNIBUS_TESTS, *PAIR_TESTS))]
        for d in _by_levels(at_roi, design):
            base = {"Region of Interest (ROI)": ROI_NAMES.get(roi, roi), **_by_cell(design, d),
                    "Main effect": fmt_omnibus(_omnibus_at(t, measure, roi, d, design))}
            pairs = _pairs_at(t, measure, roi, d, design)
            sig = pairs[pairs["p_adj"] < alpha]
            if sig.empty:
                rows.append({**base, "Significant pairwise contrasts (BH-FDR)": "none",
                             "Effect size (r)": "—"})
            for _, r in sig.iterrows():
                rows.append({**base,
                             "Significant pairwise contrasts (BH-FDR)": _contrast(r, design),
                             "Effect size (r)": fmt_effect(r["effect_size"], r["label"])})
    return pd.DataFrame(rows)


def _write_three(
    table: pd.DataFrame, stem: str, title: str, outdir: Path, group: list[str]
) -> dict[str, Path]:
    out = {}
    group = [g for g in group if g in table.columns]
    for ext, text in (
        ("csv", to_csv(table)),
        ("md", to_markdown(table, title=title, group=group)),
        ("tex", to_latex(table, title=title, label=f"tab:{stem}", group=group)),
    ):
        path = outdir / f"{stem}.{ext}"
        atomic_write_text(path, text)
        out[path.name] = path
    return out


def table_titles(design: DesignConfig = PAPER_DESIGN) -> dict[str, str]:
    """The caption of each table file stem: the paper's table titles (V-A, V-B, V-C).

    For another design the factor names replace "delay" and "modality".
    """
    comp = design.compared.name.replace("_", " ")
    across = f"{design.by.name.replace('_', ' ')} and {comp}" if design.by else comp
    at_each = f" at each {design.by.name.replace('_', ' ')}" if design.by else ""
    return {
        "table1_behaviour": f"Table I. Behavioral performance metrics across {across} "
                            "(mean ± SD)",
        "table_rmse": f"Trajectory deviation (RMSE) from the centerline across {across} "
                      "(mean ± SD)",
        "table2_hbo": f"Table II. Prefrontal HbO activation differences across {comp}s"
                      f"{at_each}" if comp != "modality" else
                      "Table II. Prefrontal HbO activation differences across modalities "
                      "at each delay",
        "table2_hbr": f"Table II. Prefrontal HbR activation differences across {comp}s"
                      f"{at_each}" if comp != "modality" else
                      "Table II. Prefrontal HbR activation differences across modalities "
                      "at each delay",
    }


def write_tables(
    measures: pd.DataFrame,
    tests: pd.DataFrame,
    outdir: str | os.PathLike,
    *,
    config: StatsConfig | None = None,
    design: DesignConfig = PAPER_DESIGN,
) -> dict[str, Path]:
    """Write the paper's tables and the tidy CSVs into ``outdir``.

    Parameters
    ----------
    measures : DataFrame
        The tidy measures table (see :func:`nirsflow.stats.run_tests`).
    tests : DataFrame
        ``run_tests(measures, config, design)``.
    outdir : path
        Folder to write into (created if needed), e.g. ``RESULTS/tables``.
    config : StatsConfig, optional
        Only ``alpha`` is used: a contrast is listed when ``p_adj < alpha``.
    design : DesignConfig, default the paper's
        The factors the tables run over.

    Returns
    -------
    dict of str to Path
        File name → path of each file written: ``measures.csv``, ``tests.csv``,
        and, where their measures are present, ``table1_behaviour``,
        ``table_rmse``, ``table2_hbo``, ``table2_hbr``, each as ``.csv``,
        ``.md`` and ``.tex``.
    """
    alpha = (StatsConfig() if config is None else config).alpha
    outdir = Path(outdir)
    written: dict[str, Path] = {}
    for name, df in (("measures.csv", sort_measures(measures, design)),
                     ("tests.csv", sort_tests(tests, design))):
        atomic_write_text(outdir / name, to_csv(df))
        written[name] = outdir / name

    titles = table_titles(design)
    by = [_by_title(design)] if design.by is not None else []
    t1 = table1(measures, design)
    if t1 is not None:
        written |= _write_three(t1, "table1_behaviour", titles["table1_behaviour"], outdir, by)
    rm = rmse_table(measures, tests, alpha=alpha, design=design)
    if rm is not None:
        written |= _write_three(rm, "table_rmse", titles["table_rmse"], outdir, [])
    for measure, stem in (("hbo_beta", "table2_hbo"), ("hbr_beta", "table2_hbr")):
        t2 = table2(tests, measure=measure, alpha=alpha, design=design)
        if t2 is not None:
            written |= _write_three(t2, stem, titles[stem], outdir,
                                    ["Region of Interest (ROI)", *by, "Main effect"])
    logger.debug("wrote %d table files to %s", len(written), outdir)
    return written


def mixed_model_table(mixed: pd.DataFrame) -> pd.DataFrame | None:
    """The mixed-effects group model (:func:`nirsflow.stats.mixed_group_model`) for reading.

    One row per ROI, chroma and term: a cell's group β (× 10⁶, µM per unit
    regressor for MNE haemoglobin) with its 95 % CI and Wald z, or a factor's
    Wald χ²(df); p to three places.
    """
    if mixed is None or mixed.empty:
        return None
    rows = []
    for r in mixed.itertuples(index=False):
        if r.model == "cell_means":
            est = f"{r.coef * 1e6:.3f} [{r.ci_low * 1e6:.3f}, {r.ci_high * 1e6:.3f}]"
            stat = f"z = {r.statistic:.2f}"
        else:
            est = ""
            stat = f"χ²({int(r.df)}) = {r.statistic:.2f}"
        rows.append({
            "Region of Interest (ROI)": ROI_NAMES.get(r.roi, r.roi),
            "Chroma": "HbO" if r.measure == "hbo_beta" else "HbR",
            "Model": "cell means" if r.model == "cell_means" else "factorial",
            "Term": r.term,
            "β (µM) [95 % CI]": est,
            "Wald": stat,
            "p": fmt_p(r.p).removeprefix("= "),
            "N": int(r.n_participants),
        })
    return pd.DataFrame(rows)


def write_mixed_model_table(mixed: pd.DataFrame, outdir: str | os.PathLike) -> dict[str, Path]:
    """Write ``mixed_model.csv`` (tidy) and ``table_mixed_model.{csv,md,tex}`` into ``outdir``."""
    outdir = Path(outdir)
    written = {"mixed_model.csv": outdir / "mixed_model.csv"}
    atomic_write_text(written["mixed_model.csv"], to_csv(mixed))
    table = mixed_model_table(mixed)
    if table is not None:
        written |= _write_three(
            table, "table_mixed_model",
            "Mixed-effects group model of the ROI betas (condition fixed, participant random)",
            outdir, ["Region of Interest (ROI)", "Chroma"])
    return written
