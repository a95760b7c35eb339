"""The paper's fNIRS preprocessing of one recording (section IV-C).

raw intensity -> optical density -> SCI screening (SCI < 0.5 excluded) ->
wavelet motion correction (Molavi & Dumont 2012) -> FIR band-pass 0.04-0.15 Hz
-> modified Beer-Lambert law -> HbO / HbR.

Each step is a function of :mod:`nirsflow.mbll`, :mod:`nirsflow.quality`,
:mod:`nirsflow.motion` or :mod:`nirsflow.filters`; this module chains them,
records what it did, and skips the steps a recording no longer needs (a SNIRF
that already holds optical density starts at the screening; one that holds
HbO/HbR is screened on saturation and prior bad marks only, then filtered).
Excluded pairs stay in the output, listed in ``info["bads"]`` as MNE expects.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import mne
import pandas as pd

from .config import PreprocessConfig, config_hash, load_analysis_config
from .errors import UserError
from .filters import bandpass
from .io import atomic_dir
from .io.raw import signal_kind
from .mbll import beer_lambert, optical_density
from .motion import tddr, wavelet_motion_correction
from .nirs import source_path
from .quality import build_qc_table, excluded_channels

logger = logging.getLogger(__name__)

__all__ = ["OUTPUT_FILES", "PreprocessResult", "load_config", "preprocess", "write_result"]

_KIND_TEXT = {"intensity": "raw intensity", "od": "optical density", "haemo": "HbO/HbR"}


@dataclass(frozen=True)
class PreprocessResult:
    """What :func:`preprocess` returns.

    Attributes
    ----------
    haemo : mne.io.BaseRaw
        HbO/HbR concentration changes in mol/L (``"S1_D1 hbo"``, ``"S1_D1 hbr"``
        channels), motion corrected and band-passed; the channels of excluded
        pairs are listed in ``haemo.info["bads"]`` (they are not dropped).
    od : mne.io.BaseRaw or None
        The optical density that went into the Beer-Lambert step (after motion
        correction and filtering), same ``bads``; None when the input already
        held HbO/HbR.
    qc : pandas.DataFrame
        The QC table (:func:`nirsflow.quality.qc_table`), one row per pair.
    summary : dict
        JSON-serialisable record of the run: ``source`` (file or None),
        ``input`` ("intensity", "od" or "haemo"), ``sfreq_hz``, ``duration_s``,
        ``n_pairs``, ``n_kept``, ``n_excluded``, ``n_short``, ``excluded``
        ({pair: reason}), ``steps`` (list of {"step", "status", "detail"}),
        ``config`` (the resolved :class:`PreprocessConfig`) and ``config_hash``.
    """

    haemo: mne.io.BaseRaw
    od: mne.io.BaseRaw | None
    qc: pd.DataFrame
    summary: dict = field(default_factory=dict)

    def summary_text(self, *, max_listed: int = 20) -> str:
        """The summary as one screen of text: input, steps, kept and excluded pairs."""
        s = self.summary
        lines = [
            f"recording: {s['source'] or '<in memory>'}",
            f"input: {_KIND_TEXT[s['input']]}, {s['n_pairs']} source-detector pairs, "
            f"{s['duration_s']:.1f} s at {s['sfreq_hz']:.2f} Hz",
            "steps:",
        ]
        for step in s["steps"]:
            lines.append(f"  {step['step']:<18} {step['status']:<8} {step['detail']}")
        lines.append(
            f"kept: {s['n_kept']} of {s['n_pairs']} pairs; excluded: {s['n_excluded']}; "
            f"short channels (< {s['config']['quality']['short_distance_mm']:g} mm): {s['n_short']}"
        )
        for k, (name, reason) in enumerate(s["excluded"].items()):
            if k == max_listed:
                lines.append(f"  ... and {s['n_excluded'] - max_listed} more (see the QC table)")
                break
            lines.append(f"  {name:<10} {reason}")
        lines.append(f"config hash: {s['config_hash']}")
        return "\n".join(lines) + "\n"


def preprocess(
    raw: mne.io.BaseRaw, config: PreprocessConfig | None = None
) -> PreprocessResult:
    """Preprocess one recording as the paper does (section IV-C).

    Parameters
    ----------
    raw : mne.io.BaseRaw
        Raw intensity, optical density or HbO/HbR (e.g. from
        :func:`nirsflow.io.read_raw`); not modified.
    config : PreprocessConfig, optional
        Every step's parameters; the defaults are the paper's.

    Returns
    -------
    result : PreprocessResult

    Raises
    ------
    UserError
        If the recording is not fNIRS of one kind, holds NaNs, or a step's
        domain check fails (e.g. no optode positions for the Beer-Lambert law).
    """
    cfg = PreprocessConfig() if config is None else config
    if not isinstance(cfg, PreprocessConfig):
        raise TypeError(f"config must be a PreprocessConfig, not {type(cfg).__name__}")
    kind = signal_kind(raw)
    steps: list[dict] = []

    if kind == "intensity":
        od = optical_density(raw)
        steps.append(_step("optical_density", "applied", "OD = -ln(I / mean I)"))
    else:
        od = raw.copy().load_data() if kind == "od" else None
        steps.append(_step("optical_density", "skipped", f"input is {_KIND_TEXT[kind]}"))

    qc = build_qc_table(raw, od, cfg.quality)
    screened = "SCI, saturation" if od is not None else "saturation only (no wavelengths)"
    steps.append(
        _step(
            "quality",
            "applied",
            f"{screened}: SCI < {cfg.quality.sci_threshold:g} or saturated > "
            f"{cfg.quality.max_saturated_fraction:.0%} excluded"
            + (f", PSP < {cfg.quality.psp_threshold:g} excluded" if cfg.quality.exclude_on_psp else ""),
        )
    )
    # Every pair runs through the remaining steps (MNE's Beer-Lambert refuses a
    # recording whose channels are all bad); the exclusions are marked at the end.
    signal = od if od is not None else raw.copy().load_data()

    if od is None:
        steps.append(_step("motion", "skipped", "motion correction runs on optical density"))
    else:
        signal = _motion(signal, cfg, steps)

    if cfg.filter.enabled:
        signal = bandpass(signal, l_freq=cfg.filter.l_freq, h_freq=cfg.filter.h_freq)
        steps.append(
            _step("filter", "applied", f"FIR band-pass {_band_text(cfg.filter.l_freq, cfg.filter.h_freq)}")
        )
    else:
        steps.append(_step("filter", "skipped", "disabled in the config"))

    if od is None:
        haemo = signal
        steps.append(_step("beer_lambert", "skipped", "input is HbO/HbR"))
        od_out = None
    else:
        if cfg.mbll.dpf == "age":
            haemo = beer_lambert(signal, age_years=cfg.mbll.age_years)
            detail = f"DPF of Scholkmann & Wolf 2013 at age {cfg.mbll.age_years:g} years"
        else:
            haemo = beer_lambert(signal, ppf=cfg.mbll.ppf)
            detail = f"partial pathlength factor {cfg.mbll.ppf:g}"
        steps.append(_step("beer_lambert", "applied", detail))
        od_out = signal
        od_out.info["bads"] = excluded_channels(od_out, qc)
    haemo.info["bads"] = excluded_channels(haemo, qc)

    excluded = dict(zip(qc.loc[~qc["kept"], "channel"], qc.loc[~qc["kept"], "reason"]))
    summary = {
        "source": source_path(raw),
        "input": kind,
        "sfreq_hz": float(raw.info["sfreq"]),
        "duration_s": float(raw.n_times / raw.info["sfreq"]),
        "n_pairs": len(qc),
        "n_kept": int(qc["kept"].sum()),
        "n_excluded": len(excluded),
        "n_short": int(qc["is_short"].sum()),
        "excluded": excluded,
        "steps": steps,
        "config": cfg.model_dump(mode="json"),
        "config_hash": config_hash(cfg),
    }
    if summary["n_kept"] == 0:
        logger.warning("%s: no source-detector pair passed the screening", summary["source"])
    logger.info("kept %d of %d pairs", summary["n_kept"], summary["n_pairs"])
    return PreprocessResult(haemo=haemo, od=od_out, qc=qc, summary=summary)


def _motion(od: mne.io.BaseRaw, cfg: PreprocessConfig, steps: list[dict]) -> mne.io.BaseRaw:
    m = cfg.motion
    if m.method == "none":
        steps.append(_step("motion", "skipped", "method = 'none'"))
        return od
    if m.method == "wavelet":
        steps.append(
            _step("motion", "applied", f"wavelet ({m.wavelet}, level {m.level}, k = {m.iqr:g} IQR)")
        )
        return wavelet_motion_correction(od, iqr=m.iqr, wavelet=m.wavelet, level=m.level)
    if m.method == "tddr":
        steps.append(_step("motion", "applied", "TDDR (Fishburn et al. 2019)"))
        return tddr(od)
    raise AssertionError(f"unhandled motion method {m.method!r}")


def _step(name: str, status: str, detail: str) -> dict:
    return {"step": name, "status": status, "detail": detail}


def _band_text(l_freq: float | None, h_freq: float | None) -> str:
    if l_freq is None:
        return f"low-pass {h_freq:g} Hz"
    if h_freq is None:
        return f"high-pass {l_freq:g} Hz"
    return f"{l_freq:g}-{h_freq:g} Hz"


def load_config(path: str | os.PathLike) -> PreprocessConfig:
    """Read the preprocessing configuration from a TOML file.

    Two layouts are accepted: a file of :class:`PreprocessConfig` sections
    (``[quality]``, ``[motion]``, ``[filter]``, ``[mbll]``), or a whole
    :class:`nirsflow.config.AnalysisConfig` file (``[preprocess.quality]``, ...,
    ``[glm]``), of which the ``preprocess`` part is used. Unknown keys are errors.

    Raises
    ------
    UserError
        Missing file, invalid TOML, unknown key or out-of-range value.
    """
    return load_analysis_config(path, section="preprocess").preprocess


#: Files :func:`write_result` writes into the output folder.
OUTPUT_FILES = ("haemo.snirf", "qc.csv", "channels.tsv", "summary.txt", "summary.json")


def write_result(result: PreprocessResult, out_dir: str | os.PathLike) -> Path:
    """Write a :class:`PreprocessResult` into ``out_dir``, atomically.

    The folder is built beside ``out_dir`` and swapped in only once every file
    is complete (:func:`nirsflow.io.atomic_dir`): a failure leaves no
    ``out_dir`` (or the previous one untouched).

    Files
    -----
    - ``haemo.snirf``: the HbO/HbR recording (SNIRF 1.1 via
      ``mne_nirs.io.write_raw_snirf``; reads back with
      :func:`nirsflow.io.read_raw` sample for sample). SNIRF has no bad-channel
      field, so the exclusions are in the next two files.
    - ``qc.csv``: the QC table (columns of :data:`nirsflow.quality.QC_COLUMNS`).
    - ``channels.tsv``: BIDS channels file (name, type, units, status,
      status_description) of ``haemo.snirf``, ``status`` = good/bad.
    - ``summary.txt``: :meth:`PreprocessResult.summary_text`.
    - ``summary.json``: :attr:`PreprocessResult.summary` with the resolved config.

    Returns
    -------
    out_dir : Path

    Raises
    ------
    UserError
        If ``out_dir`` exists and holds files other than these (it would be
        replaced), or cannot be written (nothing is left behind).
    """
    from mne_nirs.io import write_raw_snirf

    out_dir = Path(out_dir)
    if out_dir.exists():
        foreign = sorted(p.name for p in out_dir.iterdir()) if out_dir.is_dir() else [out_dir.name]
        foreign = [name for name in foreign if name not in OUTPUT_FILES]
        if foreign:
            raise UserError(
                f"output folder exists and holds other files ({', '.join(foreign[:3])})",
                path=out_dir,
                hint="give a new folder, or one written by an earlier 'nirsflow preprocess'",
            )
    haemo = result.haemo
    if haemo.info["meas_date"] is None or not haemo.info.get("subject_info"):
        haemo = haemo.copy()  # the SNIRF writer needs both; MNE's NIRx fallback date
        if haemo.info["meas_date"] is None:
            haemo.set_meas_date(datetime(2000, 1, 1, tzinfo=UTC))
        if not haemo.info.get("subject_info"):
            haemo.info["subject_info"] = {"his_id": "unknown"}
    try:
        with atomic_dir(out_dir) as tmp:
            write_raw_snirf(haemo, str(tmp / "haemo.snirf"))
            result.qc.to_csv(tmp / "qc.csv", index=False, float_format="%.6g")
            _channels_table(result).to_csv(tmp / "channels.tsv", sep="\t", index=False, na_rep="n/a")
            (tmp / "summary.txt").write_text(result.summary_text(), encoding="utf-8")
            (tmp / "summary.json").write_text(
                json.dumps(result.summary, indent=2, sort_keys=False) + "\n", encoding="utf-8"
            )
    except OSError as err:
        raise UserError(
            f"cannot write the output ({err.strerror or err})",
            path=out_dir,
            hint="check that the folder is writable and the disk has space",
        ) from None
    return out_dir


def _channels_table(result: PreprocessResult) -> pd.DataFrame:
    haemo = result.haemo
    reasons = dict(zip(result.qc["channel"], result.qc["reason"]))
    bads = set(haemo.info["bads"])
    rows = []
    for name, ch_type in zip(haemo.ch_names, haemo.get_channel_types()):
        pair = name.split(" ")[0]
        rows.append(
            {
                "name": name,
                "type": "NIRSCWHBO" if ch_type == "hbo" else "NIRSCWHBR" if ch_type == "hbr" else ch_type,
                "units": "mol/L" if ch_type in ("hbo", "hbr") else "n/a",
                "status": "bad" if name in bads else "good",
                "status_description": reasons.get(pair, "") or "n/a",
            }
        )
    return pd.DataFrame(rows)
