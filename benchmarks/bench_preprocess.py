"""Benchmark: ``nirsflow.preprocess`` against the equivalent MNE / MNE-NIRS calls.

    .venv/bin/python benchmarks/bench_preprocess.py [--repeat 3]

Two inputs: the longest real recording (``snirf/snirfsamples_neuro_run01.snirf``,
399 s at 20 Hz, 9 pairs) and a synthetic 40-minute, 10 Hz session with 56
source-detector pairs (112 channels; ``_synthetic_session.py``).

The reference chain is what a user of MNE would write for the same work:
``optical_density`` -> ``scalp_coupling_index`` + mne-nirs ``peak_power``
(our QC table holds both) -> bads -> ``temporal_derivative_distribution_repair``
-> ``Raw.filter`` (0.04-0.15 Hz, the same transition bands) ->
``beer_lambert_law(ppf=6)``. MNE has no wavelet motion correction, so the
like-for-like ratio uses ``motion.method = "tddr"``; the paper's pipeline
(wavelet) is timed too. Each figure is the best of ``--repeat`` runs, in the
same process. Ratio = ours / MNE (below 1: ours is faster). Most of the MNE
chain's time is mne-nirs' ``peak_power`` (a Python loop over windows and pairs);
the second ratio leaves PSP out of the MNE chain (ours still computes it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mne
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _synthetic_session import synthetic_session  # noqa: E402

from nirsflow.config import PreprocessConfig  # noqa: E402
from nirsflow.io import read_raw  # noqa: E402
from nirsflow.preprocess import preprocess  # noqa: E402

REAL = ROOT / "tests" / "data" / "real-fnirs" / "snirf" / "snirfsamples_neuro_run01.snirf"


def mne_chain(raw: mne.io.BaseRaw, *, psp: bool = True) -> mne.io.BaseRaw:
    """The same steps with MNE and MNE-NIRS calls (``psp=False``: without mne-nirs' PSP)."""
    from mne.preprocessing.nirs import (
        beer_lambert_law,
        optical_density,
        scalp_coupling_index,
        temporal_derivative_distribution_repair,
    )
    from mne_nirs.preprocessing import peak_power

    od = optical_density(raw, verbose="error")
    sci = scalp_coupling_index(od, verbose="error")
    if psp:
        peak_power(od, time_window=10, threshold=0.1, verbose="error")
    od.info["bads"] = [name for name, s in zip(od.ch_names, sci) if s < 0.5]
    od = temporal_derivative_distribution_repair(od, verbose="error")
    od.filter(
        0.04, 0.15, l_trans_bandwidth=0.02, h_trans_bandwidth=0.05, picks="fnirs", verbose="error"
    )
    od.info["bads"] = []
    return beer_lambert_law(od, ppf=6.0)


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure (best kept)")
    args = parser.parse_args(argv)
    mne.set_log_level("ERROR")
    tddr = PreprocessConfig.model_validate({"motion": {"method": "tddr"}})
    paper = PreprocessConfig()
    inputs = {
        "neuro_run01 (399 s, 20 Hz, 9 pairs)": read_raw(REAL),
        "synthetic (2400 s, 10 Hz, 56 pairs)": synthetic_session()[0],
    }
    print(
        f"{'input':<38} {'MNE s':>7} {'ours tddr s':>11} {'ratio':>6}"
        f" {'MNE no-PSP s':>12} {'ratio':>6} {'ours wavelet s':>14}"
    )
    for label, raw in inputs.items():
        t_mne = best_of(lambda raw=raw: mne_chain(raw), args.repeat)
        t_nopsp = best_of(lambda raw=raw: mne_chain(raw, psp=False), args.repeat)
        t_ours = best_of(lambda raw=raw: preprocess(raw, tddr), args.repeat)
        t_wav = best_of(lambda raw=raw: preprocess(raw, paper), args.repeat)
        print(
            f"{label:<38} {t_mne:7.3f} {t_ours:11.3f} {t_ours / t_mne:6.2f}"
            f" {t_nopsp:12.3f} {t_ours / t_nopsp:6.2f} {t_wav:14.3f}"
        )
    check = inputs["synthetic (2400 s, 10 Hz, 56 pairs)"]
    ours = preprocess(check, tddr).haemo.get_data()
    ref = mne_chain(check).get_data()
    print(f"max |ours - MNE| / max |MNE| on the synthetic session (tddr): "
          f"{np.abs(ours - ref).max() / np.abs(ref).max():.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
