"""Wavelet motion correction: vectorised kernel vs per-channel loops.

No library ships Homer3's wavelet motion correction for Python at the version
pinned here (MNE 1.13 / mne-nirs 0.7 have none), so the references are run in
the same process:

- ``block loop``: ``nirsflow.motion._wavelet_reference`` — Homer3's layout,
  one channel, level and block at a time (one ``pywt.dwt``/``idwt`` per block);
- ``swt loop``: one channel at a time through ``pywt.swt`` / ``pywt.iswt`` with
  Homer's per-block quartiles gathered by index (the route Cedalion and the
  MNE-NIRS ports take), written below.

Inputs: the longest real recording (``snirfsamples_neuro_run01.snirf``, 18 ch,
8000 samples at 20 Hz, as OD) and a generated 40-minute, 10 Hz, 56-channel
session (random-walk OD with spikes). Prints the best of ``--repeat`` wall times
and the ratios; checks that all three agree.

Usage: ``python benchmarks/bench_wavelet.py [--repeat 3]``
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import mne
import numpy as np
import pywt

from nirsflow.motion import wavelet_correct
from nirsflow.motion._wavelet import MAD_TO_SIGMA
from nirsflow.motion._wavelet_reference import wavelet_correct_reference

REAL = Path(
    os.environ.get(
        "NIRSFLOW_REAL_FNIRS",
        Path(__file__).resolve().parents[1] / "tests" / "data" / "real-fnirs",
    )
)


def _best(fn, x, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn(x)
        times.append(time.perf_counter() - start)
    return min(times), out


def _swt_one(x, iqr=1.5, wavelet="db2", level=4):
    n = x.size
    n_log2 = int(np.ceil(np.log2(n)))
    n_levels = n_log2 - level
    padded = np.zeros(2**n_log2)
    padded[:n] = x - x.mean()
    finest = pywt.dwt(padded, wavelet, mode="periodization")[1]
    mad = np.median(np.abs(finest - np.median(finest)))
    sigma = MAD_TO_SIGMA * mad if mad > 0 else 1.0
    coeffs = pywt.swt(padded / sigma, wavelet, level=n_levels, trim_approx=True)
    valid = n
    for j in range(1, n_levels):
        valid //= 2
        step = 2**j
        # Homer's block s, entry k  <->  SWT sample (step * k - s) mod 2^N
        index = (step * np.arange(2**n_log2 // step) - np.arange(step)[:, None]) % 2**n_log2
        blocks = coeffs[-j][index]
        q1, q3 = np.quantile(blocks[:, :valid], [0.25, 0.75], axis=1, method="hazen")
        spread = (q3 - q1)[:, None]
        out = (blocks < q1[:, None] - iqr * spread) | (blocks > q3[:, None] + iqr * spread)
        coeffs[-j][index[out]] = 0.0
    return pywt.iswt(coeffs, wavelet)[:n] * sigma + x.mean()


def _swt_loop(x):
    return np.stack([_swt_one(row) for row in x])


def _inputs():
    raw = mne.io.read_raw_snirf(REAL / "snirf" / "snirfsamples_neuro_run01.snirf", verbose="error")
    od = mne.preprocessing.nirs.optical_density(raw.load_data(verbose="error"), verbose="error")
    od = od.get_data()
    rng = np.random.default_rng(np.random.SeedSequence(2012))
    n_times = 40 * 60 * 10
    session = np.cumsum(rng.normal(0, 1e-3, (56, n_times)), axis=1)
    for c in range(56):
        for t0 in rng.integers(0, n_times - 10, 20):
            session[c, t0 : t0 + 8] += rng.normal(0, 0.05)
    return {"neuro_run01 (18 ch x 8000)": od, "40 min 10 Hz (56 ch x 24000)": session}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    for name, x in _inputs().items():
        t_fast, fast = _best(wavelet_correct, x, args.repeat)
        t_swt, swt = _best(_swt_loop, x, args.repeat)
        t_block, block = _best(wavelet_correct_reference, x, 1)
        scale = np.abs(block).max()
        agree = max(np.abs(fast - block).max(), np.abs(swt - block).max()) / scale
        print(
            f"{name}: vectorised {t_fast:.3f} s | swt loop {t_swt:.3f} s "
            f"({t_swt / t_fast:.1f}x) | block loop {t_block:.3f} s ({t_block / t_fast:.1f}x) "
            f"| max rel. difference {agree:.1e}"
        )


if __name__ == "__main__":
    main()
