"""The shared design matrix of a first-level fNIRS GLM (paper IV-D).

Y = Xβ + Zγ + ε: ``make_design_matrix`` builds the part shared by every
channel, i.e. the condition regressors (trial boxcars ⊗ canonical HRF, see
:mod:`._hrf`), the drift terms and the constant. The short-separation
regressors of Z differ per channel (nearest short channel) or per chroma
(mean, principal components); :mod:`._short` adds them inside
:func:`nirsflow.glm.fit_glm`.
"""

from __future__ import annotations

import logging

import mne
import numpy as np
import pandas as pd

from ..config import GLMConfig
from ..errors import UserError
from ..filters import bandpass_array
from ._hrf import condition_regressors

logger = logging.getLogger(__name__)

EVENT_COLUMNS = ("onset", "duration", "trial_type")
_NUISANCE_PREFIXES = ("drift_", "short_")


def is_nuisance(name: str) -> bool:
    """Whether a design column is a nuisance regressor (drift, short channel, constant)."""
    return name == "constant" or name.startswith(_NUISANCE_PREFIXES)


def events_table(
    raw: mne.io.BaseRaw, events: pd.DataFrame | None = None, *, stim_duration: float | None = None
) -> pd.DataFrame:
    """The trials as a DataFrame ``onset, duration, trial_type`` on ``raw.times``.

    Parameters
    ----------
    raw : mne.io.Raw
        The recording; its annotations are used when ``events`` is None
        (``BAD_*`` and ``EDGE*`` annotations are skipped; onsets are shifted by
        ``raw.first_time`` as MNE-NIRS does).
    events : DataFrame, optional
        BIDS events (onset and duration in seconds from the first sample).
    stim_duration : float, optional
        Replace every duration by this value (seconds).

    Returns
    -------
    DataFrame
        Columns ``onset``, ``duration``, ``trial_type`` (+ ``modulation`` if given),
        only the trials that start within the recording.
    """
    if events is None:
        ann = raw.annotations
        table = pd.DataFrame(
            {
                "onset": np.asarray(ann.onset, float) - raw.first_time,
                "duration": np.asarray(ann.duration, float),
                "trial_type": [str(d) for d in ann.description],
            }
        )
        skip = table["trial_type"].str.upper().str.startswith(("BAD", "EDGE"))
        table = table[~skip].reset_index(drop=True)
    else:
        missing = [c for c in EVENT_COLUMNS if c not in events.columns]
        if missing:
            raise UserError(
                f"events lack column(s) {', '.join(missing)}",
                hint="events need onset, duration and trial_type (BIDS events.tsv)",
            )
        keep = [*EVENT_COLUMNS, *(["modulation"] if "modulation" in events else [])]
        table = events[keep].copy()
        table["trial_type"] = table["trial_type"].astype(str)
        for col in ("onset", "duration"):
            table[col] = pd.to_numeric(table[col], errors="coerce")
        if table[["onset", "duration"]].isna().any().any():
            raise UserError("events have non-numeric or missing onset/duration")
    if stim_duration is not None:
        table["duration"] = float(stim_duration)
    if (table["duration"] < 0).any():
        raise UserError("events have negative durations")
    t_end = raw.times[-1]
    inside = (table["onset"] >= 0) & (table["onset"] <= t_end)
    if not inside.all():
        logger.warning("%d event(s) outside the recording (0-%.1f s) ignored", (~inside).sum(), t_end)
        table = table[inside].reset_index(drop=True)
    if table.empty:
        raise UserError("no events within the recording", hint="check the events' onsets")
    return table


def drift_regressors(
    frame_times: np.ndarray, *, drift: str = "polynomial", order: int = 1, high_pass: float = 0.01
) -> pd.DataFrame:
    """Drift terms and the constant.

    Parameters
    ----------
    frame_times : ndarray of shape (n_times,)
        Sample times in seconds, evenly spaced.
    drift : {"polynomial", "dct", "none"}
        Legendre polynomials P1..P_order of time mapped to [-1, 1] (orthogonal,
        as the NIRS toolbox's ``ar_irls.m`` advises over raw powers of t), or the
        SPM discrete cosine set cos(π k (i + ½) / n), k = 1..K,
        K = floor(2 n f_c / fs) (``spm_dctmtx``), or nothing.
    order : int
        Highest Legendre order.
    high_pass : float
        DCT cut-off in Hz.

    Returns
    -------
    DataFrame of shape (n_times, n_drift + 1)
        Columns ``drift_1`` ... and ``constant`` (last).
    """
    n = frame_times.size
    cols: dict[str, np.ndarray] = {}
    if drift == "polynomial" and order > 0:
        span = frame_times[-1] - frame_times[0]
        x = 2.0 * (frame_times - frame_times[0]) / span - 1.0
        vander = np.polynomial.legendre.legvander(x, order)
        for k in range(1, order + 1):
            cols[f"drift_{k}"] = vander[:, k]
    elif drift == "dct":
        fs = (n - 1) / (frame_times[-1] - frame_times[0])
        n_basis = int(np.floor(2.0 * n * high_pass / fs))
        i = np.arange(n)
        for k in range(1, n_basis + 1):
            cols[f"drift_{k}"] = np.cos(np.pi * k * (i + 0.5) / n)
    cols["constant"] = np.ones(n)
    return pd.DataFrame(cols, index=pd.Index(frame_times, name="time"))


