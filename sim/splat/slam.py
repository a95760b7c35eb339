"""One frame of MonoGS-style Gaussian-splatting SLAM (III-C): track, then map on keyframes.

The top level of ``sim.splat``'s SLAM, as MonoGS splits it (Matsuki et al.
2024, doi:10.1109/CVPR52733.2024.01708): the frontend tracks every frame
against the map (``tracking.track_frame`` from a constant-velocity prior, or
from the vehicle's own state estimate when given); a frame that passes the
keyframe test (``mapping.is_keyframe``) goes to the backend, which inserts
Gaussians over the whole view from the frame's depth prior (as MonoGS does) and optimises the map over the keyframe window
(``mapping.optimise_window``) on MonoGS's schedule: a long first-frame
optimisation with a tiny prune threshold, then the opacity prune and
densification every ``prune_every`` iterations after ``prune_warmup``,
never on the Gaussians the keyframe just inserted. Here the two run one after
the other in the caller's thread.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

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
    optimise_window,
)
from .render import render
from .tracking import constant_velocity_prior, track_frame

__all__ = ["SlamState", "start_slam", "slam_step", "map_keyframe"]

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
    inserted_by : ndarray of shape (N,), optional
        int64: for each Gaussian, the index (0, 1, …) of the keyframe that
        inserted it (a densified child inherits its parent's).
    n_keyframes : int
        Keyframes mapped so far (the window keeps only the last few).
    """

    gmap: GaussianMap
    keyframes: tuple[Keyframe, ...]
    poses: tuple[Tensor, ...]
    inserted_by: np.ndarray | None = None
    n_keyframes: int = 1


def map_keyframe(
    gmap: GaussianMap | None,
    inserted_by: np.ndarray | None,
    keyframes: tuple[Keyframe, ...],
    kf: Keyframe,
    kf_index: int,
    *,
    config: SplatConfig,
    rng: np.random.Generator,
    scene_extent: float,
) -> tuple[GaussianMap, np.ndarray, tuple[Keyframe, ...]]:
    """Insert where the map does not cover ``kf``, then optimise the window on MonoGS's schedule."""
    # MonoGS inserts over the whole keyframe (``extend_from_pcd_seq``), not only where the
    # map is thin; the opacity prune later removes what is redundant. (Inserting only where
    # the render's alpha < 0.5 let a prune empty a well-covered view.)
    n_old = 0 if gmap is None else len(gmap)
    grown = insert_from_depth(gmap, kf.image, kf.depth, kf.camera, rng=rng, config=config.mapping)
    ids = np.concatenate([np.zeros(0, np.int64) if inserted_by is None else inserted_by,
                          np.full(len(grown) - n_old, kf_index, np.int64)])  # fmt: skip
    window = (*keyframes, kf)[-config.keyframe.window :]
    first = gmap is None
    m = config.mapping
    update = optimise_window(
        grown,
        list(window),
        scene_extent=scene_extent,
        # never prune what this keyframe just inserted (the first frame's own tiny
        # threshold is its protection, as in MonoGS)
        protected=None if first else ids == kf_index,
        iterations=m.first_frame_iterations if first else m.iterations,
        prune_opacity=m.first_frame_prune_opacity if first else m.prune_opacity,
        rng=rng,
        first_frame=first,
        config=m,
    )
    return update.gmap, ids[update.origin], window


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
    gmap, ids, window = map_keyframe(None, None, (), kf, 0, config=cfg, rng=rng,
                                      scene_extent=scene_extent)  # fmt: skip
    return SlamState(gmap, window, (camera.world_to_camera.detach(),), ids, 1)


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
    tracked = track_frame(state.gmap, image, camera.with_pose(pose_prior), depth=depth,
                          config=cfg.tracking)  # fmt: skip
    cam = camera.with_pose(tracked.world_to_camera)
    last = state.keyframes[-1]
    with torch.no_grad():
        out = render(state.gmap, last.camera)
    depth_med = median_depth(out.depth, out.alpha)
    # a map that no longer covers its last keyframe (emptied by pruning, or nothing in
    # view) cannot give the keyframe test its median depth: map this frame, so the run
    # recovers instead of never mapping again
    new_kf = not math.isfinite(depth_med) or is_keyframe(
        cam,
        last.camera,
        overlap=covisibility(state.gmap, cam, last.camera),
        median_depth=depth_med,
        config=cfg.keyframe,
    )
    poses = (*poses, tracked.world_to_camera)
    if not new_kf:
        return replace(state, poses=poses), False
    logger.debug("keyframe %d after %d tracking steps", state.n_keyframes, tracked.iterations)
    ids = state.inserted_by
    if ids is None or ids.shape != (len(state.gmap),):
        ids = np.zeros(len(state.gmap), np.int64)
    gmap, ids, window = map_keyframe(
        state.gmap,
        ids,
        state.keyframes,
        Keyframe(image, cam, depth),
        state.n_keyframes,
        config=cfg,
        rng=rng,
        scene_extent=scene_extent,
    )
    return SlamState(gmap, window, poses, ids, state.n_keyframes + 1), True
