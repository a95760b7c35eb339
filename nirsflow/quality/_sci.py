"""Scalp coupling index (Pollonini et al. 2014).

Pollonini L, Olds C, Abaya H, Bortfeld H, Beauchamp MS, Oghalai JS (2014).
Auditory cortex activation to natural speech and simulated cochlear implant
speech measured with functional near-infrared spectroscopy. Hear Res 309:84-93.
doi:10.1016/j.heares.2013.11.007

The SCI of a source-detector pair is the zero-lag Pearson correlation of its
wavelengths after band-passing optical density to the cardiac band: a well
coupled optode sees the same heartbeat at every wavelength. This is MNE's
``mne.preprocessing.nirs.scalp_coupling_index``, computed for all pairs at
once from a shared filtering pass.
"""

from __future__ import annotations

import itertools

import mne
import numpy as np

from ._band import cardiac_band
from ._pairs import fnirs_pairs, pair_matrix


def scalp_coupling_index(
    raw_od: mne.io.BaseRaw, *, filtered: np.ndarray | None = None
) -> np.ndarray:
    """Scalp coupling index of every channel, as MNE computes it.

    Steps (as ``mne.preprocessing.nirs.scalp_coupling_index``):

    1. band-pass each optical-density channel to 0.7-1.5 Hz (FIR, 0.3 Hz
       transition bands);
    2. per pair, the Pearson correlation of every two wavelengths; the SCI is
       the minimum over wavelength pairs (undefined correlations count as 0);
    3. channels that are flat before filtering get 0.

    Parameters
    ----------
    raw_od : mne.io.BaseRaw
        Optical density (channel type ``fnirs_od``), two or more wavelengths.
    filtered : ndarray of shape (n_channels, n_times), optional
        ``cardiac_band`` of ``raw_od``'s data, if already computed.

    Returns
    -------
    sci : ndarray of shape (n_channels,)
        One value per channel of ``raw_od`` (both channels of a pair share it),
        in [-1, 1]; channels that are not fNIRS get NaN.

    Raises
    ------
    ValueError
        If ``raw_od`` holds no optical density.
    """
    if "fnirs_od" not in raw_od.get_channel_types():
        raise ValueError("Scalp coupling index should be run on optical density data.")
    data = raw_od.get_data()
    if filtered is None:
        filtered = cardiac_band(data, raw_od.info["sfreq"])
    picks = pair_matrix(fnirs_pairs(raw_od.info))  # (n_pairs, n_wavelengths)
    z = filtered[picks]  # (n_pairs, n_wavelengths, n_times)
    z = z - z.mean(axis=-1, keepdims=True)
    norm = np.sqrt((z * z).sum(axis=-1))  # (n_pairs, n_wavelengths)
    n_wl = picks.shape[1]
    corr = np.full((picks.shape[0], max(1, n_wl * (n_wl - 1) // 2)), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        for n, (i, j) in enumerate(itertools.combinations(range(n_wl), 2)):
            c = (z[:, i] * z[:, j]).sum(axis=-1) / (norm[:, i] * norm[:, j])
            corr[:, n] = np.where(np.isfinite(c), np.clip(c, -1.0, 1.0), 0.0)
    pair_sci = corr.min(axis=1)
    sci = np.full(len(raw_od.ch_names), np.nan)
    for k in range(n_wl):
        sci[picks[:, k]] = pair_sci
    flat = np.std(data, axis=-1) == 0
    sci[flat & np.isfinite(sci)] = 0.0
    return sci
