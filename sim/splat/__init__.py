"""3D Gaussian Splatting map, CPU renderer, mapping and tracking (paper III-C).

Render an exocentric frame::

    from sim.splat import Camera, render_exocentric_frame
    cam = Camera.from_body_pose(position, quat_xyzw, width=320, height=240, hfov_deg=90)
    frame = render_exocentric_frame(gmap, cam, box_corners_world)  # (240, 320, 3) uint8
"""

from ._camera import Camera
from ._gaussians import GaussianMap, covariance_3d, quat_to_rotmat
from ._project import Projection, project_gaussians
from ._reference import render_reference
from ._sh import eval_sh_basis, rgb_to_sh_dc, sh_to_colour
from .config import KeyframeConfig, MappingConfig, SplatConfig, TrackingConfig
from .mapping import (
    Keyframe,
    backproject,
    covisibility,
    insert_from_depth,
    is_keyframe,
    median_depth,
    optimise_map,
    prune,
)
from .render import RasterizeMode, RenderOutput, render
from .slam import SlamState, slam_step, start_slam
from .tracking import TrackResult, constant_velocity_prior, se3_exp, track_frame
from .wireframe import GOLDEN_YELLOW, draw_box_wireframe, render_exocentric_frame

__all__ = [
    "Camera",
    "GaussianMap",
    "covariance_3d",
    "quat_to_rotmat",
    "Projection",
    "project_gaussians",
    "render_reference",
    "eval_sh_basis",
    "rgb_to_sh_dc",
    "sh_to_colour",
    "KeyframeConfig",
    "MappingConfig",
    "SplatConfig",
    "TrackingConfig",
    "Keyframe",
    "backproject",
    "covisibility",
    "insert_from_depth",
    "is_keyframe",
    "median_depth",
    "optimise_map",
    "prune",
    "RasterizeMode",
    "RenderOutput",
    "render",
    "SlamState",
    "slam_step",
    "start_slam",
    "TrackResult",
    "constant_velocity_prior",
    "se3_exp",
    "track_frame",
    "GOLDEN_YELLOW",
    "draw_box_wireframe",
    "render_exocentric_frame",
]
