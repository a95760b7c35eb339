"""Saturated, clipped and non-positive samples.

Three sources, combined per sample:

1. Device flags. NIRx NIRSport devices write the samples taken while the
   amplifier saturated as NaN in ``.wl1``/``.wl2`` and keep the measured values
   in ``.nosatflags_wl*``; MNE's ``read_raw_nirx(saturated="annotate")`` (what
   :func:`nirsflow.io.read_raw` uses) turns them into ``BAD_SATURATED``
   annotations on the affected channels. Any annotation whose description
   starts with ``BAD_SATURATED`` counts; one without channel names covers all
   channels.
2. Clipping (raw intensity only): runs of at least ``min_run`` identical
   consecutive samples at the channel's maximum, the signature of a detector
   or ADC at full scale.
3. Non-positive intensity (raw intensity only): the logarithm of optical
   density is undefined there.
"""

from __future__ import annotations

import mne
import numpy as np

SATURATION_PREFIX = "BAD_SATURATED"


def saturation_mask(raw: mne.io.BaseRaw, *, min_run: int = 3) -> np.ndarray:
    """Which samples of each channel are saturated, clipped or non-positive.

    Parameters
    ----------
    raw : mne.io.BaseRaw
        Raw intensity, optical density or HbO/HbR; clipping and non-positive
        samples are looked for in raw intensity only.
    min_run : int, default=3
        Shortest run of identical samples at the channel maximum counted as clipped.

    Returns
    -------
    mask : ndarray of bool, shape (n_channels, n_times)
    """
    n_ch, n_times = len(raw.ch_names), raw.n_times
    mask = np.zeros((n_ch, n_times), dtype=bool)
    sfreq = raw.info["sfreq"]
    ann = raw.annotations
    offset = raw.first_time if ann.orig_time is not None else 0.0
    index = {name: i for i, name in enumerate(raw.ch_names)}
    for onset, duration, desc, ch_names in zip(ann.onset, ann.duration, ann.description, ann.ch_names):
        if not desc.startswith(SATURATION_PREFIX):
            continue
        start = max(0, int(np.round((onset - offset) * sfreq)))
        stop = min(n_times, int(np.round((onset - offset + duration) * sfreq)))
        rows = [index[c] for c in ch_names if c in index] if len(ch_names) else slice(None)
        mask[rows, start:stop] = True
    if "fnirs_cw_amplitude" in raw.get_channel_types():
        picks = mne.pick_types(raw.info, fnirs="fnirs_cw_amplitude", exclude=[])
        data = raw.get_data(picks=picks)
        mask[picks] |= data <= 0
        mask[picks] |= _clipped(data, min_run)
    return mask


def _clipped(data: np.ndarray, min_run: int) -> np.ndarray:
    """Samples in runs of >= ``min_run`` equal values at the row maximum."""
    at_max = data == data.max(axis=1, keepdims=True)
    out = np.zeros_like(at_max)
    for row in np.flatnonzero(at_max.sum(axis=1) >= min_run):
        padded = np.concatenate(([False], at_max[row], [False])).astype(np.int8)
        edges = np.flatnonzero(np.diff(padded))
        for start, stop in zip(edges[::2], edges[1::2]):
            if stop - start >= min_run:
                out[row, start:stop] = True
    return out
