"""A synthetic raw-intensity fNIRS session with known channel quality.

Used by ``benchmarks/bench_preprocess.py`` (a 40-minute, 10 Hz, 56-pair
session), by ``scripts/make_demo_recording.py`` (the README's small demo
recording) and by the preprocessing tests (ground truth: which pairs are
poorly coupled). It is deliberately simple; the study simulator's
``sim.physio`` is the realistic source of recordings.

Model, per source-detector pair (concentrations in mol/L, Scarpa et al. 2013
amplitudes): HbO = cardiac (~1.1 Hz, 400 nM) + respiration (0.25 Hz, 200 nM)
+ Mayer wave (0.1 Hz, 400 nM) + slow drift (700 nM) + an evoked response to
the task blocks (+300 nM, HbR -100 nM, gamma HRF); HbR = -0.3 x the systemic
part; short pairs see three times the systemic part and no evoked
response. The inverse Beer-Lambert law (:func:`nirsflow.mbll.concentration_to_od`,
partial pathlength factor 6) gives optical density at 760 and 850 nm, white
measurement noise is added, and intensity is ``I0 * exp(-OD)``. A poorly
coupled pair carries no physiology: independent noise at each wavelength, so
its SCI is near 0. Optodes lie on a flat checkerboard grid 30 mm apart; short
pairs have a detector 8 mm from their source.
"""

from __future__ import annotations

from datetime import UTC, datetime

import mne
import numpy as np
from scipy.stats import gamma

from nirsflow.mbll import concentration_to_od

WAVELENGTHS_NM = (760.0, 850.0)
SPACING_M = 0.030
SHORT_M = 0.008
MEAS_DATE = datetime(2026, 1, 5, 9, 0, 0, tzinfo=UTC)  # fixed: same seed, same bytes


