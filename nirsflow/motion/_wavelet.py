"""Wavelet motion correction (Molavi & Dumont 2012, as Homer3 applies it).

Molavi B. & Dumont G. A. (2012), "Wavelet-based motion artifact removal for
functional near-infrared spectroscopy", Physiol. Meas. 33(2):259-270,
doi:10.1088/0967-3334/33/2/259; the procedure of Homer3's
``hmrR_MotionCorrectWavelet`` (Huppert et al. 2009, Appl. Opt. 48(10):D280),
written here from the method's description. Per channel:

1. remove the mean of the recorded samples and zero-pad to 2^N samples;
2. normalise by a noise estimate: 1.4826 · MAD of the finest-scale (decimated,
   periodised) detail coefficients;
3. translation-invariant (stationary) wavelet transform, db2, periodic
   boundaries, N - L detail levels, so that the coarsest approximation has
   blocks of 2^L samples (L = ``level``, Homer's "lowest wavelet scale", 4);
4. at every detail level but the coarsest (Homer3 leaves that one too), and for
   each of its 2^(d+1) decimation phases ("blocks"), the first / third quartiles
   Q1, Q3 of the coefficients covering the recorded (unpadded) samples give the
   band [Q1 - k·IQR, Q3 + k·IQR]; coefficients outside it are set to zero
   (k = ``iqr``, 1.5). The approximation is kept;
5. inverse transform, undo the normalisation, add the mean back, drop the padding.

One deliberate difference from Homer3: Homer subtracts the mean of the *padded*
vector, which leaves a step of size mean·(1 - n / 2^N) at the padding boundary;
we subtract the mean of the recorded samples before padding, so a constant offset
passes through unchanged (``correct(x + c) = correct(x) + c``). For optical
density (mean ≈ 0 by construction) the two agree.

Implementation: PyWavelets ``swt`` / ``iswt`` over all channels at once (axis=-1).
The SWT coefficients of level d are Homer's blocks interleaved: entry k of the
block reached by circular shifts s (0 ≤ s < 2^(d+1)) is SWT sample
(2^(d+1)·k - s) mod 2^N; we gather the blocks with that index table to take the
per-block quartiles. ``_wavelet_reference.py`` holds the literal block-by-block
version the tests compare against.
"""

from __future__ import annotations

import logging

import numpy as np
import pywt
from mne.io import BaseRaw

from nirsflow.errors import UserError
from nirsflow.mbll._domain import _source_of, fnirs_picks, require_finite

logger = logging.getLogger(__name__)

#: Ratio of the standard deviation to the median absolute deviation of a Gaussian.
MAD_TO_SIGMA = 1.4826

#: Channels transformed together (bounds memory: (levels + 1) · chunk · 2^N floats).
_CHUNK_CHANNELS = 16


def _check_arguments(n_times: int, iqr: float, wavelet: str, level: int) -> int:
    """Validate the arguments; return N = ceil(log2(n_times))."""
    if not (np.isfinite(iqr) and iqr > 0):
        raise UserError(f"wavelet motion correction: iqr must be positive, got {iqr}")
    try:
        family = pywt.Wavelet(wavelet)
    except ValueError:
        raise UserError(
            f"wavelet motion correction: unknown wavelet {wavelet!r}",
            hint="use a discrete wavelet PyWavelets knows, e.g. 'db2'",
        ) from None
    if not family.orthogonal:
        raise UserError(f"wavelet motion correction needs an orthogonal wavelet, not {wavelet!r}")
    if int(level) != level or level < 1:
        raise UserError(f"wavelet motion correction: level must be an integer >= 1, got {level}")
    n_log2 = int(np.ceil(np.log2(max(n_times, 1))))
    if n_log2 - level < 2:
        raise UserError(
            f"wavelet motion correction needs more than {2 ** (level + 1)} samples "
            f"for level {level}, got {n_times}",
            hint="the recording is too short; lower the level or skip motion correction",
        )
    return n_log2


