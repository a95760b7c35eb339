"""Haptic query time per 90 Hz tick on the default facility, against trimesh in the same process.

Run: ``.venv/bin/python benchmarks/bench_haptics.py``

A vehicle moves along the default facility's centerline at 1 m/s with a
slow yaw wobble; each tick is one :meth:`sim.haptics.HapticDisplay.query`
(outward mode, the default, and the paper's set mode). The reference is
``trimesh.proximity.closest_point`` on the facility mesh for the same
sample points (what the set mode computes), followed by the same per-sector
minimum. Also: :meth:`Facility.raycast` against trimesh's
``ray_triangle.RayMeshIntersector`` (no embree here) for 128 rays.
"""

from __future__ import annotations

import math
import time

import numpy as np
import trimesh

from sim.haptics import HapticConfig, HapticDisplay
from sim.vehicle import VehicleState
from sim.world import build_facility, preset


def _poses(fac, n: int, rate_hz: float = 90.0, speed: float = 1.0):
    s = np.arange(n) * speed / rate_hz + 1.0
    pos = fac.route.point_at(s)
    tangent = fac.route.tangent_at(s)
    yaw = np.arctan2(tangent[:, 1], tangent[:, 0]) + 0.3 * np.sin(s)
    z = np.zeros(3)
    return [VehicleState(0.0, p, np.array([0, 0, math.sin(y / 2), math.cos(y / 2)]), z, z,
                         np.zeros(6), False) for p, y in zip(pos, yaw, strict=True)]


def _time(fn, items) -> float:
    t0 = time.perf_counter()
    for it in items:
        fn(it)
    return (time.perf_counter() - t0) / len(items)


def main() -> None:
    fac = build_facility(preset("default"), seed=0)
    _ = fac.mesh  # build once, outside the timings
    outward = HapticDisplay(fac)
    setmode = HapticDisplay(fac, HapticConfig(clearance_mode="set"))
    poses = _poses(fac, 9000)  # 100 s of a trial at 90 Hz
    t_out = _time(outward.query, poses)
    t_set = _time(setmode.query, poses)

    pts = setmode._points
    starts = setmode._starts

    def reference(state):
        world = state.position + pts @ state.rotation().T
        _, dist, _ = trimesh.proximity.closest_point(fac.mesh, world)
        return np.minimum.reduceat(dist, starts)

    few = poses[::300]
    t_ref = _time(reference, few)
    worst = max(np.max(np.abs(np.minimum(reference(s), 1.0) - setmode.query(s)[0])) for s in few)

    rng = np.random.default_rng(0)
    origin = np.repeat(fac.route.point_at([30.0]), 128, axis=0)
    dirs = rng.normal(size=(128, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    t_ray = _time(lambda _: fac.raycast(origin, dirs, 20.0), range(50))
    tri = trimesh.ray.ray_triangle.RayMeshIntersector(fac.mesh)
    t_ray_ref = _time(lambda _: tri.intersects_location(origin, dirs, multiple_hits=False), range(3))

    print(f"default facility: {len(fac.primitives)} primitives, {len(fac.mesh.faces)} triangles, "
          f"route {fac.route.length:.1f} m; {outward.n_points} sample points per query")
    print(f"haptic query, outward mode : {t_out * 1e3:8.3f} ms per tick "
          f"({t_out * 90 * 100:.1f} % of a 90 Hz tick budget at 1x)")
    print(f"haptic query, set mode     : {t_set * 1e3:8.3f} ms per tick")
    print(f"trimesh closest_point      : {t_ref * 1e3:8.3f} ms per tick (same points)")
    print(f"ratio trimesh / set mode   : {t_ref / t_set:8.1f}x  (max |difference| {worst * 1e3:.2f} mm,"
          f" cylinder tessellation)")
    print(f"raycast 128 rays           : {t_ray * 1e3:8.3f} ms; trimesh ray_triangle {t_ray_ref * 1e3:.1f} ms;"
          f" ratio {t_ray_ref / t_ray:.1f}x")


if __name__ == "__main__":
    main()
