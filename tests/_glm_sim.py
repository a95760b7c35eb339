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


# --- null recordings with realistic noise (issue 13) -------------------------------------
#
# Generated with numpy/scipy only, independently of nirsflow.glm: per-channel
# coloured noise (AR(1) with a 2-s time constant), a cardiac oscillation, Mayer
# waves (~0.1 Hz, wandering frequency) and respiration shared by every channel
# of a chroma and seen by the short channels, a slow systemic drift, motion spikes
# shared by the channels of a pair, and one bad (noisy, unmarked) long pair.


def _oscillation(rng, n, sfreq, f0, spread):
    """cos of a phase whose frequency wanders around f0 (±spread, 20-s AR smoothing)."""
    rho = np.exp(-1.0 / (20.0 * sfreq))
    wander = lfilter([np.sqrt(1 - rho**2)], [1.0, -rho], rng.standard_normal(n))
    freq = f0 + spread * wander
    return np.cos(2 * np.pi * np.cumsum(freq) / sfreq + rng.uniform(0, 2 * np.pi))


def null_recording(
    seed: int,
    *,
    minutes: float = 10.0,
    sfreq: float = FS,
    n_long: int = 20,
    n_short: int = 4,
    amplitudes: tuple[float, ...] = (0.0, 0.0, 0.0),
    motion_per_min: float = 0.5,
) -> tuple[mne.io.RawArray, pd.DataFrame]:
    """A haemoglobin recording (mol/L) with three conditions and realistic noise.

    ``amplitudes`` are the hbo responses (µM per unit regressor, hbr −0.3×) of
    conditions A, B, C in every long pair but the bad one; all zero is the null.
    The response is an SPM-like double gamma convolved with the blocks, built here
    (scipy.stats.gamma), not by the GLM code.
    """
    from scipy.stats import gamma

    rng = np.random.default_rng(np.random.SeedSequence([seed, int(sfreq * 100), int(minutes * 10)]))
    n = int(round(minutes * 60 * sfreq))
    t = np.arange(n) / sfreq
    # events: 15-s blocks every 30-45 s, three conditions in random order
    onsets, t0 = [], 20.0
    while t0 < minutes * 60 - 45.0:
        onsets.append(t0)
        t0 += 15.0 + rng.uniform(15.0, 30.0)
    types = rng.permutation(np.resize(np.array(["A", "B", "C"]), len(onsets)))
    events = pd.DataFrame({"onset": onsets, "duration": 15.0, "trial_type": types})
    th = np.arange(0, 32, 1 / sfreq)
    hrf = gamma.pdf(th, 6) - gamma.pdf(th, 16) / 6
    hrf /= hrf.sum()
    resp = np.zeros(n)
    for amp, cond in zip(amplitudes, "ABC"):
        box = np.zeros(n)
        for o in events.loc[events.trial_type == cond, "onset"]:
            box[(t >= o) & (t < o + 15.0)] = 1.0
        resp += amp * np.convolve(box, hrf)[:n]
    # systemic physiology, shared (scalp + brain), stronger in the scalp
    systemic = {}
    for c, scale in (("hbo", 1.0), ("hbr", 0.4)):
        mayer = 0.6 * _oscillation(rng, n, sfreq, 0.1, 0.01)
        resp_ = 0.3 * _oscillation(rng, n, sfreq, 0.25, 0.03)
        slow = 2.0 * lfilter([1.0], [1.0, -np.exp(-1 / (60 * sfreq))], rng.standard_normal(n)) * np.sqrt(
            1 - np.exp(-2 / (60 * sfreq)))
        systemic[c] = scale * (mayer + resp_ + slow)
    rho = np.exp(-1.0 / (2.0 * sfreq))  # AR(1), 2-s time constant (rho = 0.95 at 10 Hz)
    names, types_, locs, rows = [], [], [], []
    bad_pair = 3
    n_pairs = n_long + n_short
    for pair in range(n_pairs):
        short = pair >= n_long
        src = np.array([0.03 * (pair % 6), 0.03 * (pair // 6), 0.0])
        det = src + np.array([0.008 if short else 0.03, 0.0, 0.0])
        motion = np.zeros(n)
        n_spk = rng.poisson(motion_per_min * minutes)
        for s in rng.integers(0, n, n_spk):
            width = int(rng.uniform(0.5, 3.0) * sfreq) + 1
            motion[s : s + width] += rng.normal(0, 5.0)
        cardiac = _oscillation(rng, n, sfreq, 1.1, 0.05)
        gain = (1.5 if short else 1.0) * rng.uniform(0.7, 1.3)
        for chroma, sign in (("hbo", 1.0), ("hbr", -0.3)):
            ar = lfilter([np.sqrt(1 - rho**2)], [1.0, -rho], rng.standard_normal(n + 1000))[1000:]
            noise = 0.5 * ar + 0.2 * abs(sign) * cardiac + gain * systemic[chroma] + motion * sign
            if pair == bad_pair:
                noise = noise + 3.0 * rng.standard_normal(n)
            signal = 0.0 if short or pair == bad_pair else sign * resp
            rows.append((signal + noise) * 1e-6)
            names.append(f"S{pair + 1}_D{pair + 1} {chroma}")
            types_.append(chroma)
            loc = np.zeros(12)
            loc[:3], loc[3:6], loc[6:9] = (src + det) / 2, src, det
            locs.append(loc)
    info = mne.create_info(names, sfreq, types_)
    for ch, loc in zip(info["chs"], locs):
        ch["loc"][:] = loc
    return mne.io.RawArray(np.array(rows), info, verbose=False), events


def bandpass_like_paper(raw: mne.io.BaseRaw) -> mne.io.BaseRaw:
    """The paper's 0.04-0.15 Hz zero-phase FIR (MNE's filter, as the preprocessing)."""
    return raw.copy().filter(0.04, 0.15, l_trans_bandwidth=0.02, h_trans_bandwidth=0.05,
                             picks="all", verbose=False)
