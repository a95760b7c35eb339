"""The per-pair quality-control table and the screening decision (paper IV-C).

Paper IV-C: "Raw intensity signals were converted to optical density and
screened using the Scalp Coupling Index (SCI); channels with SCI < 0.5 were
excluded". The table adds what else a reader of the recording needs to judge
a pair: PSP, saturation, source-detector distance and whether it is a short
(superficial) channel.
"""

from __future__ import annotations

import mne
import numpy as np
import pandas as pd

from ..config import PreprocessConfig, QualityConfig
from ._band import cardiac_band
from ._pairs import fnirs_pairs
from ._psp import peak_power
from ._saturation import saturation_mask
from ._sci import scalp_coupling_index

#: Columns of :func:`qc_table`, in order (API: kept stable).
QC_COLUMNS = (
    "channel", "source", "detector", "wavelengths", "distance_mm", "is_short",
    "sci", "psp", "saturated_fraction", "kept", "reason",
)


def qc_table(
    raw: mne.io.BaseRaw, config: QualityConfig | PreprocessConfig | None = None
) -> pd.DataFrame:
    """Quality of every source-detector pair, and whether it is kept.

    Parameters
    ----------
    raw : mne.io.BaseRaw
        Raw intensity (preferred: saturation is then also looked for in the
        intensities), optical density, or HbO/HbR (SCI and PSP need the
        wavelengths and are then NaN).
    config : QualityConfig or PreprocessConfig, optional
        Thresholds; defaults are the paper's (SCI < 0.5 excluded).

    Returns
    -------
    qc : pandas.DataFrame
        One row per source-detector pair, in order of first appearance:

        - ``channel`` (str): ``"S<source>_D<detector>"``;
        - ``source``, ``detector`` (int): optode numbers;
        - ``wavelengths`` (str): ``"760/850"`` (nm), or ``"hbo/hbr"``;
        - ``distance_mm`` (float): source-detector distance in mm from the
          optode positions (NaN where positions are missing; from 2D layouts
          as Homer3 writes them it is not a physical distance);
        - ``is_short`` (bool): ``distance_mm < config.short_distance_mm``
          (15 mm by default);
        - ``sci`` (float): scalp coupling index (:func:`scalp_coupling_index`);
        - ``psp`` (float): median over 10 s windows of the peak spectral power
          (:func:`peak_power`); NaN if the recording is shorter than a window;
        - ``saturated_fraction`` (float): share of samples at which any channel
          of the pair is saturated, clipped or non-positive
          (:func:`saturation_mask`);
        - ``kept`` (bool): the pair passes every screen;
        - ``reason`` (str): why it was excluded, ``""`` if kept.
    """
    cfg = _quality(config)
    od = None
    kind = _kind(raw)
    if kind == "intensity":
        from ..mbll import optical_density

        od = optical_density(raw)
    elif kind == "od":
        od = raw
    return build_qc_table(raw, od, cfg)


def build_qc_table(
    raw: mne.io.BaseRaw, od: mne.io.BaseRaw | None, config: QualityConfig
) -> pd.DataFrame:
    """:func:`qc_table` from a recording and its optical density (``None`` for HbO/HbR).

    The pipeline calls this so that optical density is computed once.
    """
    pairs = fnirs_pairs(raw.info)
    n = len(pairs)
    sat = saturation_mask(raw)
    sat_frac = np.array([sat[list(p.picks)].any(axis=0).mean() for p in pairs]) if n else np.zeros(0)
    sci = np.full(n, np.nan)
    psp = np.full(n, np.nan)
    if od is not None:
        filtered = cardiac_band(od.get_data(), od.info["sfreq"])
        first = [p.picks[0] for p in pairs]
        sci = scalp_coupling_index(od, filtered=filtered)[first]
        if all(len(p.picks) == 2 for p in pairs):
            scores, _ = peak_power(od, time_window=config.psp_window_s, filtered=filtered)
            if scores.shape[1]:
                psp = np.median(scores[first], axis=1)
    distances = _distances_mm(raw.info, pairs)
    bads = set(raw.info["bads"])
    rows = []
    for k, p in enumerate(pairs):
        reasons = []
        if bads.intersection(raw.ch_names[i] for i in p.picks):
            reasons.append("marked bad in the recording")
        if np.isfinite(sci[k]) and sci[k] < config.sci_threshold:
            reasons.append(f"SCI {sci[k]:.2f} < {config.sci_threshold:g}")
        if config.exclude_on_psp and np.isfinite(psp[k]) and psp[k] < config.psp_threshold:
            reasons.append(f"PSP {psp[k]:.3f} < {config.psp_threshold:g}")
        if sat_frac[k] > config.max_saturated_fraction:
            reasons.append(f"saturated {sat_frac[k]:.1%} > {config.max_saturated_fraction:.0%}")
        rows.append(
            {
                "channel": p.name,
                "source": p.source,
                "detector": p.detector,
                "wavelengths": "/".join(p.labels),
                "distance_mm": distances[k],
                "is_short": bool(distances[k] < config.short_distance_mm),
                "sci": sci[k],
                "psp": psp[k],
                "saturated_fraction": sat_frac[k],
                "kept": not reasons,
                "reason": "; ".join(reasons),
            }
        )
    return pd.DataFrame(rows, columns=list(QC_COLUMNS))


def excluded_channels(raw: mne.io.BaseRaw, qc: pd.DataFrame) -> list[str]:
    """Names of ``raw``'s channels that belong to pairs the QC table excludes."""
    dropped = set(qc.loc[~qc["kept"], "channel"])
    names = []
    for pair in fnirs_pairs(raw.info):
        if pair.name in dropped:
            names.extend(raw.ch_names[i] for i in pair.picks)
    return names


def _quality(config: QualityConfig | PreprocessConfig | None) -> QualityConfig:
    if config is None:
        return QualityConfig()
    if isinstance(config, PreprocessConfig):
        return config.quality
    if isinstance(config, QualityConfig):
        return config
    raise TypeError(f"config must be QualityConfig or PreprocessConfig, not {type(config).__name__}")


def _kind(raw: mne.io.BaseRaw) -> str:
    from ..io.raw import signal_kind

    return signal_kind(raw)


def _distances_mm(info: mne.Info, pairs) -> np.ndarray:
    if not pairs:
        return np.zeros(0)
    picks = [p.picks[0] for p in pairs]
    with np.errstate(invalid="ignore"):
        dist = mne.preprocessing.nirs.source_detector_distances(info, picks=picks)
    return np.asarray(dist, dtype=float) * 1e3
