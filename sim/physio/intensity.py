"""From concentrations to what the device records: inverse MBLL, coupling, raw intensity.

- The inverse modified Beer-Lambert law (paper IV-C) with the analysis's own
  extinction table and units, :func:`nirsflow.mbll.concentration_to_od`, so
  that the analysis's MBLL inverts the simulator's exactly.
- Raw intensity ``I = I₀ · exp(−ΔOD)`` per channel and wavelength (MNE's
  optical density is ``−ln(I / mean I)``), with ``I₀`` log-normal around a
  long- or short-channel level.
- Poorly coupled channels (Pollonini et al. 2014; REFERENCES.md): light near
  the noise floor, no cardiac pulsation, wavelengths incoherent — their OD is
  independent noise at each wavelength, so their SCI is near 0.
"""

from __future__ import annotations

import numpy as np

from nirsflow.mbll import concentration_to_od

from .config import CouplingConfig
from .noise import band_noise

UM = 1e-6  # mol/L per µM


def hb_to_od(
    hbo_uM: np.ndarray, hbr_uM: np.ndarray, *, distances_m: np.ndarray,
    wavelengths_nm: tuple[float, float], ppf: float,
) -> np.ndarray:
    """ΔOD of each pair at each wavelength, shape (n_pairs, n_wl, n_times).

    Parameters
    ----------
    hbo_uM, hbr_uM : ndarray of shape (n_pairs, n_times)
        Concentration changes in µM.
    distances_m : ndarray of shape (n_pairs,)
        Source-detector distances (m).
    """
    od = concentration_to_od(
        hbo_uM * UM, hbr_uM * UM, wavelengths_nm=wavelengths_nm, distance_m=distances_m,
        ppf=ppf,
    )  # (n_wl, n_pairs, n_times)
    return np.transpose(od, (1, 0, 2))


def decoupled_od(
    rng: np.random.Generator, n_pairs: int, n_wl: int, n_times: int, sfreq: float,
    config: CouplingConfig,
) -> np.ndarray:
    """OD of poorly coupled pairs: independent noise per wavelength, (n_pairs, n_wl, n_times)."""
    if n_pairs == 0:
        return np.zeros((0, n_wl, n_times))
    white = rng.standard_normal((n_pairs * n_wl, n_times))
    slow = band_noise(rng, n_pairs * n_wl, n_times, sfreq, band_hz=(0.005, 0.5))
    od = config.bad_od_sd * (white + slow) / np.sqrt(2.0)
    return od.reshape(n_pairs, n_wl, n_times)


def baseline_intensity(
    rng: np.random.Generator, short: np.ndarray, bad: np.ndarray, n_wl: int,
    config: CouplingConfig,
) -> np.ndarray:
    """``I₀`` per pair and wavelength, shape (n_pairs, n_wl) (arbitrary units, as NIRx volts)."""
    level = np.where(short, config.intensity_short, config.intensity_long)[:, np.newaxis]
    i0 = level * np.exp(rng.normal(0.0, config.intensity_log_sd, (len(short), n_wl)))
    floor = config.noise_floor * rng.uniform(1.0, 3.0, (len(short), n_wl))
    return np.where(bad[:, np.newaxis], floor, i0)


def od_to_intensity(od: np.ndarray, i0: np.ndarray) -> np.ndarray:
    """``I = I₀ · exp(−ΔOD)``; ``od`` (n_pairs, n_wl, n_times), ``i0`` (n_pairs, n_wl)."""
    return i0[..., np.newaxis] * np.exp(-od)
