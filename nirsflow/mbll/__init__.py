"""Optical density and the modified Beer-Lambert law (paper IV-C).

- :func:`optical_density` — raw intensity -> OD (MNE)
- :func:`extinction_coefficients` — Prahl's OMLC table (the one MNE ships)
- :func:`dpf_scholkmann_wolf` — age-dependent DPF (Scholkmann & Wolf 2013)
- :func:`beer_lambert` — OD -> HbO/HbR (MNE's ``beer_lambert_law``)
- :func:`concentration_to_od` — the inverse, for synthetic recordings
"""

from ._beer_lambert import beer_lambert, concentration_to_od
from ._dpf import dpf_scholkmann_wolf
from ._extinction import NATURAL_LOG_FACTOR, extinction_coefficients
from ._optical_density import optical_density

__all__ = [
    "NATURAL_LOG_FACTOR",
    "beer_lambert",
    "concentration_to_od",
    "dpf_scholkmann_wolf",
    "extinction_coefficients",
    "optical_density",
]
