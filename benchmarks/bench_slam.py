"""A tracking and a mapping iteration on MuJoCo camera frames (issue 10), default vs torch renderer.

Frames come from the ROV camera (``sim.camera.RovCamera``) in the ``small``
facility; the map is a first keyframe inserted from the depth prior
(``downsample`` pixels per Gaussian). Timed, best of ``--repeat``:

- one tracking iteration (``track_frame`` with ``iterations=1``: a render,
  its backward to the pose, one Adam step),
- one mapping iteration (``optimise_window`` with ``iterations=1`` over a
  window of ``--window`` keyframes: renders, backward to every parameter,
  one Adam step),
- one camera frame (RGB + depth + water).

The reference in the same process is the same calls with the renderer's
``backend="torch"`` (the plain-torch rasteriser), swapped in for
``sim.splat.render`` where mapping and tracking look it up; the ratio is
reference / default. The 10 Hz frame budget is 100 ms.

Usage: ``python benchmarks/bench_slam.py [--size 160 120] [--downsample 4] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import functools
import time

import numpy as np
import torch

import sim.splat.mapping as mapping_mod
import sim.splat.tracking as tracking_mod
from sim.camera import CameraConfig, RovCamera
from sim.splat import MappingConfig, TrackingConfig, insert_from_depth, render, track_frame
from sim.splat.mapping import Keyframe, optimise_window
from sim.splat.survey import frame_tensors
from sim.world import build_facility, preset


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _with_backend(backend: str | None):
    fn = render if backend is None else functools.partial(render, backend=backend)
    mapping_mod.render = fn
    tracking_mod.render = fn


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120))
    ap.add_argument("--downsample", type=int, default=4)
    ap.add_argument("--window", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-reference", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    fac = build_facility(preset("small"), 0)
    w, h = args.size
    with RovCamera(fac, CameraConfig(width=w, height=h)) as cam:
        arcs = np.linspace(1.0, 2.0, args.window)
        frames = [cam.render(fac.route.point_at(s)[0], [0, 0, 0, 1], 0) for s in arcs]
        t_cam = _best(lambda: cam.render(fac.route.point_at(1.5)[0], [0, 0, 0, 1], 0), args.repeat)
    kfs = []
    for f in frames:
        image, depth = frame_tensors(f)
        kfs.append(Keyframe(image, f.splat_camera(), depth))
    gmap = insert_from_depth(None, kfs[0].image, kfs[0].depth, kfs[0].camera,
                             rng=np.random.default_rng(0),
                             config=MappingConfig(downsample=args.downsample))  # fmt: skip
    one_map = MappingConfig(iterations=1, isotropic_weight=10.0)
    one_track = TrackingConfig(iterations=1)
    off = np.eye(4)
    off[:3, 3] = [0.02, -0.01, 0.01]
    prior_cam = frames[1].splat_camera(frames[1].T_world_cam @ off)

    def track():
        track_frame(gmap, kfs[1].image, prior_cam, config=one_track)

    def map_iter():
        optimise_window(gmap, kfs, scene_extent=1.0, config=one_map)

    rows = []
    for label, backend in (("default", None), ("torch", "torch")):
        if backend is not None and args.no_reference:
            continue
        _with_backend(backend)
        track()  # warm-up (JIT)
        map_iter()
        rows.append((label, _best(track, args.repeat), _best(map_iter, args.repeat)))
    _with_backend(None)
    print(f"{w}x{h}, {len(gmap)} Gaussians, window {args.window}; camera frame {t_cam * 1e3:.1f} ms")
    for label, t_tr, t_map in rows:
        print(f"{label:8s} tracking iteration {t_tr * 1e3:8.1f} ms   mapping iteration {t_map * 1e3:8.1f} ms")
    if len(rows) == 2:
        print(f"ratio torch/default: tracking {rows[1][1] / rows[0][1]:.1f}x, "
              f"mapping {rows[1][2] / rows[0][2]:.1f}x")


if __name__ == "__main__":
    main()
