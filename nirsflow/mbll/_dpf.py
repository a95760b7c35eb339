"""Age- and wavelength-dependent differential pathlength factor.

Scholkmann F. & Wolf M. (2013), "General equation for the differential pathlength
factor of the frontal human head depending on wavelength and age",
J. Biomed. Opt. 18(10):105004, doi:10.1117/1.JBO.18.10.105004, eq. (3):

    DPF(λ, A) = 223.3 + 0.05624·A^0.8493 − 5.723e-7·λ³ + 0.001245·λ² − 0.9025·λ

with λ in nm and A in years. It is an empirical fit to published DPF
measurements of the adult and infant forehead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from nirsflow.errors import UserError


def dpf_scholkmann_wolf(wavelength_nm: ArrayLike, age_years: float) -> np.ndarray | float:
    """Differential pathlength factor of the frontal head (Scholkmann & Wolf 2013).

    ``DPF(λ, A) = 223.3 + 0.05624·A^0.8493 − 5.723e-7·λ³ + 0.001245·λ² − 0.9025·λ``

    Parameters
    ----------
    wavelength_nm : float or array-like of shape (n_wl,)
        Wavelength(s) in nm.
    age_years : float
        Age in years, > 0.

    Returns
    -------
    dpf : float or ndarray of shape (n_wl,)
        Dimensionless DPF; e.g. age 20 -> 6.00 (760 nm), 4.94 (850 nm);
        age 30 -> 6.30, 5.23.
    """
    try:
        age = float(age_years)
    except (TypeError, ValueError):
        age = float("nan")
    if not np.isfinite(age) or age <= 0:
        raise UserError(
            f"age {age_years!r} years is not a positive number",
            hint="give the participant's age in years, or use a fixed ppf",
        )
    lam = np.asarray(wavelength_nm, float)
    dpf = 223.3 + 0.05624 * age**0.8493 - 5.723e-7 * lam**3 + 0.001245 * lam**2 - 0.9025 * lam
    return float(dpf) if dpf.ndim == 0 else dpf
