"""The cardiac band both coupling metrics look at (0.7-1.5 Hz)."""

from __future__ import annotations

import mne
import numpy as np

#: Cardiac band in Hz and its transition bandwidths, as MNE's SCI and mne-nirs' PSP.
CARDIAC_BAND = (0.7, 1.5)
TRANSITION_HZ = 0.3


def cardiac_band(data: np.ndarray, sfreq: float) -> np.ndarray:
    """Band-pass ``data`` to the cardiac band with MNE's zero-phase FIR.

    The call is the one MNE's ``scalp_coupling_index`` and mne-nirs'
    ``peak_power`` make (``l_freq=0.7, h_freq=1.5``, 0.3 Hz transition bands,
    firwin design, Hamming window), so that both metrics can share one
    filtering pass and still match their references.

    Parameters
    ----------
    data : ndarray of shape (n_channels, n_times)
        Optical density.
    sfreq : float
        Sampling frequency in Hz.

    Returns
    -------
    filtered : ndarray of shape (n_channels, n_times)
    """
    return mne.filter.filter_data(
        np.asarray(data, dtype=float),
        sfreq,
        CARDIAC_BAND[0],
        CARDIAC_BAND[1],
        l_trans_bandwidth=TRANSITION_HZ,
        h_trans_bandwidth=TRANSITION_HZ,
        verbose="error",
    )
