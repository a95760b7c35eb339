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
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd

from ..config.stats import StatsConfig
from ..io import atomic_write_text
from ..stats import MEASURES_COLUMNS, TESTS_COLUMNS, check_measures
from ._render import (
    ROI_NAMES,
    fmt_contrast,
    fmt_delay,
    fmt_effect,
    fmt_mean_sd,
    fmt_omnibus,
    modality_rank,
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


def sort_measures(measures: pd.DataFrame) -> pd.DataFrame:
    """Checked measures in ``measures.csv`` order: measure, roi, delay, modality, participant."""
    df = check_measures(measures)
    key = df["modality"].map(modality_rank)
    df = df.assign(_m=key).sort_values(["measure", "roi", "delay", "_m", "participant"],
                                       kind="mergesort")
    return df.drop(columns="_m").reset_index(drop=True)[list(MEASURES_COLUMNS)]


def sort_tests(tests: pd.DataFrame) -> pd.DataFrame:
    """``tests`` in ``tests.csv`` column and row order (RM-ANOVA rows first in each outcome)."""
    missing = [c for c in TESTS_COLUMNS if c not in tests.columns]
    if missing:
        raise ValueError(f"tests table lacks column(s) {missing}; use nirsflow.stats.run_tests")
    df = tests.loc[:, list(TESTS_COLUMNS)].copy()
    df["a"] = df["a"].fillna("").astype(str)
    df["b"] = df["b"].fillna("").astype(str)
    df["roi"] = df["roi"].fillna("").astype(str)
    keys = pd.DataFrame({
        "measure": df["measure"], "roi": df["roi"],
        "d": df["delay"].fillna(-np.inf),
        "t": df["test"].map(_TEST_RANK).fillna(len(_TEST_RANK)), "test": df["test"],
        "a": df["a"].map(modality_rank), "b": df["b"].map(modality_rank),
    })
    order = keys.sort_values(list(keys.columns), kind="mergesort").index
    return df.loc[order].reset_index(drop=True)


def _cell_values(m: pd.DataFrame, measure: str, delay: float, modality: str) -> np.ndarray:
    sel = (m["measure"] == measure) & (m["delay"] == delay) & (m["modality"] == modality)
    return m.loc[sel, "value"].to_numpy()


def table1(measures: pd.DataFrame) -> pd.DataFrame | None:
    """Table I: mean ± SD (ddof = 1) of the behavioural measures per delay × modality.

    Returns
    -------
    DataFrame or None
        Columns Delay, Modality, then one per measure of :data:`TABLE1_MEASURES`
        present; None when none is present.
    """
    m = check_measures(measures)
    cols = [(k, title, dec) for k, title, dec in TABLE1_MEASURES if k in set(m["measure"])]
    if not cols:
        return None
    sub = m[m["measure"].isin([k for k, _, _ in cols])]
    mods = sorted(set(sub["modality"]), key=modality_rank)
    rows = []
    for d in sorted(set(sub["delay"])):
        for mod in mods:
            row = {"Delay": fmt_delay(d), "Modality": mod.capitalize()}
            for k, title, dec in cols:
                row[title] = fmt_mean_sd(_cell_values(sub, k, d, mod), dec)
            rows.append(row)
    return pd.DataFrame(rows)


def _pairs_at(tests: pd.DataFrame, measure: str, roi: str, delay: float) -> pd.DataFrame:
    sel = ((tests["measure"] == measure) & (tests["roi"] == roi) & (tests["delay"] == delay)
           & tests["test"].isin(PAIR_TESTS))
    return tests[sel]


def _omnibus_at(tests: pd.DataFrame, measure: str, roi: str, delay: float) -> pd.Series | None:
    sel = ((tests["measure"] == measure) & (tests["roi"] == roi) & (tests["delay"] == delay)
           & tests["test"].isin(OMNIBUS_TESTS))
    return tests[sel].iloc[0] if sel.any() else None


def rmse_table(
    measures: pd.DataFrame, tests: pd.DataFrame, *, alpha: float = 0.05
) -> pd.DataFrame | None:
    """Trajectory RMSE (m): mean ± SD per delay (rows) × modality, omnibus test, BH contrasts.

    Returns
    -------
    DataFrame or None
        Columns Delay, one per modality, Main effect, Significant contrasts
        (BH-FDR, ``p_adj < alpha``, joined by "; "); None without ``rmse_m``.
    """
    m = check_measures(measures)
    sub = m[m["measure"] == RMSE_MEASURE]
    if sub.empty:
        return None
    t = sort_tests(tests)
    mods = sorted(set(sub["modality"]), key=modality_rank)
    rows = []
    for d in sorted(set(sub["delay"])):
        row = {"Delay": fmt_delay(d)}
        for mod in mods:
            row[f"{mod.capitalize()} (m)"] = fmt_mean_sd(
                _cell_values(sub, RMSE_MEASURE, d, mod), RMSE_DECIMALS)
        row["Main effect"] = fmt_omnibus(_omnibus_at(t, RMSE_MEASURE, "", d))
        pairs = _pairs_at(t, RMSE_MEASURE, "", d)
        sig = pairs[pairs["p_adj"] < alpha]
        row["Significant contrasts (BH-FDR)"] = (
            "; ".join(fmt_contrast(r) for _, r in sig.iterrows()) or "none")
        rows.append(row)
    return pd.DataFrame(rows)


def table2(tests: pd.DataFrame, *, measure: str = "hbo_beta",
           alpha: float = 0.05) -> pd.DataFrame | None:
    """Table II: per ROI and delay, omnibus main effect, significant BH contrasts and r.

    One row per significant contrast (``p_adj < alpha``); an ROI × delay with
    none has one row reading "none".

    Returns
    -------
    DataFrame or None
        Columns Region of Interest (ROI), Delay, Main effect, Significant
        pairwise contrasts (BH-FDR), Effect size (r); None without ``measure``.
    """
    t = sort_tests(tests)
    t = t[t["measure"] == measure]
    if t.empty:
        return None
    rows = []
    for roi in sorted(set(t["roi"])):
        for d in sorted(set(t.loc[t["roi"] == roi, "delay"].dropna())):
            base = {"Region of Interest (ROI)": ROI_NAMES.get(roi, roi), "Delay": fmt_delay(d),
                    "Main effect": fmt_omnibus(_omnibus_at(t, measure, roi, d))}
            pairs = _pairs_at(t, measure, roi, d)
            sig = pairs[pairs["p_adj"] < alpha]
            if sig.empty:
                rows.append({**base, "Significant pairwise contrasts (BH-FDR)": "none",
                             "Effect size (r)": "—"})
            for _, r in sig.iterrows():
                rows.append({**base, "Significant pairwise contrasts (BH-FDR)": fmt_contrast(r),
                             "Effect size (r)": fmt_effect(r["effect_size"], r["label"])})
    return pd.DataFrame(rows)


def _write_three(
    table: pd.DataFrame, stem: str, title: str, outdir: Path, group: list[str]
) -> dict[str, Path]:
    out = {}
    for ext, text in (
        ("csv", to_csv(table)),
        ("md", to_markdown(table, title=title, group=group)),
        ("tex", to_latex(table, title=title, label=f"tab:{stem}", group=group)),
    ):
        path = outdir / f"{stem}.{ext}"
        atomic_write_text(path, text)
        out[path.name] = path
    return out


def write_tables(
    measures: pd.DataFrame,
    tests: pd.DataFrame,
    outdir: str | os.PathLike,
    *,
    config: StatsConfig | None = None,
) -> dict[str, Path]:
    """Write the paper's tables and the tidy CSVs into ``outdir``.

    Parameters
    ----------
    measures : DataFrame
        The tidy measures table (see :func:`nirsflow.stats.run_tests`).
    tests : DataFrame
        ``run_tests(measures, config)``.
    outdir : path
        Folder to write into (created if needed), e.g. ``RESULTS/tables``.
    config : StatsConfig, optional
        Only ``alpha`` is used: a contrast is listed when ``p_adj < alpha``.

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
    for name, df in (("measures.csv", sort_measures(measures)), ("tests.csv", sort_tests(tests))):
        atomic_write_text(outdir / name, to_csv(df))
        written[name] = outdir / name

    t1 = table1(measures)
    if t1 is not None:
        written |= _write_three(t1, "table1_behaviour",
                                "Table I. Behavioral performance metrics across delay and "
                                "modality (mean ± SD)", outdir, ["Delay"])
    rm = rmse_table(measures, tests, alpha=alpha)
    if rm is not None:
        written |= _write_three(rm, "table_rmse", "Trajectory deviation (RMSE) from the "
                                "centerline across delay and modality (mean ± SD)", outdir, [])
    for measure, stem, species in (("hbo_beta", "table2_hbo", "HbO"),
                                   ("hbr_beta", "table2_hbr", "HbR")):
        t2 = table2(tests, measure=measure, alpha=alpha)
        if t2 is not None:
            written |= _write_three(
                t2, stem, f"Table II. Prefrontal {species} activation differences across "
                "modalities at each delay", outdir,
                ["Region of Interest (ROI)", "Delay", "Main effect"])
    logger.info("wrote %d table files to %s", len(written), outdir)
    return written
