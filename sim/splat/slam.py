"""One frame of MonoGS-style Gaussian-splatting SLAM (III-C): track, then map on keyframes.

The top level of ``sim.splat``'s SLAM, as MonoGS splits it (Matsuki et al.
2024, doi:10.1109/CVPR52733.2024.01708): the frontend tracks every frame
against the map (``tracking.track_frame`` from a constant-velocity prior, or
from the vehicle's own state estimate when given); a frame that passes the
keyframe test (``mapping.is_keyframe``) goes to the backend, which inserts
Gaussians where the map does not yet cover the view (rendered alpha < 0.5)
from the frame's depth prior, optimises the map over the keyframe window and
prunes it. Here the two run one after the other in the caller's thread.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ._camera import Camera
from ._gaussians import GaussianMap
from .config import SplatConfig
from .mapping import (
    Keyframe,
    covisibility,
    insert_from_depth,
    is_keyframe,
    median_depth,
    optimise_map,
    prune,
)
from .render import render
from .tracking import constant_velocity_prior, track_frame

__all__ = ["SlamState", "start_slam", "slam_step"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SlamState:
    """The map and what the next frame needs.

    Attributes
    ----------
    gmap : GaussianMap
    keyframes : tuple of Keyframe
        The window, newest last.
    poses : tuple of Tensor of shape (4, 4)
        World → camera pose of every frame so far.
    """

    gmap: GaussianMap
    keyframes: tuple[Keyframe, ...]
    poses: tuple[Tensor, ...]


def _map_keyframe(
    gmap: GaussianMap | None,
    keyframes: tuple[Keyframe, ...],
    kf: Keyframe,
    *,
    config: SplatConfig,
    rng: np.random.Generator,
    scene_extent: float,
) -> tuple[GaussianMap, tuple[Keyframe, ...]]:
    mask = None
    if gmap is not None and len(gmap):
        with torch.no_grad():
            mask = render(gmap, kf.camera).alpha < 0.5  # where the map does not cover the view
    gmap = insert_from_depth(
        gmap, kf.image, kf.depth, kf.camera, rng=rng, config=config.mapping, mask=mask
    )
    window = (*keyframes, kf)[-config.keyframe.window :]
    gmap = optimise_map(gmap, list(window), scene_extent=scene_extent, config=config.mapping)
    gmap = prune(gmap, [k.camera for k in window], scene_extent=scene_extent, config=config.mapping)
    return gmap, window


def start_slam(
    image: Tensor,
    depth: Tensor,
    camera: Camera,
    *,
    rng: np.random.Generator,
    scene_extent: float,
    config: SplatConfig | None = None,
) -> SlamState:
    """The first keyframe: a map from ``depth`` (H, W) m and ``image`` (H, W, 3) at ``camera``."""
    cfg = config or SplatConfig()
    kf = Keyframe(image, camera, depth)
    gmap, window = _map_keyframe(None, (), kf, config=cfg, rng=rng, scene_extent=scene_extent)
    return SlamState(gmap, window, (camera.world_to_camera.detach(),))


def slam_step(
    state: SlamState,
    image: Tensor,
    camera: Camera,
    *,
    depth: Tensor,
    rng: np.random.Generator,
    scene_extent: float,
    pose_prior: Tensor | None = None,
    config: SplatConfig | None = None,
) -> tuple[SlamState, bool]:
    """Track ``image`` and, if it is a keyframe, extend and refine the map.

    Parameters
    ----------
    state : SlamState
    image : Tensor of shape (H, W, 3)
    camera : Camera
        Intrinsics; its pose is ignored.
    depth : Tensor of shape (H, W)
        Depth prior (monocular estimate or sensor), m; 0 where unknown.
    rng : numpy.random.Generator
    scene_extent : float
        m.
    pose_prior : Tensor of shape (4, 4), optional
        World → camera guess (e.g. from the vehicle's state estimate); default
        the constant-velocity prior.
    config : SplatConfig, optional

    Returns
    -------
    state : SlamState
    keyframe : bool
        Whether the frame became a keyframe.
    """
    cfg = config or SplatConfig()
    poses = state.poses
    if pose_prior is None:
        pose_prior = constant_velocity_prior(poses[-1], poses[-2]) if len(poses) > 1 else poses[-1]
    tracked = track_frame(state.gmap, image, camera.with_pose(pose_prior), config=cfg.tracking)
    cam = camera.with_pose(tracked.world_to_camera)
    last = state.keyframes[-1]
    with torch.no_grad():
        out = render(state.gmap, last.camera)
    new_kf = is_keyframe(
        cam,
        last.camera,
        overlap=covisibility(state.gmap, cam, last.camera),
        median_depth=median_depth(out.depth, out.alpha),
        config=cfg.keyframe,
    )
    poses = (*poses, tracked.world_to_camera)
    if not new_kf:
        return SlamState(state.gmap, state.keyframes, poses), False
    logger.debug("keyframe %d after %d tracking steps", len(state.keyframes), tracked.iterations)
    gmap, window = _map_keyframe(
        state.gmap,
        state.keyframes,
        Keyframe(image, cam, depth),
        config=cfg,
        rng=rng,
        scene_extent=scene_extent,
    )
    return SlamState(gmap, window, poses), True
