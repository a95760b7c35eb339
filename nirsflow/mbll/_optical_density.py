"""Raw intensity -> optical density (paper IV-C), through MNE."""

from __future__ import annotations

import logging

import mne
from mne.io import BaseRaw

from ..nirs import fnirs_picks, require_finite

logger = logging.getLogger(__name__)


def optical_density(raw: BaseRaw) -> BaseRaw:
    """Convert continuous-wave intensity to optical density.

    ``OD(t) = -ln(I(t) / mean(I))`` per channel, by
    :func:`mne.preprocessing.nirs.optical_density` (which, like Homer, replaces
    non-positive intensities by their absolute value, floored at the smallest
    positive sample, with a warning).

    Parameters
    ----------
    raw : mne.io.BaseRaw
        Raw intensity (``fnirs_cw_amplitude`` channels).

    Returns
    -------
    raw_od : mne.io.BaseRaw
        A copy with ``fnirs_od`` channels (dimensionless, natural log).

    Raises
    ------
    UserError
        If the recording holds no intensity channels, or NaN / infinite samples.
    """
    picks = fnirs_picks(raw, ("fnirs_cw_amplitude",), what="Optical density conversion")
    raw = raw.copy().load_data()
    require_finite(raw, picks, what="Optical density conversion")
    non_positive = int((raw.get_data(picks=picks) <= 0).sum())
    if non_positive:
        logger.warning(
            "optical density: %d non-positive intensity samples replaced by |x| (MNE)",
            non_positive,
        )
    return mne.preprocessing.nirs.optical_density(raw, verbose="error")
