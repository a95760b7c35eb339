"""Wall time of a whole simulated study and of its analysis (issue 6, point 6).

    .venv/bin/python benchmarks/bench_full_study.py [--study studies/subsea-davs/study.toml]
        [--workers 2] [--participants N] [--out DIR]

Runs ``sim.study.run_study`` (closed-loop trials + physiology + files, the
participants over ``--workers`` processes) and then
``nirsflow.study.analyse_study`` on the folder it wrote, and prints the wall
time of each, the time per participant, and the sum of the simulated trial
durations (so the simulation's real-time factor over the whole study can be
read off). The paper's study (30 participants) with 2 workers has the goal
of under 30 minutes. ``--out`` keeps the study folder (``DIR/study``) and the
results (``DIR/results``), for instance to set them beside the paper with
``nirsflow compare DIR/results --paper studies/subsea-davs/paper_values.toml``; without it, both go to a
temporary folder that is removed.

No library simulates such a study, so there is no reference to run beside
it; the per-part references are in ``bench_trial.py`` (haptic query vs
trimesh), ``bench_study.py`` (physiology vs MNE reading it back) and
``bench_glm.py`` (GLM vs mne-nirs).
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def _trial_seconds(study: Path) -> float:
    total = 0.0
    for events in sorted(study.glob("sub-*/**/*_events.tsv")):
        df = pd.read_csv(events, sep="\t")
        total += float(df["duration"].sum())
    return total


def bench(study_toml: Path, out: Path, *, workers: int, participants: int | None) -> None:
    from nirsflow.study import analyse_study
    from sim.study import load_study, run_study

    cfg = load_study(study_toml)
    n = cfg.study.participants if participants is None else participants
    study_dir, results_dir = out / "study", out / "results"
    t0 = time.perf_counter()
    run_study(cfg, study_dir, workers=workers, participants=n, progress=True)
    t_sim = time.perf_counter() - t0
    trial_s = _trial_seconds(study_dir)
    t0 = time.perf_counter()
    analyse_study(study_dir, results_dir, workers=workers, progress=True)
    t_ana = time.perf_counter() - t0
    print(f"study {study_toml.relative_to(ROOT) if study_toml.is_relative_to(ROOT) else study_toml}: "
          f"{n} participants, {workers} workers")
    print(f"  run-study      {t_sim / 60:6.1f} min  ({t_sim / n:.1f} s per participant; "
          f"{trial_s / 3600:.2f} h of simulated trials, {trial_s / (t_sim * workers):.1f}x real time "
          "per worker)")
    print(f"  analyse-study  {t_ana / 60:6.1f} min  ({t_ana / n:.1f} s per participant)")
    print(f"  total          {(t_sim + t_ana) / 60:6.1f} min")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", type=Path, default=ROOT / "studies/subsea-davs/study.toml")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--participants", type=int, default=None)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        bench(args.study.resolve(), args.out, workers=args.workers, participants=args.participants)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            bench(args.study.resolve(), Path(tmp), workers=args.workers,
                  participants=args.participants)


if __name__ == "__main__":
    main()
