"""Motion-artifact correction of optical density (paper IV-C, V-C).

- :func:`wavelet_motion_correction` / :func:`wavelet_correct` — Molavi & Dumont
  2012 as Homer3's ``hmrR_MotionCorrectWavelet``
- :func:`tddr` — temporal derivative distribution repair (Fishburn et al. 2019, MNE)
"""

from ._tddr import tddr
from ._wavelet import wavelet_correct, wavelet_motion_correction

__all__ = ["tddr", "wavelet_correct", "wavelet_motion_correction"]
