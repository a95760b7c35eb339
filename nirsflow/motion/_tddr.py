"""Temporal derivative distribution repair, through MNE.

Fishburn F. A., Ludlum R. S., Vaidya C. J. & Medvedev A. V. (2019), "Temporal
Derivative Distribution Repair (TDDR): a motion correction method for fNIRS",
NeuroImage 184:171-179, doi:10.1016/j.neuroimage.2018.09.025; MNE ships the
authors' reference implementation
(:func:`mne.preprocessing.nirs.temporal_derivative_distribution_repair`).
"""

from __future__ import annotations

import mne
from mne.io import BaseRaw

from nirsflow.nirs import fnirs_picks, require_finite


def tddr(raw_od: BaseRaw) -> BaseRaw:
    """Correct baseline shifts and spikes in optical density with TDDR.

    The signal is split at 0.5 Hz (3rd-order Butterworth, zero phase); the
    temporal derivative of the low part is reweighted with Tukey's biweight
    (robust iterative estimate) and integrated; the high part is added back.

    Parameters
    ----------
    raw_od : mne.io.BaseRaw
        Optical density (``fnirs_od`` channels), as the method's authors intend.

    Returns
    -------
    raw_corrected : mne.io.BaseRaw
        A corrected copy.

    Raises
    ------
    UserError
        If the data are not optical density or hold NaNs.
    """
    what = "TDDR motion correction"
    picks = fnirs_picks(raw_od, ("fnirs_od",), what=what)
    require_finite(raw_od, picks, what=what)
    return mne.preprocessing.nirs.temporal_derivative_distribution_repair(
        raw_od.copy().load_data(), verbose="error"
    )
