"""False positives on a null study: no modality effect in the generator.

    .venv/bin/python benchmarks/bench_null_study.py [--studies 4] [--participants 12]

The workload model is given the same spatial load for every modality and the
trials identical counts, so nothing but noise separates the modalities. Each
simulated study (participants × 12 conditions, study timing, trial records
instead of the vehicle loop) goes through MNE's OD, SCI screening, MNE's
Beer-Lambert law and an OLS per channel (SPM HRF, DCT < 0.005 Hz, nearest
short channel), ROI means of β; then, as the paper (V-C), per ROI and delay,
pairwise Wilcoxon signed-rank tests of the three modalities with
Benjamini-Hochberg adjustment over the 3 pairs (α = 0.05). Prints the share of
significant tests, unadjusted and BH-adjusted, over all studies.
"""

from __future__ import annotations

import argparse
import itertools
import time

import mne
import numpy as np
import pandas as pd
from nilearn.glm.first_level.hemodynamic_models import spm_hrf
from scipy import stats
from statsmodels.stats.multitest import multipletests

from sim.physio.config import PhysioConfig
from sim.physio.montage import make_montage, roi_map
from sim.physio.session import TrialRecord, simulate_session

MODALITIES = ("egocentric", "haptic", "exocentric")
DELAYS = (0.0, 0.2, 0.5, 1.0)
ALPHA = 0.05


def null_config() -> PhysioConfig:
    base = PhysioConfig()
    wl = base.workload.model_copy(update={"spatial_load_per_s": dict.fromkeys(MODALITIES, 0.6)})
    return base.model_copy(update={"workload": wl})


def trials_for(index: int, rng: np.random.Generator):
    conds = list(itertools.product(MODALITIES, DELAYS))
    order = [conds[(k + index) % 12] for k in range(12)]
    out, t = [], 0.0
    for run, (m, d) in enumerate(order, start=1):
        t += 30.0
        out.append(TrialRecord(run, m, d, t, float(rng.uniform(80, 120)), n_corrections=20,
                               n_near_misses=2, collision_rate_pct=0.05))
        t += out[-1].duration_s + 120.0
    return out, t - 120.0 + 30.0


def roi_betas(session, rois) -> pd.DataFrame:
    raw_od = mne.preprocessing.nirs.optical_density(session.raw)
    good = mne.preprocessing.nirs.scalp_coupling_index(raw_od)[::2] >= 0.5
    hbo = mne.preprocessing.nirs.beer_lambert_law(raw_od, ppf=6.0).pick("hbo")
    data, times, sfreq = hbo.get_data() * 1e6, hbo.times, hbo.info["sfreq"]
    hrf = spm_hrf(1.0 / sfreq, oversampling=1)
    ev = session.events
    cols = [np.convolve(((times >= o) & (times < o + d)).astype(float), hrf)[: len(times)]
            for o, d in zip(ev["onset"], ev["duration"])]
    n = len(times)
    u = (np.arange(n) + 0.5) / n
    cols += [np.cos(np.pi * j * u) for j in range(1, int(2 * n / sfreq * 0.005) + 1)]
    X = np.column_stack([*cols, np.ones(n)])
    short = mne.preprocessing.nirs.source_detector_distances(hbo.info) < 0.015
    mids = np.array([ch["loc"][:3] for ch in hbo.info["chs"]])
    sg = np.flatnonzero(short & good)
    pairs = [c.split(" ")[0] for c in hbo.ch_names]
    beta = {}
    for i in np.flatnonzero(~short & good):
        j = sg[np.argmin(np.linalg.norm(mids[sg] - mids[i], axis=1))]
        beta[pairs[i]] = np.linalg.lstsq(np.column_stack([X, data[j]]), data[i], rcond=None)[0][:12]
    rows = []
    for roi, chans in rois.items():
        mean = np.mean([beta[c] for c in chans if c in beta], axis=0)
        rows += [{"roi": roi, "modality": m, "delay_s": d, "beta": b}
                 for m, d, b in zip(ev["modality"], ev["delay_s"], mean)]
    return pd.DataFrame(rows)


def one_study(seed: int, n: int, rois, cfg) -> tuple[list[float], list[float]]:
    frames = []
    for i in range(1, n + 1):
        trials, duration = trials_for(i, np.random.default_rng([seed, i]))
        s = simulate_session(trials, duration_s=duration, participant_index=i, study_seed=seed,
                             config=cfg)
        frames.append(roi_betas(s, rois).assign(participant=i))
    d = pd.concat(frames)
    raw_p, adj_p = [], []
    for _, part in d.groupby(["roi", "delay_s"]):
        wide = part.pivot(index="participant", columns="modality", values="beta")
        ps = [stats.wilcoxon(wide[a], wide[b]).pvalue for a, b in itertools.combinations(MODALITIES, 2)]
        raw_p += ps
        adj_p += list(multipletests(ps, alpha=ALPHA, method="fdr_bh")[1])
    return raw_p, adj_p


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--studies", type=int, default=4)
    p.add_argument("--participants", type=int, default=12)
    args = p.parse_args()
    rois, cfg = roi_map(make_montage()), null_config()
    t0 = time.perf_counter()
    raw_p, adj_p = [], []
    for seed in range(args.studies):
        r, a = one_study(1000 + seed, args.participants, rois, cfg)
        raw_p += r
        adj_p += a
    raw_p, adj_p = np.array(raw_p), np.array(adj_p)
    print(f"{args.studies} null studies × {args.participants} participants, {len(raw_p)} "
          f"pairwise tests: significant unadjusted {np.mean(raw_p < ALPHA):.3f}, "
          f"BH-adjusted {np.mean(adj_p < ALPHA):.3f} (alpha {ALPHA}); "
          f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
