"""Modified Beer-Lambert law (paper IV-C, eq. 1) and its inverse.

    [ΔHbO(t), ΔHbR(t)]ᵀ = (E · d · DPF)⁻¹ [ΔOD^λ1(t), ΔOD^λ2(t)]ᵀ

E: extinction coefficients (Prahl, see :mod:`._extinction`), d: source-detector
distance from the montage (m), DPF: the partial pathlength factor (fixed, MNE's
``ppf``) or the age-dependent differential pathlength factor of Scholkmann & Wolf
(2013). The forward direction goes through
:func:`mne.preprocessing.nirs.beer_lambert_law`; the inverse (concentration ->
optical density, for synthetic recordings) is written here with the same table
and units, and the two are tested against each other.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import mne
import numpy as np
from mne.io import BaseRaw
from numpy.typing import ArrayLike

from nirsflow.errors import UserError

from ..nirs import channel_wavelengths, fnirs_picks, require_finite, source_path
from ._dpf import dpf_scholkmann_wolf
from ._extinction import NATURAL_LOG_FACTOR, extinction_coefficients

logger = logging.getLogger(__name__)

_WHAT = "The Beer-Lambert law"


def _pathlength_factors(
    wavelengths_nm: np.ndarray, ppf: float | Sequence[float], age_years: float | None
) -> np.ndarray:
    """One pathlength factor per wavelength (ascending wavelengths), shape (n_wl,)."""
    if age_years is not None:
        return np.asarray(dpf_scholkmann_wolf(wavelengths_nm, age_years), float)
    factors = np.asarray(ppf, float)
    if factors.ndim == 0:
        factors = np.full(len(wavelengths_nm), float(factors))
    if factors.shape != (len(wavelengths_nm),):
        raise UserError(
            f"ppf must be one number or one per wavelength ({len(wavelengths_nm)}: "
            f"{wavelengths_nm.astype(int).tolist()} nm), got {np.asarray(ppf).tolist()}",
            hint="set [preprocess.mbll] ppf to a single number",
        )
    if not np.all(np.isfinite(factors) & (factors > 0)):
        raise UserError(f"ppf must be positive, got {factors.tolist()}")
    return factors


def beer_lambert(
    raw_od: BaseRaw, *, ppf: float | Sequence[float] = 6.0, age_years: float | None = None
) -> BaseRaw:
    """Convert optical density to HbO / HbR concentration changes (modified Beer-Lambert).

    Through :func:`mne.preprocessing.nirs.beer_lambert_law`: per source-detector
    pair, ``Δc = pinv(0.2303 · E · d · ppf) · ΔOD · 1e-3`` with E the decadic
    extinction coefficients (cm⁻¹/M, Prahl), d the source-detector distance in
    metres from the montage, giving mol/L.

    Parameters
    ----------
    raw_od : mne.io.BaseRaw
        Optical density (``fnirs_od`` channels, pairs ordered as MNE reads them).
    ppf : float or sequence of float, default=6.0
        Partial pathlength factor, one value or one per wavelength in ascending
        wavelength order. Ignored when ``age_years`` is given.
    age_years : float, optional
        Participant's age in years; if given, the pathlength factor of each
        wavelength is the DPF of Scholkmann & Wolf (2013) (no partial-volume
        correction).

    Returns
    -------
    raw_hb : mne.io.BaseRaw
        A copy with ``"S1_D1 hbo"``, ``"S1_D1 hbr"``, ... channels in mol/L.

    Raises
    ------
    UserError
        If the data are not optical density, hold NaNs, have no usable
        source-detector distances, or ``ppf`` does not fit the wavelengths.
    """
    picks = fnirs_picks(raw_od, ("fnirs_od",), what=_WHAT)
    require_finite(raw_od, picks, what=_WHAT)
    wavelengths = np.unique(channel_wavelengths(raw_od, picks))
    if wavelengths.size < 2:
        raise UserError(
            f"{_WHAT} needs two or more wavelengths, the recording has "
            f"{wavelengths.astype(int).tolist()} nm",
            path=source_path(raw_od),
        )
    extinction_coefficients(wavelengths)  # checks the wavelengths lie in the table
    distances = mne.preprocessing.nirs.source_detector_distances(raw_od.info, picks=picks)
    usable = np.isfinite(distances) & (distances > 0)
    if not usable.any():
        raise UserError(
            "source-detector distances are all zero or missing",
            path=source_path(raw_od),
            hint="the recording needs optode positions (a montage) for the Beer-Lambert law",
        )
    factors = _pathlength_factors(wavelengths, ppf, age_years)
    logger.debug("Beer-Lambert: wavelengths %s nm, pathlength factors %s", wavelengths, factors)
    return mne.preprocessing.nirs.beer_lambert_law(raw_od, ppf=factors)


def concentration_to_od(
    hbo: ArrayLike,
    hbr: ArrayLike,
    *,
    wavelengths_nm: ArrayLike,
    distance_m: float | ArrayLike,
    ppf: float | Sequence[float],
) -> np.ndarray:
    """Optical density changes produced by HbO / HbR changes (inverse MBLL).

    ``ΔOD_λ = 0.2303 · 1e3 · d · ppf_λ · (ε_λ,HbO · ΔHbO + ε_λ,HbR · ΔHbR)``, the
    exact inverse of :func:`beer_lambert` (same Prahl table, same units).

    Parameters
    ----------
    hbo, hbr : array-like of shape (n_times,) or (n_channels, n_times)
        Concentration changes in mol/L (as MNE's hbo/hbr channels).
    wavelengths_nm : array-like of shape (n_wl,)
        Wavelengths in nm.
    distance_m : float or array-like of shape (n_channels,)
        Source-detector distance(s) in metres.
    ppf : float or sequence of float of shape (n_wl,)
        Pathlength factor per wavelength (e.g. :func:`dpf_scholkmann_wolf`).

    Returns
    -------
    od : ndarray of shape (n_wl, n_times) or (n_wl, n_channels, n_times)
        Optical density changes (natural log, dimensionless).
    """
    hbo = np.asarray(hbo, float)
    hbr = np.asarray(hbr, float)
    if hbo.shape != hbr.shape or hbo.ndim not in (1, 2):
        raise ValueError(f"hbo {hbo.shape} and hbr {hbr.shape} must share a 1-D or 2-D shape")
    wl = np.atleast_1d(np.asarray(wavelengths_nm, float))
    eps = extinction_coefficients(wl)  # (n_wl, 2)
    factors = _pathlength_factors(wl, ppf, None)  # (n_wl,)
    d = np.asarray(distance_m, float)
    if hbo.ndim == 1 and d.ndim != 0:
        raise ValueError("one distance for a single channel")
    if hbo.ndim == 2:
        d = np.broadcast_to(d, hbo.shape[:1])[:, np.newaxis]  # (n_channels, 1)
    # absorption per mol/L: 0.2303 per (m · mM) · 1e3 mM/M
    scale = NATURAL_LOG_FACTOR * 1e3 * factors  # (n_wl,)
    expand = (slice(None),) + (np.newaxis,) * hbo.ndim
    return scale[expand] * d * (eps[:, 0][expand] * hbo + eps[:, 1][expand] * hbr)
