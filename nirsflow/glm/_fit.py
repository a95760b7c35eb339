"""``fit_glm``: the first-level GLM of a haemoglobin recording (paper IV-D).

Y = Xβ + Zγ + ε per channel, X the shared design (conditions, drift,
constant; :func:`make_design_matrix`), Z the short-channel regressors of the
channel's group (:mod:`._short`), solved by OLS, AR(p) pre-whitening or
AR-IRLS (:mod:`._ols`, :mod:`._ar`, :mod:`._arirls`), all channels of a group at once.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import assert_never

import mne
import numpy as np
import pandas as pd

from ..config import GLMConfig
from ..errors import UserError
from ._ar import fit_ar
from ._arirls import fit_ar_irls
from ._design import is_nuisance, make_design_matrix
from ._ols import SolverResult, check_design, fit_ols
from ._results import GLMResult, GroupFit, check_contrasts
from ._short import design_groups

logger = logging.getLogger(__name__)


def pmax_samples(sfreq: float, config: GLMConfig) -> int:
    """Pmax = round(pmax_s · fs), at least 1."""
    return max(1, int(round(config.pmax_s * sfreq)))


def solve(X: np.ndarray, Y: np.ndarray, *, sfreq: float, config: GLMConfig) -> SolverResult:
    """Run the configured solver on a shared design X (n, k) and data Y (n, m)."""
    method = config.method
    if method == "ols":
        return fit_ols(X, Y)
    if method == "ar":
        return fit_ar(X, Y, pmax=pmax_samples(sfreq, config), order=config.ar_order)
    if method == "ar-irls":
        return fit_ar_irls(
            X,
            Y,
            pmax=pmax_samples(sfreq, config),
            c=config.tukey_c,
            tol=config.tol,
            max_iter=config.max_iter,
            robust_ar=config.robust_ar,
        )
    assert_never(method)


def fit_glm(
    raw_haemo: mne.io.BaseRaw,
    events: pd.DataFrame | None = None,
    config: GLMConfig | None = None,
    *,
    contrasts: Mapping[str, Mapping[str, float]] | None = None,
) -> GLMResult:
    """Fit the first-level GLM of every good long channel.

    Parameters
    ----------
    raw_haemo : mne.io.Raw
        Haemoglobin recording (channel types ``hbo``/``hbr``, e.g. from
        ``mne.preprocessing.nirs.beer_lambert_law``); not modified.
    events : DataFrame, optional
        ``onset, duration, trial_type`` (seconds from the first sample); default:
        the recording's annotations.
    config : GLMConfig, optional
        Design and solver settings (default ``GLMConfig()``: SPM HRF, linear
        drift, nearest short channel, AR-IRLS).
    contrasts : dict, optional
        ``{name: {condition: weight}}``, reported after the conditions.

    Returns
    -------
    GLMResult
        Channels in ``info["bads"]`` and short channels are not fitted (no rows).

    Raises
    ------
    UserError
        No hbo/hbr channel, NaN in the data, bad events, rank-deficient design,
        unknown condition in a contrast.
    """
    config = GLMConfig() if config is None else config
    design = make_design_matrix(raw_haemo, events, config)
    conditions = tuple(c for c in design.columns if not is_nuisance(c))
    weights = check_contrasts(contrasts, conditions)
    groups = design_groups(
        raw_haemo,
        mode=config.short_channels,
        n_components=config.n_components,
        short_distance_m=config.short_distance_m,
    )
    data = raw_haemo.get_data()
    types = raw_haemo.get_channel_types()
    sfreq = raw_haemo.info["sfreq"]
    fits = []
    for group in groups:
        full = pd.concat([design, group.extra], axis=1)
        X = full.to_numpy(float)
        check_design(X, list(full.columns))
        Y = data[group.picks].T
        if not np.isfinite(Y).all():
            bad = [raw_haemo.ch_names[p] for p in group.picks[~np.isfinite(Y).all(axis=0)]]
            raise UserError(
                f"channel(s) {', '.join(bad[:5])} contain NaN or inf",
                hint="mark them bad (info['bads']) or fix the preprocessing",
            )
        logger.info(
            "GLM (%s): %d channels x %d samples, %d regressors",
            config.method, Y.shape[1], Y.shape[0], X.shape[1],
        )
        fits.append(
            GroupFit(
                ch_names=tuple(raw_haemo.ch_names[p] for p in group.picks),
                chroma=tuple(types[p] for p in group.picks),
                regressors=tuple(full.columns),
                solver=solve(X, Y, sfreq=sfreq, config=config),
            )
        )
    return GLMResult(
        groups=tuple(fits),
        conditions=conditions,
        method=config.method,
        design=design,
        contrasts=weights,
        ch_order=tuple(raw_haemo.ch_names),
    )