def _block_index(n_padded: int, step: int) -> np.ndarray:
    """SWT sample of each block entry at one level, shape (step, n_padded // step).

    Row s is the block reached by circular shifts summing to s; entry k of it is
    SWT sample (step · k - s) mod n_padded.
    """
    k = np.arange(n_padded // step)
    s = np.arange(step)[:, np.newaxis]
    return (step * k - s) % n_padded


def _threshold_level(detail: np.ndarray, step: int, valid: int, iqr: float) -> np.ndarray:
    """Zero the outlying coefficients of one SWT detail level.

    Parameters
    ----------
    detail : ndarray of shape (n_channels, n_padded)
        SWT detail coefficients of the level.
    step : int
        2^(d+1): number of blocks (decimation phases) at detail level d.
    valid : int
        Coefficients per block that cover the recorded samples (quartiles use those).
    iqr : float
        The multiplier k of the interquartile range.

    Returns
    -------
    detail : ndarray of shape (n_channels, n_padded)
        A thresholded copy.
    """
    index = _block_index(detail.shape[-1], step)  # (step, block_len)
    blocks = detail[:, index]  # (n_channels, step, block_len)
    q1, q3 = np.quantile(blocks[..., :valid], [0.25, 0.75], axis=-1, method="hazen")
    spread = (q3 - q1)[..., np.newaxis]
    outlier = (blocks < q1[..., np.newaxis] - iqr * spread) | (
        blocks > q3[..., np.newaxis] + iqr * spread
    )
    out = detail.copy()
    out[:, index] = np.where(outlier, 0.0, blocks)
    return out


def _correct_chunk(x: np.ndarray, n_log2: int, iqr: float, wavelet: str, level: int):
    """Steps 1-5 for a (n_channels, n_times) chunk."""
    n_channels, n_times = x.shape
    n_padded = 2**n_log2
    n_levels = n_log2 - level

    # Step 1. Remove the mean, zero-pad to 2^N.
    mean = x.mean(axis=1, keepdims=True)
    padded = np.zeros((n_channels, n_padded))
    padded[:, :n_times] = x - mean

    # Step 2. Normalise by the noise of the finest (decimated) detail scale.
    finest = pywt.dwt(padded, wavelet, mode="periodization", axis=-1)[1]
    mad = np.median(np.abs(finest - np.median(finest, axis=1, keepdims=True)), axis=1)
    sigma = np.where(mad > 0, MAD_TO_SIGMA * mad, 1.0)[:, np.newaxis]

    # Step 3. Stationary wavelet transform: [cA_D, cD_D, ..., cD_1].
    coeffs = pywt.swt(padded / sigma, wavelet, level=n_levels, trim_approx=True, axis=-1)

    # Step 4. Threshold detail levels d = 0 .. D-2 (coeffs[-1 - d]); keep cA_D and cD_D.
    valid = n_times
    for d in range(n_levels - 1):
        valid //= 2
        coeffs[-1 - d] = _threshold_level(coeffs[-1 - d], 2 ** (d + 1), valid, iqr)

    # Step 5. Inverse, undo normalisation, add the mean, drop the padding.
    corrected = pywt.iswt(coeffs, wavelet, axis=-1)
    return corrected[:, :n_times] * sigma + mean


def wavelet_correct(
    x: np.ndarray, *, iqr: float = 1.5, wavelet: str = "db2", level: int = 4
) -> np.ndarray:
    """Wavelet motion correction of an array of channels (Molavi & Dumont 2012).

    Parameters
    ----------
    x : ndarray of shape (n_channels, n_times)
        Optical density (dimensionless), finite.
    iqr : float, default=1.5
        k: detail coefficients outside [Q1 - k·IQR, Q3 + k·IQR] are zeroed; larger
        values remove fewer coefficients.
    wavelet : str, default="db2"
        Orthogonal PyWavelets wavelet.
    level : int, default=4
        Lowest wavelet scale L (Homer3's ``L``): the transform has N - L detail
        levels for 2^N padded samples. Needs n_times > 2^(L+1).

    Returns
    -------
    corrected : ndarray of shape (n_channels, n_times)
        A new array.
    """
    x = np.asarray(x, float)
    if x.ndim != 2:
        raise ValueError(f"x must have shape (n_channels, n_times), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise UserError("wavelet motion correction: the data hold NaN or infinite samples")
    n_log2 = _check_arguments(x.shape[1], iqr, wavelet, level)
    out = np.empty_like(x)
    for start in range(0, x.shape[0], _CHUNK_CHANNELS):
        rows = slice(start, start + _CHUNK_CHANNELS)
        out[rows] = _correct_chunk(x[rows], n_log2, iqr, wavelet, level)
    return out


def wavelet_motion_correction(
    raw_od: BaseRaw, *, iqr: float = 1.5, wavelet: str = "db2", level: int = 4
) -> BaseRaw:
    """Wavelet motion correction of optical density (Molavi & Dumont 2012, Homer3).

    Parameters
    ----------
    raw_od : mne.io.BaseRaw
        Optical density (``fnirs_od`` channels). Every OD channel is corrected,
        bad ones included (as Homer3 does with its active channels).
    iqr : float, default=1.5
        Multiplier k of the interquartile range (see :func:`wavelet_correct`).
    wavelet : str, default="db2"
        Orthogonal PyWavelets wavelet.
    level : int, default=4
        Lowest wavelet scale L (see :func:`wavelet_correct`).

    Returns
    -------
    raw_corrected : mne.io.BaseRaw
        A corrected copy.

    Raises
    ------
    UserError
        If the data are not optical density, hold NaNs, or are too short.
    """
    what = "Wavelet motion correction"
    picks = fnirs_picks(raw_od, ("fnirs_od",), what=what)
    require_finite(raw_od, picks, what=what)
    raw = raw_od.copy().load_data()
    try:
        raw._data[picks] = wavelet_correct(raw._data[picks], iqr=iqr, wavelet=wavelet, level=level)
    except UserError as error:
        raise UserError(error.message, path=_source_of(raw_od), hint=error.hint) from None
    logger.debug("wavelet motion correction: %d channels, iqr=%g", picks.size, iqr)
    return raw
