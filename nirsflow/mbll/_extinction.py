"""Molar extinction coefficients of oxy- and deoxy-haemoglobin.

Source: S. Prahl, "Tabulated molar extinction coefficient for hemoglobin in
water", Oregon Medical Laser Center (https://omlc.org/spectra/hemoglobin/summary.html),
compiled from W. B. Gratzer and N. Kollias. It is the very table MNE-Python ships
(``mne/data/extinction_coef.mat``, 250-1000 nm in 2 nm steps) and uses in
``mne.preprocessing.nirs.beer_lambert_law``; we read MNE's copy so that both
always agree.

Units: decadic molar extinction coefficient ε in cm⁻¹/M, i.e. the absorbance
``A = log10(I0 / I) = ε · c · l`` for c in mol/L and l in cm.

MNE's conversion to natural-log optical density (``OD = -ln(I / mean I)``),
distances in metres and concentrations in mmol/L multiplies ε by 0.2303
(ln 10 = 2.3026, times 100 cm/m, times 1e-3 M/mM, rounded to four digits as
MNE does): ``ΔOD = 0.2303 · ε · d[m] · ppf · Δc[mM]``, then divides the result
by 1000 to report mol/L. :data:`NATURAL_LOG_FACTOR` is that 0.2303.
"""

from __future__ import annotations

from pathlib import Path

import mne
import numpy as np
from numpy.typing import ArrayLike
from scipy.io import loadmat

from nirsflow.errors import UserError

#: Factor from decadic ε (cm⁻¹/M) to natural-log OD per (m · mmol/L), as in MNE.
NATURAL_LOG_FACTOR = 0.2303

_TABLE_PATH = Path(mne.__file__).parent / "data" / "extinction_coef.mat"


def _prahl_table() -> np.ndarray:
    """Prahl's table as MNE ships it, shape (n_rows, 3): nm, ε HbO, ε HbR (cm⁻¹/M)."""
    return np.asarray(loadmat(_TABLE_PATH)["extinct_coef"], float)


def extinction_coefficients(wavelengths_nm: ArrayLike) -> np.ndarray:
    """Decadic molar extinction coefficients of HbO and HbR at given wavelengths.

    Linear interpolation of Prahl's OMLC table between its 2 nm rows, as MNE does
    (``scipy.interpolate.interp1d(kind="linear")``).

    Parameters
    ----------
    wavelengths_nm : array-like of shape (n_wl,)
        Wavelengths in nm, within the table's 250-1000 nm.

    Returns
    -------
    eps : ndarray of shape (n_wl, 2)
        Columns [HbO, HbR], decadic, in cm⁻¹/M. At 760 nm: [586, 1548.52];
        at 850 nm: [1058, 691.32].

    Raises
    ------
    UserError
        If a wavelength lies outside the table.
    """
    wl = np.atleast_1d(np.asarray(wavelengths_nm, float))
    table = _prahl_table()
    lo, hi = table[0, 0], table[-1, 0]
    if wl.ndim != 1 or not np.all((wl >= lo) & (wl <= hi)):
        raise UserError(
            f"wavelengths {wl.tolist()} nm lie outside the extinction table ({lo:g}-{hi:g} nm)",
            hint="check the recording's wavelengths (channel names 'S1_D1 760')",
        )
    hbo = np.interp(wl, table[:, 0], table[:, 1])
    hbr = np.interp(wl, table[:, 0], table[:, 2])
    return np.column_stack([hbo, hbr])
