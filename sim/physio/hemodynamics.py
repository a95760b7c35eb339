"""Task-evoked hemodynamics: recruitment → HbO/HbR time courses.

Each trial's recruitment drives a boxcar over the trial (onset to end)
convolved with the canonical double-gamma HRF (SPM: response gamma of shape
6, undershoot gamma of shape 16 at 1/6 amplitude, unit scale; Friston et al.
1998). The HRF is normalised to unit area so that a long block settles at
the plateau amplitude given by the workload model; HbR follows with the
opposite sign and a smaller amplitude (``hbr_ratio``, about −0.3).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import signal, stats


def canonical_hrf(sfreq: float, *, length_s: float = 32.0) -> np.ndarray:
    """SPM's canonical double-gamma HRF sampled at ``sfreq``, normalised to unit sum.

    Parameters
    ----------
    sfreq : float
        Sampling rate in Hz.
    length_s : float, default=32.0
        Kernel length in seconds.

    Returns
    -------
    hrf : ndarray of shape (n_kernel,)
        ``h(t) = Γ(t; 6, 1) − Γ(t; 16, 1)/6``, summing to 1.
    """
    t = np.arange(0.0, length_s, 1.0 / sfreq)
    h = stats.gamma.pdf(t, 6.0) - stats.gamma.pdf(t, 16.0) / 6.0
    return h / h.sum()


def block_regressors(
    onsets_s: Sequence[float],
    durations_s: Sequence[float],
    amplitudes: np.ndarray,
    *,
    n_times: int,
    sfreq: float,
) -> np.ndarray:
    """Sum of HRF-convolved trial boxcars, one amplitude per trial and signal.

    Parameters
    ----------
    onsets_s, durations_s : sequence of float of length n_trials
        Trial onsets and durations (s) on the recording clock.
    amplitudes : ndarray of shape (n_trials, n_signals)
        Plateau amplitude of each trial in each output signal.
    n_times : int
        Samples in the recording.
    sfreq : float
        Sampling rate (Hz).

    Returns
    -------
    response : ndarray of shape (n_signals, n_times)
    """
    amplitudes = np.asarray(amplitudes, float)
    if amplitudes.ndim != 2 or amplitudes.shape[0] != len(onsets_s):
        raise ValueError(f"amplitudes {amplitudes.shape} must be (n_trials={len(onsets_s)}, n)")
    boxcars = np.zeros((len(onsets_s), n_times))
    t = np.arange(n_times) / sfreq
    for i, (onset, duration) in enumerate(zip(onsets_s, durations_s)):
        boxcars[i] = (t >= onset) & (t < onset + duration)
    hrf = canonical_hrf(sfreq)
    convolved = signal.fftconvolve(boxcars, hrf[np.newaxis, :], axes=1)[:, :n_times]
    return amplitudes.T @ convolved


def convolve_hrf(series: np.ndarray, sfreq: float) -> np.ndarray:
    """Time-varying amplitude(s) ⊗ the canonical HRF (causal, same length).

    Parameters
    ----------
    series : ndarray of shape (n_signals, n_times)
        Amplitude over time of each signal (0 outside trials).
    sfreq : float
        Sampling rate (Hz).

    Returns
    -------
    response : ndarray of shape (n_signals, n_times)
        A constant amplitude held long enough settles at that amplitude (the
        HRF has unit sum), as :func:`block_regressors` for a boxcar.
    """
    series = np.atleast_2d(np.asarray(series, float))
    hrf = canonical_hrf(sfreq)
    return signal.fftconvolve(series, hrf[np.newaxis, :], axes=1)[:, : series.shape[1]]
