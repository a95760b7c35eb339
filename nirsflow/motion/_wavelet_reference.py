"""Slow, per-channel reference of the wavelet motion correction.

It follows Homer3's ``hmrR_MotionCorrectWavelet`` layout literally: the
translation-invariant transform as a table of blocks, where every block of a
level is split by a periodised DWT of the block and of the block circularly
shifted by one sample (2^(d+1) blocks of n / 2^(d+1) coefficients at detail level
d), quartiles per block over the coefficients that cover the recorded samples,
and the inverse as the average of the two reconstructions. Loops over channels,
levels and blocks; the tests and ``benchmarks/bench_wavelet.py`` compare the
vectorised :func:`nirsflow.motion.wavelet_correct` against it.
"""

from __future__ import annotations

import numpy as np
import pywt

from ._wavelet import MAD_TO_SIGMA


def _correct_one(x: np.ndarray, iqr: float, wavelet: str, level: int) -> np.ndarray:
    n = x.size
    n_log2 = int(np.ceil(np.log2(n)))
    n_levels = n_log2 - level
    mean = x.mean()
    padded = np.zeros(2**n_log2)
    padded[:n] = x - mean

    # noise estimate from the finest (decimated) detail scale
    finest = pywt.dwt(padded, wavelet, mode="periodization")[1]
    mad = np.median(np.abs(finest - np.median(finest)))
    sigma = MAD_TO_SIGMA * mad if mad > 0 else 1.0
    approx = padded / sigma

    # forward transform: details[d] is a list of 2^(d+1) blocks
    details = []
    for d in range(n_levels):
        new_approx, new_detail = [], []
        for block in np.split(approx, 2**d):
            for s in (block, np.roll(block, 1)):
                a, c = pywt.dwt(s, wavelet, mode="periodization")
                new_approx.append(a)
                new_detail.append(c)
        approx = np.concatenate(new_approx)
        details.append(new_detail)

    # threshold every detail level but the coarsest, per block
    valid = n
    for d in range(n_levels - 1):
        valid //= 2
        for block in details[d]:
            q1, q3 = np.quantile(block[:valid], [0.25, 0.75], method="hazen")
            spread = q3 - q1
            block[(block < q1 - iqr * spread) | (block > q3 + iqr * spread)] = 0.0

    # inverse: average the unshifted and the (shifted back) shifted reconstruction
    for d in reversed(range(n_levels)):
        a_blocks = np.split(approx, 2 ** (d + 1))
        merged = []
        for b in range(2**d):
            plain = pywt.idwt(a_blocks[2 * b], details[d][2 * b], wavelet, mode="periodization")
            shifted = pywt.idwt(
                a_blocks[2 * b + 1], details[d][2 * b + 1], wavelet, mode="periodization"
            )
            merged.append((plain + np.roll(shifted, -1)) / 2)
        approx = np.concatenate(merged)
    return approx[:n] * sigma + mean


def wavelet_correct_reference(
    x: np.ndarray, *, iqr: float = 1.5, wavelet: str = "db2", level: int = 4
) -> np.ndarray:
    """Reference wavelet motion correction, one channel at a time.

    Parameters
    ----------
    x : ndarray of shape (n_channels, n_times)
        Optical density.
    iqr, wavelet, level
        As :func:`nirsflow.motion.wavelet_correct`.

    Returns
    -------
    corrected : ndarray of shape (n_channels, n_times)
    """
    x = np.asarray(x, float)
    return np.stack([_correct_one(row, iqr, wavelet, level) for row in x])
