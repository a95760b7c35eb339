"""Trajectory error of online SLAM on MuJoCo camera frames with a drifting odometry prior (issue 10 check).

Issue 10 asks: "Tracking on camera frames from a scripted path with a 5 cm-drift
prior: trajectory RMSE ≤ 2 cm, and the truth never serves as its own estimate
(frames come from MuJoCo, not from our renderer)". This runs that experiment:

- frames: the ROV camera (``sim.camera.RovCamera``, MuJoCo through EGL, water
  per ``--turbidity``) on the ``small`` facility, every 5 cm along the route
  from arc 1 m, heading along it (10 Hz at 0.5 m/s);
- odometry: the true camera pose with a world-frame offset that grows linearly
  from 0 to ``--drift`` (5 cm) over the run, in a fixed random direction;
- SLAM: :class:`sim.splat.survey.OnlineMapper` (MonoGS front end and back end,
  the depth prior with 2 % noise), anchored at the first frame's odometry (the
  truth there). ``--prior absolute`` hands it the odometry pose itself;
  ``--prior increment`` (what a SLAM front end does with wheel or DVL odometry)
  the last estimate moved by the odometry's own increment since the last frame.

Printed: the RMSE of the estimated camera positions against the truth over
frames 1…N−1, the same for the odometry, the largest error, and the mean error
in the camera's axes (right, down, forward), cm.

Usage: ``MUJOCO_GL=egl python benchmarks/bench_tracking_drift.py [--size 160 120]
[--frames 30] [--downsample 4] [--prior increment] [--turbidity 1.0]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim.camera import CameraConfig, RovCamera
from sim.splat import MappingConfig, SplatConfig, TrackingConfig
from sim.splat.survey import OnlineMapper
from sim.world import build_facility, preset


def _pose_at(route, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position on the route at arc ``s`` and the yaw quaternion (xyzw) along it."""
    p = route.point_at(s)[0]
    ahead = route.point_at(s + 0.05)[0]
    yaw = np.arctan2(ahead[1] - p[1], ahead[0] - p[0])
    return p, np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def run(args) -> dict:
    fac = build_facility(preset("small"), 0)
    rng = np.random.default_rng(args.seed)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    cfg = SplatConfig(
        mapping=MappingConfig(downsample=args.downsample, iterations=args.iterations,
                              first_frame_iterations=args.first_frame_iterations),
        tracking=TrackingConfig(iterations=args.tracking_iterations, depth_weight=args.depth_weight),
    )
    mapper = OnlineMapper(cfg, rng=np.random.default_rng(args.seed + 1), scene_extent=2.0)
    w, h = args.size
    errs, odo_errs, cam_errs = [], [], []
    est = odo_prev = None
    t0 = time.perf_counter()
    with RovCamera(fac, CameraConfig(width=w, height=h, turbidity=args.turbidity)) as cam:
        for k in range(args.frames):
            frame = cam.render(*_pose_at(fac.route, 1.0 + 0.05 * k), int(k * 100_000_000))
            truth = frame.T_world_cam
            drift = np.eye(4)
            drift[:3, 3] = args.drift * direction * k / max(args.frames - 1, 1)
            odo = drift @ truth
            if args.prior == "absolute" or est is None:
                prior = odo
            else:
                prior = est @ np.linalg.inv(odo_prev) @ odo
            est = mapper.step(frame, pose_prior=prior)
            odo_prev = odo
            if k:
                e = est[:3, 3] - truth[:3, 3]
                errs.append(np.linalg.norm(e))
                odo_errs.append(np.linalg.norm(odo[:3, 3] - truth[:3, 3]))
                cam_errs.append(truth[:3, :3].T @ e)  # in the camera's axes (OpenCV: right, down, forward)
    out = {
        "rmse_cm": 100 * float(np.sqrt(np.mean(np.square(errs)))),
        "odometry_rmse_cm": 100 * float(np.sqrt(np.mean(np.square(odo_errs)))),
        "max_cm": 100 * float(np.max(errs)),
        "mean_cam_cm": 100 * np.mean(cam_errs, axis=0),
        "keyframes": mapper.state.n_keyframes,
        "gaussians": len(mapper.state.gmap),
        "seconds": time.perf_counter() - t0,
        "errors_cm": 100 * np.asarray(errs),
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120))
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--downsample", type=int, default=4)
    ap.add_argument("--iterations", type=int, default=150)
    ap.add_argument("--first-frame-iterations", type=int, default=500)
    ap.add_argument("--tracking-iterations", type=int, default=TrackingConfig().iterations)
    ap.add_argument("--depth-weight", type=float, default=TrackingConfig().depth_weight)
    ap.add_argument("--prior", choices=("absolute", "increment"), default="increment")
    ap.add_argument("--drift", type=float, default=0.05, help="odometry drift at the last frame, m")
    ap.add_argument("--turbidity", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    r = run(args)
    w, h = args.size
    print(f"{w}x{h}, {args.frames} frames, downsample {args.downsample}, prior {args.prior}, "
          f"tracking iterations {args.tracking_iterations}, depth weight {args.depth_weight:g}, "
          f"turbidity {args.turbidity:g}: {r['keyframes']} keyframes, {r['gaussians']} Gaussians, "
          f"{r['seconds']:.0f} s")
    print(f"  trajectory RMSE {r['rmse_cm']:.2f} cm (goal 2), odometry {r['odometry_rmse_cm']:.2f} cm, "
          f"largest {r['max_cm']:.2f} cm")
    right, down, fwd = r["mean_cam_cm"]
    print(f"  mean error in the camera's axes: right {right:+.2f}, down {down:+.2f}, forward {fwd:+.2f} cm")
    print("  per frame (cm):", " ".join(f"{e:.1f}" for e in r["errors_cm"]))


if __name__ == "__main__":
    main()
