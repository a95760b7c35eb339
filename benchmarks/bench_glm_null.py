"""Null calibration and power of first-level inference, beside MNE-NIRS ``run_glm``.

Recordings from ``tests/_glm_sim.null_recording`` (numpy/scipy, independent of the
GLM code: coloured noise, cardiac, Mayer waves and respiration seen by the short
channels, a slow systemic drift, motion artefacts, a bad pair), at several durations
and sampling rates. For each: nirsflow OLS / AR / AR-IRLS under both presets (the
paper's: MNE FIR band-pass 0.04-0.15 Hz, then the GLM; barker2013: no filter, Legendre
drift of order 3), each with ``inference="model"`` and ``"robust"`` (the default), and
MNE-NIRS ``run_glm(noise_model="ar5")`` on the same files (unfiltered: cosine drift
0.01 Hz + mean short channel per chroma, as the MNE-NIRS tutorials; and band-passed
with the same design). Printed: the share of long-channel tests with p < 0.05 with no
response (false positives), and with an injected response of 1 µM (condition A) the
share detected (power).

The tests of one recording are not independent (its shared physiology and the
short-channel regressor reach every channel), so a cell of a few recordings is a
clustered sample: the share per recording is printed too for AR-IRLS, with the
variance of t over all its null tests (1 when the SE are right) and a cluster
bootstrap interval of the share (recordings resampled).

Run: ``.venv/bin/python benchmarks/bench_glm_null.py [--seeds 3] [--minutes 10 30] [--sfreq 10 5]
[--methods ols ar ar-irls] [--no-mne-nirs]``
"""

from __future__ import annotations

import argparse
import logging
import sys
import warnings
from pathlib import Path

import mne
import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _glm_sim import bandpass_like_paper, null_recording  # noqa: E402


def mne_nirs_p(raw: mne.io.BaseRaw, events: pd.DataFrame) -> pd.DataFrame:
    """MNE-NIRS run_glm ar5 p-values, cosine drift + mean short channel per chroma."""
    from mne_nirs.experimental_design import make_first_level_design_matrix
    from mne_nirs.statistics import run_glm

    raw = raw.copy()
    raw.set_annotations(mne.Annotations(events.onset, events.duration, events.trial_type))
    design = make_first_level_design_matrix(raw, drift_model="cosine", high_pass=0.01,
                                            hrf_model="spm", stim_dur=15.0)
    short = [n for n in raw.ch_names if int(n.split("_")[0][1:]) > 20]
    data = raw.get_data(picks=short)
    types = np.array(raw.copy().pick(short).get_channel_types())
    for c in ("hbo", "hbr"):
        design[f"short_{c}"] = data[types == c].mean(axis=0)
    long = raw.copy().pick([n for n in raw.ch_names if n not in short])
    df = run_glm(long, design, noise_model="ar5").to_dataframe()
    df = df[df["Condition"].isin(["A", "B", "C"])]
    return pd.DataFrame({"ch_name": df["ch_name"], "condition": df["Condition"], "p": df["p_value"]})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--minutes", type=float, nargs="+", default=[10.0, 30.0])
    parser.add_argument("--sfreq", type=float, nargs="+", default=[10.0, 5.0])
    parser.add_argument("--methods", nargs="+", default=["ols", "ar", "ar-irls"],
                        choices=["ols", "ar", "ar-irls"])
    parser.add_argument("--no-mne-nirs", action="store_true", help="leave MNE-NIRS run_glm out")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    logging.disable(logging.WARNING)
    from nirsflow.config import GLMConfig
    from nirsflow.glm import fit_glm

    rows = []
    for minutes in args.minutes:
        for sfreq in args.sfreq:
            for seed in range(args.seeds):
                for kind, amps in (("null", (0.0, 0.0, 0.0)), ("power", (1.0, 0.5, 0.0))):
                    raw, events = null_recording(seed, minutes=minutes, sfreq=sfreq, amplitudes=amps)
                    for preset in ("paper", "barker2013"):
                        r = bandpass_like_paper(raw) if preset == "paper" else raw
                        for method in args.methods:
                            for inference in ("model", "robust"):
                                cfg = GLMConfig(preset=preset, method=method, inference=inference)
                                df = fit_glm(r, events, cfg).to_dataframe()
                                rows.append(df.assign(kind=kind, minutes=minutes, sfreq=sfreq,
                                                      engine=f"nirsflow {method} {inference}",
                                                      preset=preset, seed=seed))
                        if args.no_mne_nirs:
                            continue
                        df = mne_nirs_p(r, events)
                        rows.append(df.assign(kind=kind, minutes=minutes, sfreq=sfreq,
                                              engine="mne-nirs ar5", preset=preset, seed=seed))
    all_ = pd.concat(rows, ignore_index=True)
    all_ = all_[all_["ch_name"].str.contains("hbo") & ~all_["ch_name"].str.startswith("S4_D4")]
    null = all_[all_.kind == "null"]
    power = all_[(all_.kind == "power") & (all_.condition == "A")]
    table = pd.concat({
        "FPR": null.groupby(["preset", "engine", "minutes", "sfreq"])["p"].apply(lambda p: np.mean(p < 0.05)),
        "n": null.groupby(["preset", "engine", "minutes", "sfreq"])["p"].size(),
        "power": power.groupby(["preset", "engine", "minutes", "sfreq"])["p"].apply(lambda p: np.mean(p < 0.05)),
    }, axis=1)
    pd.set_option("display.width", 200)
    print(f"hbo, long channels but the bad pair; {args.seeds} seeds per cell; p < 0.05")
    print(table.round(3).to_string())
    irls = null[null.engine.str.startswith("nirsflow ar-irls")]
    if irls.empty:
        return
    rng = np.random.default_rng(0)
    print("\nAR-IRLS per recording (share of its null tests with p < 0.05), var(t) over the cell, "
          "95 % cluster-bootstrap interval of the cell's share (recordings resampled)")
    for key, cell in irls.groupby(["preset", "engine", "minutes", "sfreq"]):
        per = cell.groupby("seed")["p"].apply(lambda p: np.mean(p < 0.05))
        hits = {s: (g["p"] < 0.05).to_numpy() for s, g in cell.groupby("seed")}
        boot = [np.mean(np.concatenate([hits[s] for s in rng.choice(per.index, per.size)]))
                for _ in range(2000)]
        lo, hi = np.percentile(boot, [2.5, 97.5])
        print(f"{' '.join(map(str, key)):40s} var(t) {cell.t.var():.2f}  CI [{lo:.3f}, {hi:.3f}]  "
              f"per recording {' '.join(f'{v:.3f}' for v in per)}")


if __name__ == "__main__":
    main()
