"""Subjective workload: NASA-TLX ratings per trial from a BIDS study folder.

Each run's ratings are a BIDS behavioural file
``sub-XX/beh/sub-XX_task-<task>_run-RR_beh.tsv`` (one row: ``tlx_mental,
tlx_physical, tlx_temporal, tlx_performance, tlx_effort, tlx_frustration,
tlx_raw``, 0–100; Hart & Staveland 1988, raw TLX as in Hart 2006), described
by ``task-<task>_beh.json`` at the study root. :func:`tlx_measures` turns them
into rows of the tidy ``measures`` table (``roi = ""``, one measure per
column), so that ``analyse-study`` tests them per delay exactly as it tests
the behaviour. A study without these files simply has no TLX measures.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import UserError

logger = logging.getLogger(__name__)

__all__ = ["TLX_MEASURES", "read_tlx", "tlx_measures", "tlx_table"]

#: The TLX columns read, in questionnaire order (raw total last).
TLX_MEASURES = ("tlx_mental", "tlx_physical", "tlx_temporal", "tlx_performance", "tlx_effort",
                "tlx_frustration", "tlx_raw")
_RUN = re.compile(r"_run-(\d+)_beh\.tsv$")


def read_tlx(beh: str | Path, participant: str) -> pd.DataFrame:
    """Every ``*_run-RR_beh.tsv`` with TLX columns under ``beh``: participant, run, tlx_*.

    Raises
    ------
    UserError
        A file is not a readable TSV, or a rating lies outside 0–100.
    """
    rows = []
    for path in sorted(Path(beh).glob("*_run-*_beh.tsv")):
        m = _RUN.search(path.name)
        if m is None:
            continue
        try:
            df = pd.read_csv(path, sep="\t", na_values="n/a")
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
            raise UserError(f"not a readable TSV ({err})", path=path) from None
        cols = [c for c in TLX_MEASURES if c in df.columns]
        if not cols:
            continue
        vals = df[cols].apply(pd.to_numeric, errors="coerce")
        if ((vals < 0) | (vals > 100)).any().any():
            raise UserError("a TLX rating lies outside 0-100", path=path,
                            hint="NASA-TLX subscales are rated 0-100")
        for rec in vals.to_dict("records"):
            rows.append({"participant": participant, "run": int(m.group(1)), **rec})
    return pd.DataFrame(rows, columns=["participant", "run", *TLX_MEASURES])


def tlx_measures(study, trials: pd.DataFrame) -> pd.DataFrame:
    """TLX rows of the tidy measures table for every participant of ``study``.

    Parameters
    ----------
    study : nirsflow.io.Study
    trials : DataFrame
        The behaviour per trial (participant, run, modality, delay): the run →
        condition link (each run's condition comes from the events file).

    Returns
    -------
    DataFrame
        participant, modality, delay, measure, roi (""), value — repeated runs
        of a condition averaged; empty when the study has no TLX files.
    """
    frames = [read_tlx(study.root / p.id / "beh", p.id) for p in study.participants]
    frames = [f for f in frames if len(f)]
    cols = ["participant", "modality", "delay", "measure", "roi", "value"]
    if not frames or trials.empty:
        return pd.DataFrame(columns=cols)
    tlx = pd.concat(frames, ignore_index=True)
    link = trials[["participant", "run", "modality", "delay"]].drop_duplicates(["participant",
                                                                               "run"])
    merged = tlx.merge(link, on=["participant", "run"], how="inner")
    unmatched = len(tlx) - len(merged)
    if unmatched:
        logger.warning("%d TLX row(s) have no trial of that run; left out", unmatched)
    long = merged.melt(id_vars=["participant", "modality", "delay"], value_vars=list(TLX_MEASURES),
                       var_name="measure", value_name="value").dropna(subset=["value"])
    out = (long.groupby(["participant", "modality", "delay", "measure"], sort=True)["value"]
           .mean().reset_index().assign(roi=""))
    out = out[np.isfinite(out["value"])]
    return out[cols]


def tlx_table(measures: pd.DataFrame) -> pd.DataFrame | None:
    """NASA-TLX mean ± SD (ddof = 1) per delay × modality, one column per subscale and the total.

    Shown in the report beside Table II (HbO), so that a low HbO with a high
    rated demand and frustration (disengagement) can be told apart from a low
    HbO with a low rated demand (efficiency). None when there are no TLX measures.
    """
    from .stats import MODALITIES

    m = measures[measures["measure"].isin(TLX_MEASURES)]
    if m.empty:
        return None
    rows = []
    for delay in sorted(m["delay"].unique()):
        for mod in [x for x in MODALITIES if x in set(m["modality"])]:
            row = {"Delay (s)": f"{delay:.1f}", "Modality": mod.capitalize()}
            for k in TLX_MEASURES:
                x = m[(m["delay"] == delay) & (m["modality"] == mod) & (m["measure"] == k)]["value"]
                name = k.removeprefix("tlx_").capitalize() if k != "tlx_raw" else "Raw TLX"
                row[name] = (f"{x.mean():.1f} ± {x.std(ddof=1):.1f}" if len(x) > 1
                             else (f"{x.mean():.1f}" if len(x) else "—"))
            rows.append(row)
    return pd.DataFrame(rows)
