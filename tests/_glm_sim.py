"""Simulated haemoglobin recordings with known answers, for the GLM tests.

Not a test module: helpers shared by ``test_glm_*.py`` and ``test_roi.py``.
Everything is drawn from seeded ``numpy.random.Generator`` objects.
"""

from __future__ import annotations

import mne
import numpy as np
import pandas as pd
from scipy.signal import lfilter

FS = 10.0


def block_events(rng: np.random.Generator, duration_s: float, conditions=("A", "B")) -> pd.DataFrame:
    """10-s blocks every 25-35 s, conditions alternating at random."""
    onsets, t = [], 15.0
    while t < duration_s - 40.0:
        onsets.append(t)
        t += 10.0 + rng.uniform(15.0, 25.0)
    types = rng.permutation(np.resize(np.array(conditions), len(onsets)))
    return pd.DataFrame({"onset": onsets, "duration": 10.0, "trial_type": types})


def ar_noise(rng: np.random.Generator, n: int, m: int, phi=(1.3, -0.4)) -> np.ndarray:
    """AR(p) noise with unit innovations, shape (n, m), after a 500-sample burn-in."""
    u = rng.standard_normal((n + 500, m))
    return lfilter([1.0], np.r_[1.0, -np.asarray(phi)], u, axis=0)[500:]


def spikes(rng: np.random.Generator, n: int, m: int, *, rate: float, sd: float) -> np.ndarray:
    """Additive motion spikes: each sample is hit with probability ``rate``, amplitude N(0, sd)."""
    return (rng.random((n, m)) < rate) * rng.normal(0.0, sd, (n, m))


def haemo_raw(
    data: np.ndarray,
    pairs: list[tuple[int, int]],
    *,
    sfreq: float = FS,
    positions: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
    bads: list[str] | None = None,
) -> mne.io.RawArray:
    """A RawArray of hbo/hbr channels ``"S<s>_D<d> hbo"``, ``"... hbr"`` per pair.

    Parameters
    ----------
    data : ndarray of shape (2 * n_pairs, n_times)
        Rows in the order pair 1 hbo, pair 1 hbr, pair 2 hbo, ...
    pairs : list of (source, detector)
    positions : dict, optional
        Pair index -> (source xyz, detector xyz) in metres; default 30 mm apart.
    """
    names, types, locs = [], [], []
    for idx, (s, d) in enumerate(pairs):
        if positions is not None and idx in positions:
            src, det = (np.asarray(p, float) for p in positions[idx])
        else:
            src = np.array([0.04 * idx, 0.0, 0.0])
            det = src + np.array([0.03, 0.0, 0.0])
        for chroma in ("hbo", "hbr"):
            names.append(f"S{s}_D{d} {chroma}")
            types.append(chroma)
            loc = np.zeros(12)
            loc[:3], loc[3:6], loc[6:9] = (src + det) / 2.0, src, det
            locs.append(loc)
    info = mne.create_info(names, sfreq, types)
    for ch, loc in zip(info["chs"], locs):
        ch["loc"][:] = loc
    raw = mne.io.RawArray(data, info, verbose=False)
    raw.info["bads"] = list(bads or [])
    return raw
