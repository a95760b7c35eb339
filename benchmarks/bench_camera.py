"""ROV camera frame cost: the screen path (one pass) against the two-pass frame, same process.

Run: ``MUJOCO_GL=egl .venv/bin/python benchmarks/bench_camera.py [--frames N]``

The camera of :mod:`sim.camera` at its default resolution (320×240) flies
along the ``small`` facility's centerline. The reference is
``RovCamera.render(..., depth=True)``: a colour pass and MuJoCo's
segmentation-mode depth pass, each read back with its own
``mjr_readPixels``. The screen path, ``depth=False`` (what
:class:`sim.stations.egocentric.RovCameraScreen` uses for the console and
``--render``), renders once and reads colour and z-buffer in one call.
Both apply the water model. Printed: ms per frame each way (CPU time and
wall), the ratio, and the frames per wall second of the screen path.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from sim.camera import CameraConfig, RovCamera
from sim.world import build_facility, preset


def _poses(fac, n: int):
    s = 1.0 + np.arange(n) * 0.1  # 1 m/s at 10 Hz
    pos = fac.route.point_at(s)
    tangent = fac.route.tangent_at(s)
    yaw = np.arctan2(tangent[:, 1], tangent[:, 0])
    return [(p, np.array([0.0, 0.0, math.sin(y / 2), math.cos(y / 2)])) for p, y in zip(pos, yaw, strict=True)]


def _time(cam: RovCamera, poses, *, depth: bool) -> tuple[float, float]:
    cam.render(*poses[0], depth=depth)  # warm-up
    w0, c0 = time.perf_counter(), time.process_time()
    for p, q in poses:
        cam.render(p, q, depth=depth)
    return (time.perf_counter() - w0) / len(poses), (time.process_time() - c0) / len(poses)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    args = ap.parse_args()
    fac = build_facility(preset("small"), 0)
    poses = _poses(fac, args.frames)
    with RovCamera(fac, CameraConfig()) as cam:
        # interleave twice so a load change on the box falls on both
        ref1, one1 = _time(cam, poses, depth=True), _time(cam, poses, depth=False)
        ref2, one2 = _time(cam, poses, depth=True), _time(cam, poses, depth=False)
    ref = tuple(min(a, b) for a, b in zip(ref1, ref2, strict=True))
    one = tuple(min(a, b) for a, b in zip(one1, one2, strict=True))
    w, h = CameraConfig().width, CameraConfig().height
    print(f"RovCamera {w}x{h}, {args.frames} frames on 'small' (best of 2 interleaved runs)")
    print(f"two-pass (depth=True):  {1e3 * ref[0]:7.2f} ms wall  {1e3 * ref[1]:7.2f} ms CPU per frame")
    print(f"one-pass (depth=False): {1e3 * one[0]:7.2f} ms wall  {1e3 * one[1]:7.2f} ms CPU per frame")
    print(f"ratio two-pass / one-pass: {ref[0] / one[0]:.2f}x wall, {ref[1] / one[1]:.2f}x CPU; "
          f"screen path {1.0 / one[0]:.1f} frames per wall second")


if __name__ == "__main__":
    main()
