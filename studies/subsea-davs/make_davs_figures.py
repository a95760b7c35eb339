"""Fig. 2- and Fig. 3-like pictures of the exocentric view (paper III-A–C), from the simulator.

    MUJOCO_GL=egl .venv/bin/python studies/subsea-davs/make_davs_figures.py [--facility default] [--seed 2026]

Writes next to this study's README (``figures/``):

- ``fig2_fixed_vs_davs.png`` — the paper's Fig. 2 situation: a fixed
  third-person camera (a pan-tilt camera at a fixed place, aimed at the ROV)
  whose sight line to the ROV a structure blocks, beside the DAVS view at the
  same moment; both are renders of the exocentric station's map with the
  ROV's box as the golden-yellow wireframe (drawn over everything, so the
  hidden ROV's place shows in the fixed view);
- ``fig3_novel_view.png`` — a novel view of the map (a pose no camera took:
  above and to the side of the route) beside MuJoCo's render of the facility
  from the same pose (the truth the map stands for).

The ROV flies the route's centerline (scripted, 0.5 m/s); DAVS runs on it at
10 Hz as in a trial (:class:`sim.stations.ExocentricStation`'s camera and map).
The map is the station's (``sim.stations.maps``); until the camera-built map
is wired in, that is the stand-in map of the facility's surfaces.
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
logger = logging.getLogger("make_davs_figures")


def _quat_of(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()  # x, y, z, w


def _clear(facility, a: np.ndarray, b: np.ndarray, slack: float = 0.3) -> bool:
    d = float(np.linalg.norm(b - a))
    return bool(facility.raycast(a[None], ((b - a) / d)[None], d)[0] >= d - slack)


def _find_occlusion(facility, centerline, station, *, step_m=0.05):
    """Fly the centerline with DAVS; find a fixed camera (a pan-tilt camera 0.5 m above a route
    point behind the ROV) that saw the ROV and then loses it behind a structure while the DAVS
    view at that moment is clear. Returns (s, ROV position, fixed eye, DAVS viewpoint)."""
    s_all = np.arange(0.5, float(centerline.s[-1]) - 0.5, step_m)
    views = []
    for s in s_all:  # 10 Hz at 0.5 m/s: one DAVS step per 5 cm
        views.append(station.davs.update(centerline.point_at(s)))
    for s_fix in np.arange(0.5, float(centerline.s[-1]) - 4.0, 1.0):
        eye = centerline.point_at(s_fix) + np.array([0.0, 0.0, 0.5])
        seen = False
        for k in np.flatnonzero(s_all > s_fix + 1.0):
            p = centerline.point_at(s_all[k])
            d = float(np.linalg.norm(p - eye))
            if d > 7.0:
                break
            if _clear(facility, eye, p):
                seen = True
                continue
            hit = float(facility.raycast(eye[None], ((p - eye) / d)[None], d)[0])
            # a structure well in front of the ROV hides it; the DAVS camera sees it
            if seen and d > 3.0 and hit < 0.75 * d and _clear(facility, views[k].position, p):
                return float(s_all[k]), p, eye, views[k]
    raise SystemExit("no moment with a fixed camera occluded and the DAVS view clear on this route")


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--facility", default="default")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--out", type=Path, default=HERE / "figures")
    args = ap.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    from sim.camera import CameraConfig, RovCamera
    from sim.operator import Centerline
    from sim.operator.davs_view import ExoCameraConfig
    from sim.splat import Camera, draw_box_wireframe, render
    from sim.stations import ExocentricStation, StationContext
    from sim.stations.exocentric import box_corners
    from sim.trial_config import TrialConfig, resolve_facility
    from sim.world import build_facility

    cfg = TrialConfig(facility=args.facility)
    facility = build_facility(resolve_facility(cfg.facility), args.seed)
    half = 0.5 * np.asarray(cfg.vehicle.hull_size, float)
    station = ExocentricStation(StationContext(facility=facility, config=cfg, half_extents=half,
                                               telemetry_s=0.0, n_actuators=8))
    centerline = Centerline(facility.route.centerline)
    from sim.davs import look_at

    s, p, fixed_eye, davs = _find_occlusion(facility, centerline, station)
    R_fixed = look_at(fixed_eye, p)
    tangent = centerline.tangent_at(s)
    yaw = math.atan2(tangent[1], tangent[0])
    q_rov = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    box = box_corners(p, q_rov, half)
    logger.info("occluded fixed view at s = %.2f m of the route, ROV at %s", s, np.round(p, 2))

    exo = ExoCameraConfig(screen_size=(480, 360))
    station.renderer.config = exo
    gmap = station.map.gaussians_near(0, p, 12.0)
    fixed = station.renderer.screen(gmap, eye=fixed_eye, orientation=_quat_of(R_fixed), box=box)
    near = station.map.gaussians_near(0, p, exo.render_radius_m)
    davs_img = station.renderer.screen(near, eye=davs.position, orientation=davs.orientation, box=box)
    args.out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.9))
    for ax, img, title in ((axes[0], fixed, "fixed third-person view (occluded)"),
                           (axes[1], davs_img, "DAVS view at the same moment")):
        ax.imshow(img)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    fig.suptitle(f"Fig. 2-like: the ROV {np.linalg.norm(p - fixed_eye):.1f} m from the fixed camera, "
                 f"behind a structure (facility '{args.facility}', s = {s:.1f} m)", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out / "fig2_fixed_vs_davs.png", dpi=110)
    plt.close(fig)

    # Fig. 3-like: a novel view — above and beside the route, looking down at the ROV
    lateral = np.array([-tangent[1], tangent[0], 0.0])
    eye = p - 1.5 * tangent + 1.0 * lateral + np.array([0.0, 0.0, 0.9])
    R = look_at(eye, p + 1.5 * tangent)
    q = _quat_of(R)
    w, h = 480, 360
    cam = Camera.from_body_pose(eye, q, width=w, height=h, hfov_deg=80.0)
    with torch.no_grad():
        novel = render(station.map.gaussians_near(0, p, 8.0), cam,
                       background=torch.tensor((0.05, 0.18, 0.22))).rgb.clamp(0, 1).numpy()
    novel = np.rint(draw_box_wireframe(novel, box, cam) * 255).astype(np.uint8)
    # MuJoCo's render from that pose: the ROV camera placed so that its optical centre is the eye
    # (its mount sits half a hull length ahead of the body origin, on the body's x axis)
    rov_cam = RovCamera(facility, CameraConfig(width=w, height=h, hfov_deg=80.0, turbidity=0.0),
                        vehicle_config=cfg.vehicle)
    body = eye - R[:, 0] * half[0]
    truth = rov_cam.render(body, q).rgb
    rov_cam.close()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.9))
    for ax, img, title in ((axes[0], novel, "novel view rendered from the map"),
                           (axes[1], truth, "the facility from the same pose (MuJoCo, clear water)")):
        ax.imshow(img)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    fig.suptitle("Fig. 3-like: a view no camera took, from the Gaussian map", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out / "fig3_novel_view.png", dpi=110)
    plt.close(fig)
    logger.info("wrote %s", ", ".join(str(args.out / n) for n in ("fig2_fixed_vs_davs.png", "fig3_novel_view.png")))


if __name__ == "__main__":
    main()
