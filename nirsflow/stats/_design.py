"""The tidy measures table: its columns, checks, and complete-case selection.

The group level of the paper (IV-D, V) works on one value per participant,
modality, delay, measure and ROI. This module checks a ``measures`` table
against that contract and picks, for one test, the participants with every
cell the test needs (the others are dropped with a warning listing who).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..errors import UserError

logger = logging.getLogger(__name__)

#: The modalities of the paper (IV-A), in the order tables and figures use.
MODALITIES: tuple[str, ...] = ("egocentric", "haptic", "exocentric")

#: Columns of ``measures.csv``, in order.
MEASURES_COLUMNS: tuple[str, ...] = ("participant", "modality", "delay", "measure", "roi", "value")

#: Columns of ``tests.csv``: the contract's eleven, then the documented extras.
TESTS_COLUMNS: tuple[str, ...] = (
    "measure", "roi", "delay", "test", "a", "b", "statistic", "p", "p_adj", "effect_size", "n",
    "df1", "df2", "eps", "estimate", "label", "choice",
)


def check_measures(measures: pd.DataFrame) -> pd.DataFrame:
    """Validate a measures table and return a normalised copy.

    Parameters
    ----------
    measures : DataFrame
        Columns ``participant`` (str), ``modality`` (one of :data:`MODALITIES`),
        ``delay`` (float, seconds), ``measure`` (str), ``roi`` (str, "" for
        behavioural measures), ``value`` (float).

    Returns
    -------
    DataFrame
        A copy with those columns only, typed (participant/measure/roi as str,
        delay/value as float) and rows with a missing value removed.

    Raises
    ------
    UserError
        A column is missing, a modality is unknown, a delay is not numeric, or
        one cell holds more than one value.
    """
    if not isinstance(measures, pd.DataFrame):
        raise UserError(f"measures must be a pandas DataFrame, got {type(measures).__name__}")
    missing = [c for c in MEASURES_COLUMNS if c not in measures.columns]
    if missing:
        raise UserError(f"measures table lacks column(s) {', '.join(missing)}",
                        hint=f"expected columns {', '.join(MEASURES_COLUMNS)}")
    df = measures.loc[:, list(MEASURES_COLUMNS)].copy()
    df["participant"] = df["participant"].astype(str)
    df["measure"] = df["measure"].astype(str)
    df["roi"] = df["roi"].fillna("").astype(str)
    df["modality"] = df["modality"].astype(str).str.lower()
    unknown = sorted(set(df["modality"]) - set(MODALITIES))
    if unknown:
        raise UserError(f"unknown modality {', '.join(unknown)} in measures",
                        hint=f"modalities are {', '.join(MODALITIES)}")
    try:
        df["delay"] = df["delay"].astype(float)
        df["value"] = pd.to_numeric(df["value"], errors="raise").astype(float)
    except (TypeError, ValueError) as err:
        raise UserError(f"measures delay and value must be numeric ({err})") from None
    if df["delay"].isna().any():
        raise UserError("measures table has rows without a delay")
    df = df[np.isfinite(df["value"].to_numpy())]
    keys = ["participant", "modality", "delay", "measure", "roi"]
    dup = df.duplicated(keys, keep=False)
    if dup.any():
        first = df[dup].iloc[0]
        raise UserError(
            f"{int(dup.sum())} rows share a cell, e.g. participant {first.participant}, "
            f"{first.modality}, delay {first.delay:g} s, {first.measure} {first.roi}".rstrip(),
            hint="aggregate repeated trials to one value per participant and condition first",
        )
    return df.reset_index(drop=True)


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
