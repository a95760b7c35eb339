"""FIR band-pass of fNIRS signals (paper IV-C: 0.04-0.15 Hz), through MNE.

The paper band-passes "using a finite impulse response (FIR) filter between
0.04 Hz and 0.15 Hz to attenuate slow drifts, cardiac pulsation, and respiratory
noise". The design is MNE's :meth:`mne.io.Raw.filter` with ``method="fir"``,
``fir_design="firwin"`` (windowed-sinc, Hamming window), ``phase="zero"``
(the linear-phase filter's delay is compensated, so the output is not shifted
in time) and explicit transition bands, because MNE's automatic ones (2 Hz wide
at the upper edge) would let respiration (~0.25 Hz) and even the cardiac
pulsation (~1 Hz at 10 Hz sampling) through:

- lower transition 0.02 Hz: stop-band below 0.02 Hz, -6 dB at 0.03 Hz;
- upper transition 0.05 Hz: -6 dB at 0.175 Hz, stop-band above 0.20 Hz.

The filter length is MNE's ``"auto"``: 3.3 / (narrowest transition) = 165 s.
Recordings shorter than that are filtered with MNE's warning about distortion
(logged here); the band-pass is then not meaningful.
"""

from __future__ import annotations

import logging

import mne
import numpy as np
from mne.io import BaseRaw

from nirsflow.errors import UserError
from nirsflow.nirs import FNIRS_TYPES, fnirs_picks, require_finite

logger = logging.getLogger(__name__)

#: MNE's automatic FIR length for the Hamming window: 3.3 / transition bandwidth (s).
_HAMMING_LENGTH_FACTOR = 3.3


def bandpass(
    raw: BaseRaw,
    *,
    l_freq: float | None = 0.04,
    h_freq: float | None = 0.15,
    l_trans_bandwidth: float = 0.02,
    h_trans_bandwidth: float = 0.05,
) -> BaseRaw:
    """Zero-phase FIR band-pass of the fNIRS channels.

    Parameters
    ----------
    raw : mne.io.BaseRaw
        fNIRS recording (optical density in the paper's pipeline; intensity or
        haemoglobin are accepted too). Only fNIRS channels are filtered.
    l_freq : float or None, default=0.04
        Lower pass-band edge in Hz; None for a low-pass only.
    h_freq : float or None, default=0.15
        Upper pass-band edge in Hz; None for a high-pass only.
    l_trans_bandwidth : float, default=0.02
        Width of the lower transition band in Hz (stop-band edge ``l_freq - l_trans``).
    h_trans_bandwidth : float, default=0.05
        Width of the upper transition band in Hz (stop-band edge ``h_freq + h_trans``).

    Returns
    -------
    raw_filtered : mne.io.BaseRaw
        A filtered copy.

    Raises
    ------
    UserError
        If there are no fNIRS channels, NaNs in the data, or the band does not fit
        the sampling rate.
    """
    picks = fnirs_picks(raw, tuple(FNIRS_TYPES), what="The band-pass filter")
    require_finite(raw, picks, what="The band-pass filter")
    nyquist = raw.info["sfreq"] / 2
    if l_freq is None and h_freq is None:
        raise UserError("band-pass needs l_freq, h_freq or both", hint="set [preprocess.filter]")
    if l_freq is not None and l_freq - l_trans_bandwidth < 0:
        raise UserError(
            f"l_freq {l_freq} Hz is below its transition band ({l_trans_bandwidth} Hz)",
            hint="raise l_freq or narrow l_trans_bandwidth",
        )
    if h_freq is not None and h_freq + h_trans_bandwidth > nyquist:
        raise UserError(
            f"h_freq {h_freq} Hz plus its transition band exceeds the Nyquist frequency "
            f"({nyquist:g} Hz)",
            hint="lower h_freq or disable the low-pass",
        )
    if l_freq is not None and h_freq is not None and not l_freq < h_freq:
        raise UserError(f"l_freq {l_freq} Hz must be below h_freq {h_freq} Hz")
    transitions = [
        t for f, t in ((l_freq, l_trans_bandwidth), (h_freq, h_trans_bandwidth)) if f is not None
    ]
    filter_s = _HAMMING_LENGTH_FACTOR / min(transitions)
    duration_s = raw.n_times / raw.info["sfreq"]
    if duration_s < filter_s:
        logger.warning(
            "band-pass: the recording (%.1f s) is shorter than the FIR filter (%.1f s); "
            "the filtered signal is dominated by edge effects",
            duration_s,
            filter_s,
        )
    raw = raw.copy().load_data()
    raw.filter(l_freq, h_freq, picks=picks,
               **_fir_design(l_freq, h_freq, l_trans_bandwidth, h_trans_bandwidth))
    return raw


def _fir_design(
    l_freq: float | None, h_freq: float | None, l_trans: float, h_trans: float
) -> dict:
    """MNE keyword arguments of the project's FIR (see the module docstring)."""
    return dict(
        method="fir",
        fir_design="firwin",
        fir_window="hamming",
        phase="zero",
        filter_length="auto",
        l_trans_bandwidth=l_trans if l_freq is not None else "auto",
        h_trans_bandwidth=h_trans if h_freq is not None else "auto",
        verbose="error",
    )


def bandpass_array(
    x: np.ndarray,
    sfreq: float,
    *,
    l_freq: float | None,
    h_freq: float | None,
    l_trans_bandwidth: float = 0.02,
    h_trans_bandwidth: float = 0.05,
) -> np.ndarray:
    """The FIR of :func:`bandpass` applied to the columns of an array.

    Used to pass a GLM's task regressors through the filter that the data went
    through (a model must be filtered as its data were, or the band-pass biases
    the betas of slow block responses).

    Parameters
    ----------
    x : ndarray of shape (n_times, n_columns)
    sfreq : float
        Sampling rate, Hz.
    l_freq, h_freq : float or None
        Band edges, Hz (None: that side is not filtered).

    Returns
    -------
    ndarray of shape (n_times, n_columns)
    """
    return mne.filter.filter_data(
        np.ascontiguousarray(np.asarray(x, float).T), sfreq, l_freq, h_freq,
        **_fir_design(l_freq, h_freq, l_trans_bandwidth, h_trans_bandwidth),
    ).T
