"""Peak spectral power of the cardiac cross-correlation (PHOEBE).

Pollonini L, Bortfeld H, Oghalai JS (2016). PHOEBE: a method for real time
mapping of optodes-scalp coupling in functional near-infrared spectroscopy.
Biomed Opt Express 7(12):5104-5119. doi:10.1364/BOE.7.005104

Computed as mne-nirs' ``mne_nirs.preprocessing.peak_power`` does, for every
pair and window at once: in each window of ``time_window`` seconds, the two
cardiac-band wavelengths are divided by their standard deviation, cross
correlated (all lags, divided by the window length), and the maximum of the
Hamming-windowed periodogram of that cross-correlation is the window's PSP.
"""

from __future__ import annotations

import mne
import numpy as np
from scipy.signal import fftconvolve, periodogram

from ._band import cardiac_band
from ._pairs import fnirs_pairs, pair_matrix


def peak_power(
    raw_od: mne.io.BaseRaw, *, time_window: float = 10.0, filtered: np.ndarray | None = None
) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Peak spectral power of every channel in consecutive windows.

    Parameters
    ----------
    raw_od : mne.io.BaseRaw
        Optical density with exactly two wavelengths per pair.
    time_window : float, default=10.0
        Window length in seconds (PHOEBE's 10 s).
    filtered : ndarray of shape (n_channels, n_times), optional
        ``cardiac_band`` of ``raw_od``'s data, if already computed.

    Returns
    -------
    scores : ndarray of shape (n_channels, n_windows)
        PSP per channel and window (both channels of a pair share it); rows of
        channels that are not fNIRS are NaN. ``n_windows`` is
        ``floor(n_times / ceil(time_window * sfreq))``; 0 if the recording is
        shorter than one window.
    times : list of (float, float)
        Start and end time (s) of each window, as mne-nirs reports them.

    Notes
    -----
    As in mne-nirs, a window ending on the last sample is one sample short
    (mne-nirs clips the end index to ``n_times - 1``).
    """
    sfreq = raw_od.info["sfreq"]
    picks = pair_matrix(fnirs_pairs(raw_od.info))
    if picks.shape[1] != 2:
        raise ValueError("peak power needs exactly two wavelengths per pair")
    if filtered is None:
        filtered = cardiac_band(raw_od.get_data(), sfreq)
    n_times = filtered.shape[1]
    ws = int(np.ceil(time_window * sfreq))
    n_windows = n_times // ws
    scores = np.full((len(raw_od.ch_names), n_windows), np.nan)
    times = []
    if n_windows == 0:
        return scores, times
    starts = np.arange(n_windows) * ws
    ends = np.minimum(starts + ws, n_times - 1)
    times = [(float(raw_od.times[s]), float(raw_od.times[e])) for s, e in zip(starts, ends)]
    pair_scores = np.empty((picks.shape[0], n_windows))
    full = ends - starts == ws
    n_full = int(full.sum())  # only the last window can be short
    if n_full:
        seg = filtered[:, : n_full * ws].reshape(filtered.shape[0], n_full, ws)
        pair_scores[:, :n_full] = _window_psp(seg[picks[:, 0]], seg[picks[:, 1]], ws, sfreq)
    if n_full < n_windows:
        seg = filtered[:, starts[-1] : ends[-1]][:, None, :]
        pair_scores[:, -1:] = _window_psp(seg[picks[:, 0]], seg[picks[:, 1]], ws, sfreq)
    scores[picks[:, 0]] = pair_scores
    scores[picks[:, 1]] = pair_scores
    return scores, times


def _window_psp(c1: np.ndarray, c2: np.ndarray, ws: int, sfreq: float) -> np.ndarray:
    """PSP of windows of shape (n_pairs, n_windows, n) -> (n_pairs, n_windows)."""
    s1 = c1.std(axis=-1, keepdims=True)
    s2 = c2.std(axis=-1, keepdims=True)
    c1 = c1 / np.where(s1 == 0, 1.0, s1)
    c2 = c2 / np.where(s2 == 0, 1.0, s2)
    xcorr = fftconvolve(c1, c2[..., ::-1], mode="full", axes=-1) / ws
    _, pxx = periodogram(xcorr, fs=sfreq, window="hamming", axis=-1)
    return pxx.max(axis=-1)