def synthetic_session(
    *,
    duration_s: float = 2400.0,
    sfreq: float = 10.0,
    n_long: int = 48,
    n_short: int = 8,
    n_poor: int = 4,
    block_s: float = 20.0,
    rest_s: float = 40.0,
    seed: int = 0,
) -> tuple[mne.io.RawArray, dict]:
    """Build the session.

    Parameters
    ----------
    duration_s : float, default=2400.0
        Length in seconds (40 min).
    sfreq : float, default=10.0
        Sampling frequency in Hz.
    n_long, n_short : int, default=48, 8
        Long (30 mm) and short (8 mm) source-detector pairs; 56 pairs in all.
    n_poor : int, default=4
        Long pairs without optode coupling (SCI near 0), chosen at random.
    block_s, rest_s : float, default=20.0, 40.0
        Task block and rest durations in s; blocks become ``"task"`` annotations.
    seed : int, default=0
        Seed of the ``numpy.random.Generator`` (same seed, same data).

    Returns
    -------
    raw : mne.io.RawArray
        Raw intensity (``fnirs_cw_amplitude``), channels ``"S<s>_D<d> 760"`` /
        ``"... 850"`` adjacent, optode positions in metres.
    truth : dict
        ``poor`` (list of pair names), ``short`` (list of pair names),
        ``hbo`` / ``hbr`` (ndarray of shape (n_pairs, n_times), mol/L).
    """
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    n_times = int(round(duration_s * sfreq))
    t = np.arange(n_times) / sfreq
    sources, detectors, pairs = _layout(n_long, n_short)
    n_pairs = len(pairs)

    def oscillation(freq, spread, amp):
        f = freq + spread * rng.standard_normal((n_pairs, 1))
        phase = rng.uniform(0, 2 * np.pi, (n_pairs, 1))
        return amp * np.sin(2 * np.pi * f * t + phase)

    systemic = (
        oscillation(1.1, 0.05, 400e-9)
        + oscillation(0.25, 0.02, 200e-9)
        + oscillation(0.1, 0.01, 400e-9)
        + oscillation(0.003, 0.001, 700e-9)
    )
    onsets = np.arange(rest_s, duration_s - block_s, block_s + rest_s)
    boxcar = np.zeros(n_times)
    for onset in onsets:
        boxcar[int(onset * sfreq) : int((onset + block_s) * sfreq)] = 1.0
    hrf = gamma.pdf(np.arange(0, 30, 1 / sfreq), 6.0) - gamma.pdf(np.arange(0, 30, 1 / sfreq), 16.0) / 6
    evoked = np.convolve(boxcar, hrf / hrf.max(), mode="full")[:n_times]
    hbo = systemic + 300e-9 * evoked
    hbr = -0.3 * systemic - 100e-9 * evoked
    is_short = np.array([p[2] for p in pairs])
    hbo[is_short] = 3.0 * systemic[is_short]  # short channels: scalp only, strong
    hbr[is_short] = -0.9 * systemic[is_short]

    distances = np.array([np.linalg.norm(sources[s] - detectors[d]) for s, d, _ in pairs])
    od = concentration_to_od(hbo, hbr, wavelengths_nm=WAVELENGTHS_NM, distance_m=distances, ppf=6.0)
    od = od + 0.002 * rng.standard_normal(od.shape)  # (n_wl, n_pairs, n_times)
    long_idx = np.flatnonzero(~is_short)
    poor = np.sort(rng.choice(long_idx, size=min(n_poor, long_idx.size), replace=False))
    od[:, poor] = 0.02 * rng.standard_normal((len(WAVELENGTHS_NM), poor.size, n_times))
    i0 = np.exp(rng.uniform(np.log(0.05), np.log(2.0), (len(WAVELENGTHS_NM), n_pairs, 1)))
    intensity = i0 * np.exp(-od)

    names, data, locs = [], [], []
    for k, (s, d, _) in enumerate(pairs):
        for w, wl in enumerate(WAVELENGTHS_NM):
            names.append(f"S{s + 1}_D{d + 1} {wl:.0f}")
            data.append(intensity[w, k])
            loc = np.zeros(12)
            loc[:3] = (sources[s] + detectors[d]) / 2
            loc[3:6] = sources[s]
            loc[6:9] = detectors[d]
            loc[9] = wl
            locs.append(loc)
    info = mne.create_info(names, sfreq, "fnirs_cw_amplitude")
    for ch, loc in zip(info["chs"], locs):
        ch["loc"][:] = loc
    raw = mne.io.RawArray(np.array(data), info, verbose="error")
    raw.set_meas_date(MEAS_DATE)
    raw.info["subject_info"] = {"his_id": f"synthetic{seed}"}
    raw.set_annotations(mne.Annotations(onsets, block_s, "task"))
    pair_names = [f"S{s + 1}_D{d + 1}" for s, d, _ in pairs]
    truth = {
        "poor": [pair_names[i] for i in poor],
        "short": [pair_names[i] for i in np.flatnonzero(is_short)],
        "hbo": hbo,
        "hbr": hbr,
    }
    return raw, truth


def _layout(n_long: int, n_short: int) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, bool]]]:
    """Sources and detectors on a checkerboard; adjacent (source, detector) pairs."""
    side = int(np.ceil(np.sqrt(n_long))) + 2
    src, det, index = [], [], {}
    for i in range(side):
        for j in range(side):
            pos = np.array([j * SPACING_M, i * SPACING_M, 0.08])
            if (i + j) % 2 == 0:
                index[(i, j)] = ("s", len(src))
                src.append(pos)
            else:
                index[(i, j)] = ("d", len(det))
                det.append(pos)
    pairs: list[tuple[int, int, bool]] = []
    for (i, j), (kind, k) in index.items():
        if kind != "s":
            continue
        for di, dj in ((0, 1), (1, 0), (0, -1), (-1, 0)):
            nb = index.get((i + di, j + dj))
            if nb is not None and len(pairs) < n_long:
                pairs.append((k, nb[1], False))
    for k in range(n_short):
        det.append(src[k] + np.array([SHORT_M, 0.0, 0.0]))
        pairs.append((k, len(det) - 1, True))
    # number only the optodes in use, consecutively (as SNIRF writers do)
    used_s = sorted({p[0] for p in pairs})
    used_d = sorted({p[1] for p in pairs}, key=lambda d: (min(p[0] for p in pairs if p[1] == d), d))
    s_new = {k: n for n, k in enumerate(used_s)}
    d_new = {k: n for n, k in enumerate(used_d)}
    pairs = sorted((s_new[s], d_new[d], short) for s, d, short in pairs)
    return np.array(src)[used_s], np.array(det)[used_d], pairs
