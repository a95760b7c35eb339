"""The tidy measures table: its columns, checks, and complete-case selection.

The group level of the paper (IV-D, V) works on one value per participant,
cell of the design (modality × delay in the paper; any one- or two-factor
within-subject design, :class:`nirsflow.config.DesignConfig`), measure and
ROI. This module checks a ``measures`` table against that contract and picks,
for one test, the participants with every cell the test needs (the others are
dropped with a warning listing who).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..config.design import PAPER_DESIGN, DesignConfig
from ..errors import UserError

logger = logging.getLogger(__name__)

#: The modalities of the paper (IV-A), in the order tables and figures use.
MODALITIES: tuple[str, ...] = tuple(PAPER_DESIGN.factors[0].levels)

#: Columns of ``measures.csv`` for the paper's design, in order (:func:`measures_columns`).
MEASURES_COLUMNS: tuple[str, ...] = ("participant", "modality", "delay", "measure", "roi", "value")

#: Columns of ``tests.csv`` for the paper's design: the contract's eleven, then the
#: documented extras (:func:`tests_columns` for another design).
TESTS_COLUMNS: tuple[str, ...] = (
    "measure", "roi", "delay", "test", "a", "b", "statistic", "p", "p_adj", "effect_size", "n",
    "df1", "df2", "eps", "estimate", "label", "choice",
    "rank_diff", "p_method", "ci_low", "ci_high", "after_ns_omnibus",
)


def measures_columns(design: DesignConfig = PAPER_DESIGN) -> tuple[str, ...]:
    """Columns of ``measures.csv`` for ``design``: participant, its factors, measure, roi, value."""
    return ("participant", *design.names, "measure", "roi", "value")


def tests_columns(design: DesignConfig = PAPER_DESIGN) -> tuple[str, ...]:
    """Columns of ``tests.csv`` for ``design``: measure, roi, the second factor (if any), the rest.

    For the paper's design this is :data:`TESTS_COLUMNS` (``delay`` third).
    """
    by = () if design.by is None else (design.by.name,)
    return ("measure", "roi", *by, *TESTS_COLUMNS[3:])


def check_measures(measures: pd.DataFrame, design: DesignConfig = PAPER_DESIGN) -> pd.DataFrame:
    """Validate a measures table and return a normalised copy.

    Parameters
    ----------
    measures : DataFrame
        Columns ``participant`` (str), one per factor of ``design`` (for the
        paper's: ``modality``, one of :data:`MODALITIES`, and ``delay``, float
        seconds), ``measure`` (str), ``roi`` (str, "" for behavioural
        measures), ``value`` (float).
    design : DesignConfig, default the paper's 3 × 4
        Named levels must be the factor's (matched case-insensitively);
        numeric levels must be numbers (values outside the listed levels are
        kept and ordered by value).

    Returns
    -------
    DataFrame
        A copy with those columns only, typed (participant/measure/roi and
        named levels as str, numeric levels and value as float) and rows with
        a missing value removed.

    Raises
    ------
    UserError
        A column is missing, a named level is unknown, a numeric level is not
        a number, or one cell holds more than one value.
    """
    if not isinstance(measures, pd.DataFrame):
        raise UserError(f"measures must be a pandas DataFrame, got {type(measures).__name__}")
    columns = measures_columns(design)
    missing = [c for c in columns if c not in measures.columns]
    if missing:
        raise UserError(f"measures table lacks column(s) {', '.join(missing)}",
                        hint=f"expected columns {', '.join(columns)}")
    df = measures.loc[:, list(columns)].copy()
    df["participant"] = df["participant"].astype(str)
    df["measure"] = df["measure"].astype(str)
    df["roi"] = df["roi"].fillna("").astype(str)
    for f in design.factors:
        if f.numeric:
            try:
                df[f.name] = df[f.name].astype(float)
            except (TypeError, ValueError) as err:
                raise UserError(f"measures {f.name} must be numeric ({err})") from None
            if df[f.name].isna().any():
                raise UserError(f"measures table has rows without a {f.name}")
            continue
        by_lower = {str(lv).lower(): lv for lv in f.levels}
        text = df[f.name].astype(str).str.lower()
        unknown = sorted(set(text) - set(by_lower))
        if unknown:
            raise UserError(f"unknown {f.name} {', '.join(unknown)} in measures",
                            hint=f"{f.name} levels are {', '.join(map(str, f.levels))}")
        df[f.name] = text.map(by_lower)
    try:
        df["value"] = pd.to_numeric(df["value"], errors="raise").astype(float)
    except (TypeError, ValueError) as err:
        raise UserError(f"measures value must be numeric ({err})") from None
    df = df[np.isfinite(df["value"].to_numpy())]
    keys = ["participant", *design.names, "measure", "roi"]
    dup = df.duplicated(keys, keep=False)
    if dup.any():
        first = df[dup].iloc[0]
        cell = ", ".join(f"{f.name} {f.fmt(first[f.name])}" for f in design.factors)
        raise UserError(
            f"{int(dup.sum())} rows share a cell, e.g. participant {first.participant}, "
            f"{cell}, {first.measure} {first.roi}".rstrip(),
            hint="aggregate repeated trials to one value per participant and condition first",
        )
    return df.reset_index(drop=True)


def levels_present(df: pd.DataFrame, factor) -> list:
    """The levels of ``factor`` in ``df``: the design's order (numeric levels by value)."""
    present = set(df[factor.name])
    if factor.numeric:
        return sorted(present)
    return [lv for lv in factor.levels if lv in present]


def modalities_present(df: pd.DataFrame) -> list[str]:
    """The modalities of ``df`` in canonical order."""
    present = set(df["modality"])
    return [m for m in MODALITIES if m in present]


def complete_wide(
    df: pd.DataFrame, columns: Sequence[str] | str, levels: Sequence, *, what: str
) -> pd.DataFrame:
    """Participants × cells table of those with every cell, warning about the others.

    Parameters
    ----------
    df : DataFrame
        Rows of one measure and ROI (columns participant, ``columns``, value).
    columns : str or sequence of str
        The within factor(s) that span the cells.
    levels : sequence
        The cells the test needs: values of ``columns`` (tuples for several).
    what : str
        Names the test in the warning.

    Returns
    -------
    DataFrame of shape (n_complete, len(levels))
        Index participant (sorted), one column per cell in ``levels`` order.
    """
    wide = df.pivot(index="participant", columns=columns, values="value")
    return complete_rows(wide, levels, what=what)


def complete_rows(wide: pd.DataFrame, levels: Sequence, *, what: str) -> pd.DataFrame:
    """The rows of a participants × cells table that hold every cell of ``levels``.

    Parameters
    ----------
    wide : DataFrame
        Index participant, columns the cells (as ``DataFrame.pivot`` gives).
    levels : sequence
        The cells the test needs (tuples for a MultiIndex).
    what : str
        Names the test in the warning listing the participants dropped.

    Returns
    -------
    DataFrame of shape (n_complete, len(levels))
        Sorted by participant, columns in ``levels`` order.
    """
    names = wide.columns.names
    cols = (pd.MultiIndex.from_tuples(list(levels), names=names) if len(names) > 1
            else pd.Index(list(levels), name=names[0]))
    wide = wide.reindex(columns=cols).sort_index()
    incomplete = wide.index[wide.isna().any(axis=1)]
    if len(incomplete):
        logger.warning("%s: dropped participant(s) with missing cells: %s",
                       what, ", ".join(map(str, incomplete)))
    return wide.dropna(axis=0, how="any")
