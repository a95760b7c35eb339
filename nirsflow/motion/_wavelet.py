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

Implementation: the stationary wavelet transform computed level by level with
vectorised PyWavelets ``dwt`` / ``idwt`` calls over all channels and phases at
once, kept in "phase layout" (level j as 2^j rows of every 2^j-th coefficient).
Those rows are Homer's blocks (block s is the row of phase 2^j - s, rotated by
one entry), so the per-block quartiles need no reindexing; read in time order the
coefficients are exactly ``pywt.swt``'s and the reconstruction is ``pywt.iswt``'s
(both tested). ``_wavelet_reference.py`` holds the literal block-by-block
version the tests also compare against.
"""

from __future__ import annotations

import logging

import numpy as np
import pywt
from mne.io import BaseRaw

from nirsflow.errors import UserError
from nirsflow.nirs import fnirs_picks, require_finite, source_path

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


def _forward(padded: np.ndarray, wavelet: str, n_levels: int):
    """Stationary wavelet transform in phase layout.

    Level j's coefficients are kept as shape (n_channels, 2^j, n_padded / 2^j):
    row q holds SWT samples q, q + 2^j, q + 2·2^j, ... Each level splits every row
    of the previous approximation into the periodised DWT of the row (phases q) and
    of the row advanced by one sample (phases q + 2^(j-1)); that is Homer3's block
    table, and, read in time order, exactly ``pywt.swt``.

    Parameters
    ----------
    padded : ndarray of shape (n_channels, n_padded)
        Zero-padded, normalised signals; n_padded = 2^N.
    wavelet : str
        Orthogonal wavelet.
    n_levels : int
        D = N - L detail levels.

    Returns
    -------
    approx : ndarray of shape (n_channels, 2^D, n_padded / 2^D)
        Coarsest approximation.
    details : list of ndarray
        details[j - 1], shape (n_channels, 2^j, n_padded / 2^j), for j = 1 .. D.
    """
    approx = padded[:, np.newaxis, :]
    details = []
    for _ in range(n_levels):
        a0, d0 = pywt.dwt(approx, wavelet, mode="periodization", axis=-1)
        a1, d1 = pywt.dwt(np.roll(approx, -1, axis=-1), wavelet, mode="periodization", axis=-1)
        approx = np.concatenate([a0, a1], axis=1)
        details.append(np.concatenate([d0, d1], axis=1))
    return approx, details


def _inverse(approx: np.ndarray, details: list[np.ndarray], wavelet: str) -> np.ndarray:
    """Invert :func:`_forward` as ``pywt.iswt`` does; returns (n_channels, n_padded).

    At each level the even phases (rows q < 2^(j-1)) and the odd ones are inverted
    separately, the odd reconstruction is moved back by one sample, and the two
    are averaged.
    """
    for detail in reversed(details):
        half = detail.shape[1] // 2
        even = pywt.idwt(approx[:, :half], detail[:, :half], wavelet, mode="periodization", axis=-1)
        odd = pywt.idwt(approx[:, half:], detail[:, half:], wavelet, mode="periodization", axis=-1)
        approx = (even + np.roll(odd, 1, axis=-1)) / 2
    return approx[:, 0, :]


def to_time_order(coefficients: np.ndarray) -> np.ndarray:
    """Phase layout (n_channels, 2^j, n / 2^j) -> SWT time order (n_channels, n)."""
    n_channels = coefficients.shape[0]
    return coefficients.transpose(0, 2, 1).reshape(n_channels, -1)


def _threshold(detail: np.ndarray, valid: int, iqr: float) -> np.ndarray:
    """Zero the outlying coefficients of one detail level, per phase (Homer's block).

    Parameters
    ----------
    detail : ndarray of shape (n_channels, n_phases, n_per_phase)
        One level in phase layout.
    valid : int
        Coefficients per phase that cover the recorded samples. For phase 0 they
        are entries 0 .. valid-1; for phase q > 0 (Homer's block shifted by
        n_phases - q samples) the block starts one entry earlier, at the last
        entry (circularly), so they are entries -1, 0 .. valid-2.
    iqr : float
        The multiplier k.

    Returns
    -------
    detail : ndarray of the same shape
        A copy with coefficients outside [Q1 - k·IQR, Q3 + k·IQR] set to zero.
    """
    first = detail[:, :1, :valid]  # (n_channels, 1, valid)
    rest = np.concatenate([detail[:, 1:, -1:], detail[:, 1:, : valid - 1]], axis=-1)
    q1, q3 = (
        np.concatenate(q, axis=1)
        for q in zip(
            np.quantile(first, [0.25, 0.75], axis=-1, method="hazen", keepdims=True),
            np.quantile(rest, [0.25, 0.75], axis=-1, method="hazen", keepdims=True),
        )
    )
    spread = q3 - q1
    outlier = (detail < q1 - iqr * spread) | (detail > q3 + iqr * spread)
    return np.where(outlier, 0.0, detail)


def _correct_chunk(x: np.ndarray, n_log2: int, iqr: float, wavelet: str, level: int):
    """Steps 1-5 for a (n_channels, n_times) chunk."""
    n_channels, n_times = x.shape
    n_levels = n_log2 - level

    # Step 1. Remove the mean, zero-pad to 2^N.
    mean = x.mean(axis=1, keepdims=True)
    padded = np.zeros((n_channels, 2**n_log2))
    padded[:, :n_times] = x - mean

    # Step 2. Normalise by the noise of the finest (decimated) detail scale.
    finest = pywt.dwt(padded, wavelet, mode="periodization", axis=-1)[1]
    mad = np.median(np.abs(finest - np.median(finest, axis=1, keepdims=True)), axis=1)
    sigma = np.where(mad > 0, MAD_TO_SIGMA * mad, 1.0)[:, np.newaxis]

    # Step 3. Stationary wavelet transform, D = N - L levels.
    approx, details = _forward(padded / sigma, wavelet, n_levels)

    # Step 4. Threshold detail levels 1 .. D-1; keep the coarsest detail and approximation.
    valid = n_times
    for j in range(1, n_levels):
        valid //= 2
        details[j - 1] = _threshold(details[j - 1], valid, iqr)

    # Step 5. Inverse, undo normalisation, add the mean, drop the padding.
    return _inverse(approx, details, wavelet)[:, :n_times] * sigma + mean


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
        raise UserError(error.message, path=source_path(raw_od), hint=error.hint) from None
    logger.debug("wavelet motion correction: %d channels, iqr=%g", picks.size, iqr)
    return raw
