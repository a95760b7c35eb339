"""Condition regressors: trial boxcars convolved with a canonical HRF (paper IV-D).

The canonical haemodynamic response functions and the oversampled convolution
are nilearn's (``nilearn.glm.first_level.compute_regressor``): the SPM double
gamma (Friston et al. 1998; peak ≈ 5 s, undershoot ≈ 15 s, ratio 1/6) and
Glover's (Glover 1999). This module only shapes our events into nilearn's
``(onset, duration, amplitude)`` triplets, one condition at a time.
"""

from __future__ import annotations

import logging
from typing import Literal

import numpy as np
import pandas as pd

logger = logging.getLogger(__name__)


def condition_regressors(
    events: pd.DataFrame,
    frame_times: np.ndarray,
    *,
    hrf: Literal["spm", "glover"] = "spm",
    oversampling: int = 50,
) -> pd.DataFrame:
    """HRF-convolved boxcar regressor of every condition.

    Parameters
    ----------
    events : DataFrame
        Columns ``onset`` and ``duration`` (seconds, relative to the first
        sample) and ``trial_type``; an optional ``modulation`` column scales
        each trial (default 1).
    frame_times : ndarray of shape (n_times,)
        Sample times in seconds, starting at 0.
    hrf : {"spm", "glover"}, default="spm"
        Canonical HRF.
    oversampling : int, default=50
        Oversampling of the convolution grid.

    Returns
    -------
    DataFrame of shape (n_times, n_conditions)
        One column per ``trial_type`` (sorted), in units of the HRF's peak
        response to a unit boxcar.
    """
    from nilearn.glm.first_level import compute_regressor

    amplitude = events["modulation"] if "modulation" in events else np.ones(len(events))
    columns = {}
    for name in sorted(events["trial_type"].astype(str).unique()):
        rows = (events["trial_type"].astype(str) == name).to_numpy()
        triplets = np.vstack(
            [
                events["onset"].to_numpy(float)[rows],
                events["duration"].to_numpy(float)[rows],
                np.asarray(amplitude, float)[rows],
            ]
        )
        reg, _ = compute_regressor(
            triplets, hrf, frame_times, con_id=name, oversampling=oversampling
        )
        columns[name] = reg[:, 0]
    return pd.DataFrame(columns, index=pd.Index(frame_times, name="time"))
