"""Real-time factor of one simulated trial per modality, and the haptic query time per tick.

    .venv/bin/python benchmarks/bench_trial.py [--modality all] [--delay 0.5] [--facility default] [--render]

Runs one trial per modality on one core (BLAS/OpenMP threads set to 1),
without the logged JPEG screens (the exocentric perception renders of the
map count: they are part of the loop), and with ``--render`` once more with
them, and prints:

- the real-time factor (simulated seconds per wall second; goal ≥ 20×
  without ``--render``), the same on the process's CPU time (steadier on a
  shared machine), the same for the loop alone (the one-time set-up —
  facility, map, stick map — left out: a study's worker builds them once per
  facility), and where the wall time goes (physics, haptic queries,
  operator, station: DAVS + perception render, screens, logging);
- with ``--render``: the ratio of the real-time factors without and with it;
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


def bench_trial(modality: str, delay: float, facility: str, seed: int, *, render: bool = False) -> float:
    from sim.haptics import HapticDisplay
    from sim.operator.davs_view import DavsCamera
    from sim.operator.synthetic import SyntheticOperator
    from sim.stations.egocentric import RovCameraScreen
    from sim.stations.exocentric import MapRenderer
    from sim.trial import TrialConfig, TrialSpec, run_trial
    from sim.trial_log_writer import TrialLogWriter
    from sim.vehicle import Vehicle

    acc: dict[str, float] = collections.defaultdict(float)
    cnt: collections.Counter = collections.Counter()
    _timed(Vehicle, "step", "physics (Vehicle.step)", acc, cnt)
    _timed(HapticDisplay, "query", "haptics (HapticDisplay.query)", acc, cnt)
    _timed(SyntheticOperator, "update", "operator (incl. ray casts)", acc, cnt)
    _timed(DavsCamera, "update", "station: DAVS viewpoint", acc, cnt)
    _timed(MapRenderer, "perception_frame", "station: perception render (64x48)", acc, cnt)
    _timed(MapRenderer, "screen", "station: exo screen render", acc, cnt)
    _timed(RovCameraScreen, "frame", "station: ROV camera frame", acc, cnt)
    for topic in ("state", "command", "haptics", "viewpoint", "sync", "scene", "image"):
        _timed(TrialLogWriter, topic, "logging (TrialLogWriter)", acc, cnt)

    spec = TrialSpec("01", 1, 1, modality, delay, seed)
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        summary = run_trial(spec, config=TrialConfig(facility=facility), out=Path(tmp) / "b.mcap", render=render)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    loop = wall - _setup_seconds(acc)
    rtf = summary.duration_s / wall
    print(f"trial: {modality}, delay {delay:g} s, facility {facility}, seed {seed}, render {render}")
    print(f"  {summary.one_line()}")
    print(f"  simulated {summary.duration_s:.1f} s in {wall:.2f} s wall: real-time factor {rtf:.1f}x"
          + ("" if render else " (goal 20x)"))
    print(f"  CPU time {cpu:.2f} s: real-time factor on CPU time {summary.duration_s / cpu:.1f}x "
          "(the one to read on a shared machine)")
    print(f"  loop alone (set-up {wall - loop:.2f} s left out): real-time factor {summary.duration_s / loop:.1f}x")
    for label, sec in sorted(acc.items(), key=lambda kv: -kv[1]):
        print(
            f"    {label:36s} {sec:6.2f} s  {100 * sec / wall:5.1f} %  "
            f"{1e3 * sec / summary.duration_s:6.2f} ms per simulated s  ({cnt[label]} calls)"
        )
    rest = wall - sum(acc.values())
    print(f"    {'trial loop, set-up (facility, map)':36s} {rest:6.2f} s  {100 * rest / wall:5.1f} %")
    return summary.duration_s / cpu


_SETUP: dict[str, float] = {}


def _setup_seconds(acc) -> float:  # noqa: ARG001
    """Set-up time of the last trial: facility, map and station building, up to the first log write."""
    return _SETUP.pop("s", 0.0)


def _time_setup() -> None:
    """Time run_trial's build stage (facility, vehicle, station with its map, operator)."""
    import sim.trial as trial

    build = trial._build

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return build(*a, **k)
        finally:
            _SETUP["s"] = time.perf_counter() - t

    trial._build = timed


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
    p.add_argument("--modality", default="all", choices=("all", "egocentric", "haptic", "exocentric"))
    p.add_argument("--delay", type=float, default=0.5)
    p.add_argument("--facility", default="default")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--render", action="store_true", help="also run each trial with the JPEG screens logged")
    p.add_argument("--no-haptics-reference", action="store_true", help="skip the trimesh comparison")
    a = p.parse_args()
    if not a.no_haptics_reference:
        bench_haptics(a.facility, a.seed)
    _time_setup()
    modalities = ("egocentric", "haptic", "exocentric") if a.modality == "all" else (a.modality,)
    rows = []
    for m in modalities:
        plain = bench_trial(m, a.delay, a.facility, a.seed)
        rendered = bench_trial(m, a.delay, a.facility, a.seed, render=True) if a.render else None
        rows.append((m, plain, rendered))
    print("summary (real-time factor on CPU time; goal 20x without --render):")
    for m, plain, rendered in rows:
        extra = "" if rendered is None else f"   with --render {rendered:6.1f}x   (ratio {plain / rendered:.1f})"
        print(f"  {m:11s} {plain:6.1f}x{extra}")


if __name__ == "__main__":
    main()
