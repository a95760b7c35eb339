"""Regions of interest and SCI-weighted ROI averages of channel betas (paper V-C).

ROI map file (TOML), one table ``[rois]`` mapping an ROI name to its
source-detector pairs::

    [rois]
    APFC = ["S1_D1", "S2_D1"]
    LDLPFC = ["S3_D2", "S4_D2"]
    RDLPFC = ["S5_D3"]

ROI average of a condition and chroma, over the ROI's channels i with a GLM
estimate βᵢ::

    β_ROI = Σ wᵢ βᵢ / Σ wᵢ,   wᵢ = SCIᵢ if the pair was kept, else 0

(``weighting="sci"``; ``"equal"`` uses wᵢ = 1 for kept pairs). SCI is the
pair's scalp coupling index from the QC table (Pollonini et al. 2014);
negative values weigh 0. An ROI whose weights sum to 0 is NaN, with a warning
that names it.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Literal

import mne
import numpy as np
import pandas as pd

from .config import read_toml
from .errors import UserError

logger = logging.getLogger(__name__)

_PAIR = re.compile(r"^S\d+_D\d+$")
_ROI_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9 _.()\-]{0,63}")
"""An ROI name: letters, digits, space, ``_ . ( ) -`` (it heads table columns and report
sections, so markup such as ``<b>`` or ``|`` would be carried into Markdown and HTML)."""
ROI_COLUMNS = ("roi", "condition", "chroma", "beta", "n_channels", "weight_sum")


def _pair_of(name: str) -> str:
    """``"S1_D1 hbo"`` / ``"S1_D1 760"`` / ``"S1_D1"`` → ``"S1_D1"``."""
    return str(name).split(" ")[0]


def load_roi_map(
    path: str | os.PathLike, *, montage: mne.Info | Iterable[str] | None = None
) -> dict[str, list[str]]:
    """Read and validate an ROI map TOML.

    Parameters
    ----------
    path : str or PathLike
        The TOML file (see the module docstring for the format).
    montage : mne.Info or iterable of str, optional
        The recording's channels (or pair names). A pair of the map that the
        montage lacks is dropped with a warning (a map may serve several
        montage variants); an ROI left without pairs is kept empty (its
        average will be NaN with a warning).

    Returns
    -------
    dict
        ROI name → list of ``"S<i>_D<j>"`` pairs, in file order.

    Raises
    ------
    UserError
        Missing file, invalid TOML, no ``[rois]`` table, an ROI that is not a
        non-empty list of pair names, a malformed or repeated pair.
    """
    path = Path(path)
    data = read_toml(path, what="ROI map")
    rois = data.get("rois")
    if not isinstance(rois, dict) or not rois:
        raise UserError(
            "no [rois] table", path=path, hint='write [rois] then lines like APFC = ["S1_D1", "S2_D1"]'
        )
    out: dict[str, list[str]] = {}
    for name, pairs in rois.items():
        if not _ROI_NAME.fullmatch(str(name)):
            raise UserError(
                f"ROI name '{name}' has characters tables cannot carry", path=path,
                hint="use letters, digits, spaces and _ . ( ) - only, e.g. APFC or R-DLPFC",
            )
        if not isinstance(pairs, list) or not pairs or not all(isinstance(p, str) for p in pairs):
            raise UserError(f"ROI '{name}' must be a non-empty list of pair names", path=path)
        bad = [p for p in pairs if not _PAIR.match(p)]
        if bad:
            raise UserError(
                f"ROI '{name}': {', '.join(bad)} not a source-detector pair", path=path,
                hint='pairs are written "S<source>_D<detector>", e.g. "S1_D1"',
            )
        if len(set(pairs)) != len(pairs):
            raise UserError(f"ROI '{name}' lists a pair twice", path=path)
        out[str(name)] = list(pairs)
    if montage is not None:
        names = montage.ch_names if isinstance(montage, mne.Info) else list(montage)
        known = {_pair_of(c) for c in names}
        for name, pairs in out.items():
            unknown = [p for p in pairs if p not in known]
            if unknown:
                logger.warning("ROI %s: pair(s) %s not in the montage, dropped", name, ", ".join(unknown))
                out[name] = [p for p in pairs if p in known]
    return out


def pair_weights(
    qc_df: pd.DataFrame | None, *, weighting: Literal["sci", "equal"] = "sci"
) -> dict[str, float]:
    """Weight of every pair in the QC table: its SCI (or 1) if kept, else 0.

    ``qc_df`` (from :func:`nirsflow.quality.qc_table`) needs ``channel``,
    ``kept`` and, for ``"sci"``, ``sci``; rows of one pair (one per wavelength)
    are combined: the pair is kept if all its rows are, its SCI is their minimum.
    """
    if qc_df is None:
        return {}
    need = ["channel", "kept", *(["sci"] if weighting == "sci" else [])]
    missing = [c for c in need if c not in qc_df.columns]
    if missing:
        raise UserError(f"QC table lacks column(s) {', '.join(missing)}")
    pairs = qc_df["channel"].map(_pair_of)
    kept = qc_df["kept"].astype(bool).groupby(pairs).all()
    if weighting == "sci":
        value = pd.to_numeric(qc_df["sci"], errors="coerce").groupby(pairs).min().clip(lower=0.0)
        value = value.fillna(0.0)
    else:
        value = pd.Series(1.0, index=kept.index)
    return {p: float(value[p]) if kept[p] else 0.0 for p in kept.index}


def roi_betas(
    glm_df: pd.DataFrame,
    qc_df: pd.DataFrame | None,
    roi_map: Mapping[str, list[str]],
    *,
    weighting: Literal["sci", "equal"] = "sci",
) -> pd.DataFrame:
    """Weighted ROI averages of channel betas.

    Parameters
    ----------
    glm_df : DataFrame
        :meth:`nirsflow.glm.GLMResult.to_dataframe` (``ch_name``, ``chroma``,
        ``condition``, ``beta``).
    qc_df : DataFrame or None
        Per-channel QC table (``channel``, ``sci``, ``kept``). ``None``: every
        channel of ``glm_df`` weighs 1.
    roi_map : dict
        ROI name → pairs (:func:`load_roi_map`).
    weighting : {"sci", "equal"}, default="sci"
        See the module docstring.

    Returns
    -------
    DataFrame
        roi, condition, chroma, beta (weighted mean β, NaN if no good
        channel), n_channels (channels with weight > 0), weight_sum (Σ w).
        Sorted by ROI (map order), condition, chroma.
    """
    missing = [c for c in ("ch_name", "chroma", "condition", "beta") if c not in glm_df.columns]
    if missing:
        raise UserError(f"GLM table lacks column(s) {', '.join(missing)}")
    weights = pair_weights(qc_df, weighting=weighting)
    pair = glm_df["ch_name"].map(_pair_of)
    if qc_df is None:
        w = pd.Series(1.0, index=glm_df.index)
    else:
        absent = sorted(set(pair) - set(weights))
        if absent:
            logger.warning("pair(s) %s not in the QC table: weight 0", ", ".join(absent))
        w = pair.map(weights).fillna(0.0)
    beta = glm_df["beta"].to_numpy(float)
    w = np.where(np.isfinite(beta), w.to_numpy(float), 0.0)
    conditions = list(dict.fromkeys(glm_df["condition"]))
    chromas = list(dict.fromkeys(glm_df["chroma"]))
    rows = []
    for roi, pairs in roi_map.items():
        in_roi = pair.isin(pairs).to_numpy()
        empty = False
        for cond in conditions:
            for chroma in chromas:
                sel = in_roi & (glm_df["condition"] == cond).to_numpy() & (glm_df["chroma"] == chroma).to_numpy()
                ws = w[sel]
                total = float(ws.sum())
                value = float(np.dot(ws, np.where(ws > 0, beta[sel], 0.0)) / total) if total > 0 else np.nan
                empty |= total == 0
                rows.append((roi, cond, chroma, value, int(np.count_nonzero(ws > 0)), total))
        if empty:
            logger.warning("ROI %s has no good channel for some condition/chroma: beta is NaN", roi)
    return pd.DataFrame(rows, columns=list(ROI_COLUMNS))
