"""The trial's DAVS camera: map build, local cloud, DAVS step, and an exocentric trial's real-time factor.

    .venv/bin/python benchmarks/bench_davs_view.py [--facility default] [--delay 0.5] [--seed 2026]

On one core (BLAS/OpenMP threads set to 1) it prints:

- the map cloud of the facility (points, build time);
- the local cloud query (k-d tree) against the reference, a brute-force
  NumPy distance filter over the whole map, on the same route positions
  (ratio reference / ours);
- the DAVS step per frame on those local clouds (CPU time);
- an exocentric trial: real-time factor on wall and CPU time, and the
  camera's CPU time per 10 Hz frame (query + step) inside the trial
  (budget: 3 ms).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def bench_camera(facility: str, seed: int) -> None:
    from sim.operator import Centerline
    from sim.operator.davs_view import DavsCamera, ExoCameraConfig, MapCloud
    from sim.trial_config import resolve_facility
    from sim.world import build_facility

    fac = build_facility(resolve_facility(facility), seed)
    _ = fac.mesh  # built once per trial anyway (the /scene message)
    cfg = ExoCameraConfig()
    t0, c0 = time.perf_counter(), time.process_time()
    cloud = MapCloud.from_facility(fac, cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"map cloud: facility {facility}, seed {seed}: {len(cloud)} points "
          f"({cfg.density_per_m2:g} per m² of mesh before the filters), built in {wall:.2f} s wall, {cpu:.2f} s CPU")

    line = Centerline(fac.route.centerline)
    poses = line.points_at(np.arange(0.0, float(line.s[-1]), 0.1))
    r = cfg.davs.local_radius
    pts = cloud.points
    t0 = time.process_time()
    ours = [cloud.around(p, r) for p in poses]
    t_ours = (time.process_time() - t0) / len(poses)
    t0 = time.process_time()
    ref = [pts[np.sum((pts - p) ** 2, axis=1) <= r * r] for p in poses]
    t_ref = (time.process_time() - t0) / len(poses)
    assert all(np.array_equal(a, b) for a, b in zip(ours, ref))
    n = np.array([len(a) for a in ours])
    print(f"local cloud (r = {r:g} m) at {len(poses)} route positions: {n.mean():.0f} points on average "
          f"(95th percentile {np.percentile(n, 95):.0f}, max {n.max()})")
    print(f"  k-d tree {1e3 * t_ours:.3f} ms, brute force {1e3 * t_ref:.3f} ms: ratio {t_ref / t_ours:.1f}x")

    camera = DavsCamera(fac, config=cfg, cloud=cloud)
    t0 = time.process_time()
    for p in poses:
        camera.update(p)
    t_step = (time.process_time() - t0) / len(poses)
    print(f"  camera frame (query + DAVS step, {camera.optimizer.offsets.shape[0]} candidates): "
          f"{1e3 * t_step:.2f} ms CPU")


def bench_trial(facility: str, delay: float, seed: int) -> None:
    from sim.operator.davs_view import DavsCamera
    from sim.trial import TrialConfig, TrialSpec, run_trial

    spent = [0.0, 0]
    update = DavsCamera.update

    def timed(self, p_rov):
        t = time.process_time()
        try:
            return update(self, p_rov)
        finally:
            spent[0] += time.process_time() - t
            spent[1] += 1

    DavsCamera.update = timed
    try:
        spec = TrialSpec("01", 1, 1, "exocentric", delay, seed)
        with tempfile.TemporaryDirectory() as tmp:
            t0, c0 = time.perf_counter(), time.process_time()
            summary = run_trial(spec, config=TrialConfig(facility=facility), out=Path(tmp) / "b.mcap")
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        DavsCamera.update = update
    print(f"trial: exocentric, delay {delay:g} s, facility {facility}, seed {seed}")
    print(f"  {summary.one_line()}")
    print(f"  simulated {summary.duration_s:.1f} s in {wall:.2f} s wall: real-time factor "
          f"{summary.duration_s / wall:.1f}x; on CPU time {summary.duration_s / cpu:.1f}x")
    print(f"  DAVS camera: {spent[1]} frames, {1e3 * spent[0] / max(spent[1], 1):.2f} ms CPU per frame "
          f"(budget 3 ms), {1e3 * spent[0] / summary.duration_s:.1f} ms per simulated s")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--facility", default="default")
    p.add_argument("--delay", type=float, default=0.5)
    p.add_argument("--seed", type=int, default=2026)
    a = p.parse_args()
    bench_camera(a.facility, a.seed)
    bench_trial(a.facility, a.delay, a.seed)


if __name__ == "__main__":
    main()
