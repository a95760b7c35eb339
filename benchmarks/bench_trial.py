"""Real-time factor of one simulated trial, and the haptic query time per tick.

    .venv/bin/python benchmarks/bench_trial.py [--modality haptic] [--delay 0.5] [--facility default]

Runs one trial without image rendering on one core (BLAS/OpenMP threads set
to 1) and prints:

- the real-time factor (simulated seconds per wall second; goal ≥ 20×), the
  same on the process's CPU time (steadier on a shared machine), and
  where the wall time goes (physics, haptic queries, operator, logging);
- the haptic query time per 90 Hz tick against the reference library on the
  same sample points: trimesh's ``closest_point`` on the facility mesh (the
  ratio is reference / ours).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import collections  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _timed(cls, name: str, label: str, acc, cnt) -> None:
    fn = getattr(cls, name)

    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc[label] += time.perf_counter() - t
            cnt[label] += 1

    setattr(cls, name, wrapper)


def bench_trial(modality: str, delay: float, facility: str, seed: int) -> None:
    from nirsflow.io.trial_log import TrialLogWriter
    from sim.haptics import HapticDisplay
    from sim.operator.synthetic import SyntheticOperator
    from sim.trial import TrialConfig, TrialSpec, run_trial
    from sim.vehicle import Vehicle

    acc: dict[str, float] = collections.defaultdict(float)
    cnt: collections.Counter = collections.Counter()
    _timed(Vehicle, "step", "physics (Vehicle.step)", acc, cnt)
    _timed(HapticDisplay, "query", "haptics (HapticDisplay.query)", acc, cnt)
    _timed(SyntheticOperator, "update", "operator (incl. ray casts)", acc, cnt)
    for topic in ("state", "command", "haptics", "viewpoint", "sync", "scene"):
        _timed(TrialLogWriter, topic, "logging (TrialLogWriter)", acc, cnt)

    spec = TrialSpec("01", 1, 1, modality, delay, seed)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        summary = run_trial(spec, config=TrialConfig(facility=facility), out=Path(tmp) / "b.mcap")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rtf = summary.duration_s / wall
    print(f"trial: {modality}, delay {delay:g} s, facility {facility}, seed {seed}")
    print(f"  {summary.one_line()}")
    print(f"  simulated {summary.duration_s:.1f} s in {wall:.2f} s wall: real-time factor {rtf:.1f}x (goal 20x)")
    print(f"  CPU time {cpu:.2f} s: real-time factor on CPU time {summary.duration_s / cpu:.1f}x "
          "(the one to read on a shared machine)")
    for label, sec in sorted(acc.items(), key=lambda kv: -kv[1]):
        print(
            f"    {label:32s} {sec:6.2f} s  {100 * sec / wall:5.1f} %  "
            f"{1e3 * sec / summary.duration_s:6.2f} ms per simulated s"
        )
    rest = wall - sum(acc.values())
    print(f"    {'trial loop and set-up':32s} {rest:6.2f} s  {100 * rest / wall:5.1f} %")


def bench_haptics(facility: str, seed: int, n: int = 300) -> None:
    from sim.haptics import HapticConfig, HapticDisplay
    from sim.trial_config import resolve_facility
    from sim.vehicle import VehicleConfig, VehicleState
    from sim.world import build_facility

    fac = build_facility(resolve_facility(facility), seed)
    half = 0.5 * np.asarray(VehicleConfig().hull_size, float)
    display = HapticDisplay(fac, HapticConfig(), half_extents=half)
    rng = np.random.default_rng(0)
    s = rng.uniform(0, fac.route.length, n)
    poses = fac.route.point_at(s) + rng.normal(0, 0.1, (n, 3))
    states = [
        VehicleState(0.0, p, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3), np.zeros(6), False)
        for p in poses
    ]
    for st in states[:5]:  # load (or compile) the numba kernels first
        display.query(st)
    t0 = time.perf_counter()
    for st in states:
        display.query(st)
    ours = (time.perf_counter() - t0) / n

    mesh = fac.mesh
    pts = display._points  # the same body-frame sample points (identity rotation)
    k = min(n, 20)
    t0 = time.perf_counter()
    for p in poses[:k]:
        mesh.nearest.on_surface(p + pts)
    ref = (time.perf_counter() - t0) / k
    print(f"haptic query: {display.n_points} sample points, {len(fac.primitives)} solids, {len(mesh.faces)} triangles")
    print(f"  ours  {1e3 * ours:7.3f} ms per 90 Hz tick ({100 * ours * 90:.1f} % of a real-time second)")
    print(f"  trimesh closest_point on the mesh  {1e3 * ref:7.3f} ms per tick")
    print(f"  ratio (reference / ours): {ref / ours:.1f}x")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--modality", default="haptic", choices=("egocentric", "haptic", "exocentric"))
    p.add_argument("--delay", type=float, default=0.5)
    p.add_argument("--facility", default="default")
    p.add_argument("--seed", type=int, default=2026)
    a = p.parse_args()
    bench_haptics(a.facility, a.seed)
    bench_trial(a.modality, a.delay, a.facility, a.seed)


if __name__ == "__main__":
    main()
