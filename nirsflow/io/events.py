"""BIDS ``events.tsv``: read and write trial tables.

A BIDS events file is tab-separated with a header row; ``onset`` and
``duration`` (seconds, from the first sample of the recording) come first,
``n/a`` marks a missing value (BIDS specification, "Task events"). We also
require ``trial_type``: the GLM needs the conditions.
"""

from __future__ import annotations

import io
import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import UserError
from ._atomic import atomic_write_text

logger = logging.getLogger(__name__)

REQUIRED_COLUMNS = ("onset", "duration", "trial_type")

__all__ = ["REQUIRED_COLUMNS", "check_events_in_recording", "read_events", "write_events"]


def read_events(path: str | os.PathLike) -> pd.DataFrame:
    """Read a BIDS events.tsv.

    Parameters
    ----------
    path : str or PathLike
        The ``*_events.tsv`` file.

    Returns
    -------
    DataFrame
        ``onset`` (float, s), ``duration`` (float, s; ``n/a`` read as 0 with a
        warning), ``trial_type`` (str), then any other columns as read
        (``n/a`` → NaN).

    Raises
    ------
    UserError
        Missing or unreadable file, no header, a required column missing,
        non-numeric or missing onsets, negative or non-numeric durations.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError("events file not found", path=path, hint="check the path")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise UserError(f"cannot read events file ({err})", path=path) from None
    if not text.strip():
        raise UserError("events file is empty", path=path, hint="it needs a header row")
    try:
        df = pd.read_csv(
            io.StringIO(text), sep="\t", na_values=["n/a"], keep_default_na=False,
            dtype={"trial_type": str},
        )
    except (pd.errors.ParserError, ValueError) as err:
        raise UserError(f"not a valid TSV ({err})", path=path) from None
    df.columns = [str(c).strip() for c in df.columns]
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise UserError(
            f"events file lacks column(s) {', '.join(missing)}",
            path=path,
            hint="a BIDS events.tsv is tab-separated with onset, duration, trial_type",
        )
    onset = pd.to_numeric(df["onset"], errors="coerce")
    if onset.isna().any():
        row = int(onset.isna().to_numpy().argmax()) + 2
        raise UserError(f"onset missing or not a number on line {row}", path=path)
    if not np.all(np.isfinite(onset)):
        row = int((~np.isfinite(onset)).to_numpy().argmax()) + 2
        raise UserError(f"onset is not finite on line {row}", path=path,
                        hint="give onsets in seconds from the first sample")
    duration = pd.to_numeric(df["duration"], errors="coerce")
    bad = duration.isna() & df["duration"].notna()
    if bad.any():
        row = int(bad.to_numpy().argmax()) + 2
        raise UserError(f"duration not a number on line {row}", path=path)
    if duration.isna().any():
        logger.warning("%s: %d duration(s) are n/a, taken as 0 s", path, int(duration.isna().sum()))
        duration = duration.fillna(0.0)
    if (duration < 0).any():
        row = int((duration < 0).to_numpy().argmax()) + 2
        raise UserError(f"negative duration on line {row}", path=path)
    if not np.all(np.isfinite(duration)):
        row = int((~np.isfinite(duration)).to_numpy().argmax()) + 2
        raise UserError(f"duration is not finite on line {row}", path=path,
                        hint="give durations in seconds")
    blank = df["trial_type"].isna() | (df["trial_type"].astype(str).str.strip() == "")
    if blank.any():
        row = int(blank.to_numpy().argmax()) + 2
        raise UserError(f"trial_type missing or empty on line {row}", path=path,
                        hint="name the condition of every event")
    out = df.assign(onset=onset.astype(float), duration=duration.astype(float))
    out["trial_type"] = out["trial_type"].astype(str)
    rest = [c for c in out.columns if c not in REQUIRED_COLUMNS]
    return out[[*REQUIRED_COLUMNS, *rest]].reset_index(drop=True)


def check_events_in_recording(events: pd.DataFrame, duration_s: float,
                              path: str | os.PathLike | None = None, *,
                              recording: str | os.PathLike | None = None) -> None:
    """Every event must lie inside the recording: ``0 <= onset`` and ``onset + duration <=
    duration_s`` (half a second of slack for rounding of the session clock).

    Raises
    ------
    UserError
        Naming the events file, the event and the recording.
    """
    slack = 0.5
    onset = events["onset"].to_numpy(float)
    end = onset + events["duration"].to_numpy(float)
    bad = (onset < -slack) | (end > duration_s + slack)
    if bad.any():
        i = int(np.argmax(bad))
        rec = f" {recording}" if recording is not None else ""
        raise UserError(f"event {events['trial_type'].iloc[i]!r} ({onset[i]:g} s to {end[i]:g} s) "
                        f"lies outside the {duration_s:g} s recording{rec}",
                        path=path, hint="check the onsets and durations against the recording")


def write_events(df: pd.DataFrame, path: str | os.PathLike) -> None:
    """Write a trial table as a BIDS events.tsv, atomically.

    Parameters
    ----------
    df : DataFrame
        At least ``onset``, ``duration``, ``trial_type``; other columns follow.
        Rows are written sorted by onset; NaN is written ``n/a``.
    path : str or PathLike
        Destination (parent folders are created).
    """
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise UserError(f"events lack column(s) {', '.join(missing)}", path=path)
    rest = [c for c in df.columns if c not in REQUIRED_COLUMNS]
    table = df[[*REQUIRED_COLUMNS, *rest]].sort_values("onset", kind="stable")
    text = table.to_csv(sep="\t", index=False, na_rep="n/a", lineterminator="\n")
    atomic_write_text(path, text)
