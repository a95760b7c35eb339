"""Physiological and instrumental noise of fNIRS signals.

Components and default amplitudes follow Scarpa et al. 2013 (NeuroImage
72:106, their synthetic HbO model) and the NIRS toolbox's ``simPhysioNoise``
(frequencies 1 ± 0.1, 0.25 ± 0.025, 0.1 ± 0.01 Hz with a wandering phase):

- cardiac (≈ 1.1 Hz), respiration (≈ 0.25 Hz) and Mayer waves (≈ 0.1 Hz):
  one oscillator each per participant, frequency drawn around its mean, with
  a slowly wandering instantaneous frequency (Ornstein-Uhlenbeck, relative
  SD ``frequency_wander_sd``, time constant 20 s);
- slow drift: sinusoids at 0.002 and 0.01 Hz with random phase, a share of
  it (``drift_shared``) common to all channels (systemic very-low-frequency
  oscillations), the rest per channel;
- white noise per channel;
- a superficial systemic signal — the sum of the oscillators plus a regional
  band-limited part (0.01-0.15 Hz) that differs between scalp regions, so that
  short channels correlate about 0.8 with each other (Wyser et al. 2020:
  0.69-0.92); short channels see it whole, long channels a share of it.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

WANDER_TAU_S = 20.0


def wandering_oscillation(
    rng: np.random.Generator, n_times: int, sfreq: float, freq_hz: float, wander_sd: float
) -> np.ndarray:
    """Unit-amplitude sinusoid whose frequency wanders (OU process), random start phase.

    Returns
    -------
    ndarray of shape (n_times,)
        ``sin(φ(t))``, ``dφ/dt = 2π f0 (1 + u(t))``, ``u`` an OU process of SD ``wander_sd``.
    """
    a = np.exp(-1.0 / (WANDER_TAU_S * sfreq))
    innovations = rng.normal(0.0, wander_sd * np.sqrt(1 - a**2), n_times)
    u = signal.lfilter([1.0], [1.0, -a], innovations)
    phase = rng.uniform(0, 2 * np.pi) + 2 * np.pi * freq_hz * np.cumsum(1.0 + u) / sfreq
    return np.sin(phase)


def band_noise(
    rng: np.random.Generator, n_signals: int, n_times: int, sfreq: float,
    *, band_hz: tuple[float, float] = (0.01, 0.15),
) -> np.ndarray:
    """Gaussian noise band-passed to ``band_hz`` (Butterworth, zero phase), unit SD per row.

    Returns
    -------
    ndarray of shape (n_signals, n_times)
    """
    white = rng.standard_normal((n_signals, n_times))
    sos = signal.butter(2, band_hz, btype="bandpass", fs=sfreq, output="sos")
    out = signal.sosfiltfilt(sos, white, axis=1)
    return out / out.std(axis=1, keepdims=True)


def drift(
    rng: np.random.Generator, n_signals: int, n_times: int, sfreq: float,
    *, freqs_hz: tuple[float, ...], amplitude: np.ndarray,
) -> np.ndarray:
    """Sum of slow sinusoids at ``freqs_hz``, random phase per signal and frequency.

    Parameters
    ----------
    amplitude : ndarray of shape (n_signals, n_freqs)
        Amplitude of each sinusoid in each signal.

    Returns
    -------
    ndarray of shape (n_signals, n_times)
    """
    t = np.arange(n_times) / sfreq
    out = np.zeros((n_signals, n_times))
    for k, f in enumerate(freqs_hz):
        phase = rng.uniform(0, 2 * np.pi, (n_signals, 1))
        out += amplitude[:, k : k + 1] * np.sin(2 * np.pi * f * t[np.newaxis, :] + phase)
    return out
