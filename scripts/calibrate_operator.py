"""Calibration sweep of the synthetic operator on the study's facility: a Table-I-like table.

Runs a grid of closed-loop trials (modalities × delays × participants) with the
study's ``[trial]`` config and prints, per condition, the mean ± SD over
participants of completion time, mean speed (route length / completion time,
as the paper's Table I), collision rate, RMSE and mean clearance, and the share
of operator ticks spent under each binding speed limit
(``SyntheticOperator.last_limit``) and in each move-and-wait phase
(``last_phase``). Nothing is drawn from the paper: every figure comes out of
the closed loop; the paper's Table I is printed beside for comparison only.

Usage::

    .venv/bin/python scripts/calibrate_operator.py [--study studies/subsea-davs/study.toml]
        [--modalities egocentric,haptic] [--delays 0,1.0] [--participants 1,2,3]
        [--workers 2] [--trace]

``--trace`` also prints, per trial, where along the route the slow stretches
are (speed per 5 m of arc length and the limit binding there).
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import sim.trial as trial_mod  # noqa: E402
from sim.operator import SyntheticOperator  # noqa: E402
from sim.study import load_study  # noqa: E402
from sim.trial import TrialSpec, run_trial  # noqa: E402

# the paper's Table I and V-B (means), for the comparison column only
PAPER = {
    ("egocentric", 0.0): (102.42, 0.975, 0.022),
    ("haptic", 0.0): (102.76, 0.979, 0.010),
    ("exocentric", 0.0): (102.79, 0.978, 0.004),
    ("egocentric", 0.2): (104.09, 0.965, 0.048),
    ("haptic", 0.2): (103.47, 0.973, 0.034),
    ("exocentric", 0.2): (105.24, 0.965, 0.011),
    ("egocentric", 0.5): (107.82, 0.965, 0.091),
    ("haptic", 0.5): (105.08, 0.973, 0.044),
    ("exocentric", 0.5): (106.20, 0.965, 0.028),
    ("egocentric", 1.0): (118.45, 0.857, 0.123),
    ("haptic", 1.0): (118.77, 0.913, 0.116),
    ("exocentric", 1.0): (109.52, 0.907, 0.052),
}

_COUNTS: dict[str, collections.Counter] = {}
_TRACE: list[tuple[float, str, str]] = []


class _Recording(SyntheticOperator):
    """The operator, counting its binding limit and phase every tick (diagnostics only)."""

    def update(self, t_ns, telemetry, intensity=None):
        cmd = super().update(t_ns, telemetry, intensity)
        _COUNTS["limit"][self.last_limit] += 1
        _COUNTS["phase"][self.last_phase] += 1
        _TRACE.append((self._s_hint, self.last_limit, self.last_phase))
        return cmd


def _one(job):
    study_path, modality, delay, index, run = job
    trial_mod.SyntheticOperator = _Recording
    cfg = load_study(study_path).trial
    _COUNTS["limit"] = collections.Counter()
    _COUNTS["phase"] = collections.Counter()
    _TRACE.clear()
    spec = TrialSpec(
        participant=f"{index:02d}", participant_index=index, run=run,
        modality=modality, delay_s=delay, study_seed=2026,
    )
    t0 = time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        s = run_trial(spec, config=cfg, out=Path(tmp) / "t.mcap")
    trace = np.array([x[0] for x in _TRACE])
    lim = [x[1] for x in _TRACE]
    return {
        "modality": modality, "delay": delay, "index": index,
        "complete": s.complete, "time": s.duration_s, "coll": s.collision_rate_pct,
        "n_coll": s.n_collisions, "rmse": s.rmse_m, "clear": s.mean_clearance_m,
        "limit": dict(_COUNTS["limit"]), "phase": dict(_COUNTS["phase"]),
        "cpu": time.process_time() - t0, "trace_s": trace, "trace_limit": lim,
    }


def _route_length(study_path) -> float:
    from sim.trial_config import resolve_facility
    from sim.world import build_facility

    cfg = load_study(study_path).trial
    seed = 2026 if cfg.facility_seed is None else cfg.facility_seed
    fac = build_facility(resolve_facility(cfg.facility), seed)
    c = np.asarray(fac.route.centerline, float)
    return float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())


def _fmt(xs, f="{:.1f}"):
    xs = np.asarray(xs, float)
    return f"{f.format(xs.mean())} ± {f.format(xs.std(ddof=1) if len(xs) > 1 else 0.0)}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", default=str(ROOT / "studies/subsea-davs/study.toml"))
    p.add_argument("--modalities", default="egocentric,haptic,exocentric")
    p.add_argument("--delays", default="0,0.2,0.5,1.0")
    p.add_argument("--participants", default="1,2,3")
    p.add_argument("--run", type=int, default=1)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--trace", action="store_true")
    a = p.parse_args(argv)
    mods = a.modalities.split(",")
    delays = [float(x) for x in a.delays.split(",")]
    parts = [int(x) for x in a.participants.split(",")]
    jobs = [(a.study, m, d, i, a.run) for m in mods for d in delays for i in parts]
    length = _route_length(a.study)
    print(f"route length {length:.1f} m; {len(jobs)} trials, {a.workers} workers", flush=True)
    t0 = time.time()
    with mp.get_context("spawn").Pool(min(a.workers, 2)) as pool:
        rows = pool.map(_one, jobs, chunksize=1)
    print(f"wall {time.time() - t0:.0f} s, CPU per trial {np.mean([r['cpu'] for r in rows]):.1f} s")

    if a.trace:
        for r in rows:
            bins = np.floor(r["trace_s"] / 5.0).astype(int)
            dt = 1.0 / 30.0
            parts_txt = []
            for b in np.unique(bins):
                sel = bins == b
                lims = collections.Counter(np.asarray(r["trace_limit"])[sel])
                parts_txt.append(f"{5 * b}:{sel.sum() * dt:.0f}s/{lims.most_common(1)[0][0][:3]}")
            print(f"{r['modality'][:3]} {r['delay']:.1f} p{r['index']}: " + " ".join(parts_txt))

    limits = sorted({k for r in rows for k in r["limit"]})
    print()
    print("| delay | modality | n | done | time (s) | speed (m/s) | coll. (%) | RMSE (m) | clear. (m) | paper t / v / coll | "
          + " | ".join(limits) + " | wait+move |")
    print("|" + "---|" * (11 + len(limits)))
    for d in delays:
        for m in mods:
            rs = [r for r in rows if r["modality"] == m and r["delay"] == d]
            if not rs:
                continue
            times = [r["time"] for r in rs]
            speeds = [length / r["time"] for r in rs]
            tot = collections.Counter()
            ph = collections.Counter()
            for r in rs:
                tot.update(r["limit"])
                ph.update(r["phase"])
            n = sum(tot.values())
            shares = " | ".join(f"{100 * tot[k] / n:.0f}" for k in limits)
            mw = 100 * (ph["wait"] + ph["move"]) / max(sum(ph.values()), 1)
            pt = PAPER.get((m, d))
            ptxt = f"{pt[0]:.0f} / {pt[1]:.3f} / {pt[2]:.3f}" if pt else ""
            print(
                f"| {d:.1f} | {m} | {len(rs)} | {sum(r['complete'] for r in rs)} | {_fmt(times)} | "
                f"{_fmt(speeds, '{:.3f}')} | {_fmt([r['coll'] for r in rs], '{:.3f}')} | "
                f"{_fmt([r['rmse'] for r in rs], '{:.3f}')} | {_fmt([r['clear'] for r in rs], '{:.2f}')} | "
                f"{ptxt} | {shares} | {mw:.0f} |"
            )
    print("\nlimit shares: % of operator ticks (30 Hz) each speed limit bound; wait+move: % in move-and-wait")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
