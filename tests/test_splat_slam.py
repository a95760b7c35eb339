"""Tests of sim.splat.slam: tracking and mapping together on a synthetic moving camera."""

from __future__ import annotations

import numpy as np
import torch

from sim.splat import (
    Camera,
    GaussianMap,
    MappingConfig,
    SplatConfig,
    TrackingConfig,
    render,
    se3_exp,
)
from sim.splat.slam import slam_step, start_slam
from sim.splat.tracking import constant_velocity_prior

torch.set_num_threads(1)
W, H = 48, 36


def _wall() -> GaussianMap:
    g = torch.Generator().manual_seed(11)
    n = 500
    xy = (torch.rand(n, 2, generator=g) - 0.5) * torch.tensor([5.0, 2.4])
    z = 2.0 + 0.3 * torch.rand(n, 1, generator=g)
    return GaussianMap.from_points(
        torch.cat([xy, z], 1), 0.1 + 0.9 * torch.rand(n, 3, generator=g), scales=0.07, opacity=0.9
    )


def _frame(truth: GaussianMap, x: float):
    cam = Camera.look_at(
        (x, 0.0, 0.0), (x, 0.0, 1.0), up=(0.0, -1.0, 0.0), width=W, height=H, hfov_deg=70.0
    )
    with torch.no_grad():
        out = render(truth, cam)
    depth = torch.where(out.alpha > 0.5, out.depth / out.alpha.clamp_min(1e-6), 0.0)
    return out.rgb, depth, cam


def _err(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a @ torch.linalg.inv(b))[:3, 3].norm())


def test_moving_camera_is_tracked_and_new_view_is_mapped():
    cfg = SplatConfig(
        # denser insertion and faster rates than the defaults, so that a few steps give a
        # map good enough to track against; pruning at 0.2 keeps the fresh (α = 0.5) ones
        mapping=MappingConfig(
            downsample=3,
            iterations=15,
            first_frame_iterations=15,
            prune_opacity=0.2,
            lr_sh_dc=0.05,
            lr_means=1e-3,
            lr_log_scales=0.01,
        ),
        tracking=TrackingConfig(iterations=30, lr_translation=0.002, lr_rotation=0.002),
    )
    truth, rng = _wall(), np.random.default_rng(0)
    rgb0, depth0, cam0 = _frame(truth, 0.0)
    state = start_slam(rgb0, depth0, cam0, rng=rng, scene_extent=3.0, config=cfg)
    n0 = len(state.gmap)
    assert n0 > 0.8 * int((depth0 > 0).sum()) / 3

    # 20 cm to the right (> 0.08 × ~2.1 m median depth): a keyframe; odometry off by 3 cm
    rgb1, depth1, cam1 = _frame(truth, 0.2)
    prior = se3_exp(torch.tensor([0.02, -0.015, 0.015]), torch.zeros(3)) @ cam1.world_to_camera
    state, kf = slam_step(
        state, rgb1, cam1, depth=depth1, rng=rng, scene_extent=3.0, pose_prior=prior, config=cfg
    )
    assert kf and len(state.keyframes) == 2
    # the map is a one-view reconstruction, so the optimum is near, not at, the truth
    assert _err(state.poses[-1], cam1.world_to_camera) < 0.75 * _err(prior, cam1.world_to_camera)
    assert len(state.gmap) > n0  # the newly seen strip was filled in

    # then 2 cm more with no odometry: the constant-velocity prior, refined by tracking
    rgb2, depth2, cam2 = _frame(truth, 0.22)
    cv_prior = constant_velocity_prior(state.poses[-1], state.poses[-2])
    state, kf = slam_step(state, rgb2, cam2, depth=depth2, rng=rng, scene_extent=3.0, config=cfg)
    assert not kf and len(state.poses) == 3 and len(state.keyframes) == 2
    assert _err(state.poses[-1], cam2.world_to_camera) < _err(cv_prior, cam2.world_to_camera)
