"""GLM and ROI parameters (paper IV-D, V-C). Owned by the GLM work (issue 3).

Two named presets set the pipeline around the GLM:

``"paper"`` (default)
    The paper's pipeline: the signal is band-passed 0.04-0.15 Hz *before* the
    GLM (preprocessing), the design carries linear drift terms
    (``drift="polynomial"``, ``drift_order=1``).
``"barker2013"``
    What the AR-IRLS authors advise (Barker, Aarabi & Huppert 2013; the NIRS
    toolbox's ``ar_irls.m`` docstring): no low-pass filter before the GLM (it
    makes the AR coefficients unstable), slow drifts modelled in the design
    instead, by Legendre polynomials of order 3 (the toolbox's default
    ``trend_func``). :func:`nirsflow.glm.preprocess_config_for` turns the
    band-pass off for this preset.

A preset only fills the keys the user did not give; an explicit key wins.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, model_validator

from ._base import StrictModel

#: What each preset sets (keys not listed keep the field defaults below).
GLM_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {"drift": "polynomial", "drift_order": 1, "bandpass_before_glm": True},
    "barker2013": {"drift": "polynomial", "drift_order": 3, "bandpass_before_glm": False},
}


class GLMConfig(StrictModel):
    """First-level GLM: design matrix and solver.

    Attributes
    ----------
    preset : {"paper", "barker2013"}, default="paper"
        Pipeline preset (see module docstring).
    hrf : {"spm", "glover"}, default="spm"
        Canonical HRF convolved with the trial boxcars (SPM double gamma or Glover's).
    oversampling : int, default=50
        Temporal oversampling of the HRF convolution.
    stim_duration : float or None, default=None
        If set, every trial's duration in seconds (overrides the events' durations).
    drift : {"polynomial", "dct", "none"}, default from preset ("polynomial")
        Drift regressors: Legendre polynomials of order ``drift_order`` (orthogonal,
        as the toolbox advises) or a discrete cosine basis below ``high_pass`` Hz.
    drift_order : int, default from preset (1)
        Highest Legendre order (1 = linear drift). The constant is always added.
    high_pass : float, default=0.01
        Cut-off of the DCT drift basis in Hz (SPM ``spm_dctmtx``: K = floor(2·T·f)).
    short_channels : {"nearest", "mean", "pca", "none"}, default="nearest"
        Short-separation nuisance regressors, of the same chroma as the channel:
        the nearest good short channel, the mean of all good short channels, or
        their first ``n_components`` principal components.
    n_components : int, default=1
        Principal components of the short channels for ``short_channels="pca"``.
    short_distance_m : float, default=0.015
        Source-detector distance in metres below which a channel is short.
    method : {"ols", "ar", "ar-irls"}, default="ar-irls"
        Solver: ordinary least squares, AR(p) pre-whitened least squares, or
        AR-IRLS (Barker et al. 2013).
    ar_order : int or None, default=None
        AR order for ``method="ar"``; ``None`` chooses it by BIC up to Pmax, as AR-IRLS does.
    pmax_s : float, default=4.0
        Pmax = round(pmax_s · fs) samples (the toolbox's default 4·fs); at most
        60 s (a larger bound makes the BIC search over AR orders run for hours).
    tukey_c : float, default=4.685
        Tukey bisquare tuning constant (95 % efficiency at the normal).
    tol : float, default=0.01
        AR-IRLS outer loop stops when ‖β − β₀‖ / ‖β₀‖ < tol ...
    max_iter : int, default=10
        ... or after this many outer iterations.
    robust_ar : bool, default=True
        AR-IRLS fits the AR model robustly (bisquare weights of its innovations,
        the toolbox's ``robust_ar_fit``), so that motion spikes do not bias it.
    bandpass_before_glm : bool, default from preset (True)
        Whether preprocessing band-passes the signal before the GLM.
    inference : {"robust", "model"}, default="robust"
        How SE, t, p and dof are computed. ``"robust"``: the sandwich of the
        estimator under a noise correlation pooled over the channels of a fit,
        with Worsley & Friston's effective dof (``nirsflow.glm._hac``; valid
        whatever the solver and whether or not the data were band-passed, see
        the null calibration in docs/glm.md). ``"model"``: from the solver's own
        noise model (σ̂²(XᵀX)⁻¹ with n − k for OLS and AR, the robust scale with
        Satterthwaite dof for AR-IRLS, as the NIRS toolbox) — anticonservative on
        band-passed data and, with motion artefacts, for AR-IRLS too.
    ar_loading : float or None, default=None
        White-noise loading δ of the AR fits (the AR model is fitted to the
        unit-variance residual plus white noise of variance δ). ``None``: 0 on
        unfiltered recordings, 1 on band-passed ones, whose stop bands an
        AR fit would otherwise invert.
    hac_lag_s : float, default=60.0
        Largest lag of the pooled noise correlation (``inference="robust"``), seconds.
    trim_filter_edges : bool, default=True
        On a high-passed recording, leave out of the fit the samples the FIR's
        padding reaches at each end (3.3 / (2 Δf) s, 82.5 s for 0.04 Hz;
        ``nirsflow.glm._fit.filter_edge_samples``), where the noise is not
        stationary — when the two ends together are at most 10 % of the
        recording (``nirsflow.glm._fit.MAX_TRIMMED_SHARE``); in a shorter
        recording they are kept, since the data lost (the first and last
        trials' responses) would cost more.
    filter_design : bool, default=True
        Pass the condition regressors through the band-pass that the data went
        through (read from the recording's ``info["highpass"]`` and
        ``info["lowpass"]``), so that a filtered signal is fitted by a filtered
        model. Without it, the paper's 0.04 Hz high-pass removes most of a
        90–180 s block response from the data but not from the model, and the
        betas are biased toward zero unevenly across trials.
    """

    preset: Literal["paper", "barker2013"] = "paper"
    hrf: Literal["spm", "glover"] = "spm"
    oversampling: int = Field(50, ge=1, le=1000)
    stim_duration: float | None = Field(None, ge=0.0)
    drift: Literal["polynomial", "dct", "none"] = "polynomial"
    drift_order: int = Field(1, ge=0)
    high_pass: float = Field(0.01, gt=0.0)
    short_channels: Literal["nearest", "mean", "pca", "none"] = "nearest"
    n_components: int = Field(1, ge=1)
    short_distance_m: float = Field(0.015, gt=0.0)
    method: Literal["ols", "ar", "ar-irls"] = "ar-irls"
    ar_order: int | None = Field(None, ge=1)
    pmax_s: float = Field(4.0, gt=0.0, le=60.0)
    tukey_c: float = Field(4.685, gt=0.0)
    tol: float = Field(0.01, gt=0.0)
    max_iter: int = Field(10, ge=1, le=1000)
    robust_ar: bool = True
    bandpass_before_glm: bool = True
    inference: Literal["robust", "model"] = "robust"
    ar_loading: float | None = Field(None, ge=0.0)
    hac_lag_s: float = Field(60.0, gt=0.0, le=600.0)
    trim_filter_edges: bool = True
    filter_design: bool = True

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        preset = data.get("preset", "paper")
        if preset not in GLM_PRESETS:
            return data  # the Literal check reports it
        return {**GLM_PRESETS[preset], **data}


class ROIConfig(StrictModel):
    """ROI averaging of channel betas (paper V-C).

    Attributes
    ----------
    map : Path or None, default=None
        ROI map TOML (a ``[rois]`` table: ROI name -> list of ``"S<i>_D<j>"`` pairs).
    weighting : {"sci", "equal"}, default="sci"
        Channel weights: the pair's scalp coupling index, or 1 for every kept channel.
        Excluded channels weigh 0 either way.
    """

    map: Path | None = None
    weighting: Literal["sci", "equal"] = "sci"