def filter_like_data(cond: pd.DataFrame, info: mne.Info) -> pd.DataFrame:
    """Condition regressors passed through the band the recording was filtered to.

    The band is MNE's record of it (``info["highpass"]``, ``info["lowpass"]``,
    set by :meth:`mne.io.Raw.filter`); the FIR is :func:`nirsflow.filters.bandpass_array`,
    the same design as the preprocessing's band-pass. A recording that was
    not high-passed (``highpass`` 0) is returned unchanged: then only a low-pass
    could apply, which hardly changes a hemodynamic regressor.
    """
    sfreq = info["sfreq"]
    l_freq = info["highpass"] or None
    if l_freq is None:
        return cond
    nyquist = sfreq / 2
    h_freq = info["lowpass"] if info["lowpass"] < 0.95 * nyquist else None
    # The preprocessing's transition bands (0.02 / 0.05 Hz), narrowed where a band edge
    # leaves no room for them (MNE records the edges of a filter, not its transitions).
    l_trans = min(0.02, l_freq)
    h_trans = None if h_freq is None else min(0.05, nyquist - h_freq)
    filtered = bandpass_array(
        cond.to_numpy(float), sfreq, l_freq=l_freq, h_freq=h_freq,
        l_trans_bandwidth=l_trans, h_trans_bandwidth=h_trans if h_trans else 0.05,
    )
    logger.info("design: condition regressors band-passed like the data (%s-%s Hz)",
                l_freq, h_freq)
    return pd.DataFrame(filtered, index=cond.index, columns=cond.columns)


def make_design_matrix(
    raw_haemo: mne.io.BaseRaw, events: pd.DataFrame | None = None, config: GLMConfig | None = None
) -> pd.DataFrame:
    """The design matrix shared by every channel: conditions, drift, constant.

    Parameters
    ----------
    raw_haemo : mne.io.Raw
        Haemoglobin recording (only its sample times and annotations are used).
    events : DataFrame, optional
        ``onset, duration, trial_type`` in seconds from the first sample;
        default: the recording's annotations.
    config : GLMConfig, optional
        ``hrf``, ``oversampling``, ``stim_duration``, ``drift``, ``drift_order``,
        ``high_pass`` are used.

    Returns
    -------
    DataFrame of shape (n_times, n_conditions + n_drift + 1)
        Index: time in seconds. Columns: the conditions (sorted), ``drift_*``,
        ``constant``. Short-channel regressors are added per channel by
        :func:`nirsflow.glm.fit_glm`.
    """
    config = GLMConfig() if config is None else config
    frame_times = raw_haemo.times
    table = events_table(raw_haemo, events, stim_duration=config.stim_duration)
    cond = condition_regressors(
        table, frame_times, hrf=config.hrf, oversampling=config.oversampling
    )
    clash = [c for c in cond.columns if is_nuisance(c)]
    if clash:
        raise UserError(
            f"trial_type(s) {', '.join(clash)} clash with nuisance regressor names",
            hint="rename them: 'constant', 'drift_*' and 'short_*' are reserved",
        )
    empty = [c for c in cond.columns if not np.any(cond[c].to_numpy())]
    if empty:
        raise UserError(f"condition(s) {', '.join(empty)} have no response within the recording")
    if config.filter_design:
        cond = filter_like_data(cond, raw_haemo.info)
    drift = drift_regressors(
        frame_times, drift=config.drift, order=config.drift_order, high_pass=config.high_pass
    )
    design = pd.concat([cond, drift], axis=1)
    if design.shape[1] >= frame_times.size:
        raise UserError(
            f"design has {design.shape[1]} columns for {frame_times.size} samples",
            hint="use fewer conditions or drift terms",
        )
    return design
