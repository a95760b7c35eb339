"""Tests of sim.splat.tracking: se(3) exponential, constant-velocity prior, pose refinement."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from sim.splat import Camera, GaussianMap, TrackingConfig, render, se3_exp, track_frame
from sim.splat.tracking import constant_velocity_prior, photometric_loss

torch.set_num_threads(1)


def test_se3_exp_rotation_is_rodrigues_and_pure_translation_is_a_shift():
    phi = np.array([0.3, -0.2, 0.5])
    t = se3_exp(torch.zeros(3, dtype=torch.float64), torch.tensor(phi))
    np.testing.assert_allclose(t[:3, :3].numpy(), Rotation.from_rotvec(phi).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(t[:3, 3].numpy(), 0, atol=1e-15)
    shift = se3_exp(
        torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64), torch.zeros(3, dtype=torch.float64)
    )
    np.testing.assert_allclose(
        shift.numpy(), [[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], atol=1e-15
    )


def test_constant_velocity_prior_extrapolates_a_steady_motion():
    step = se3_exp(
        torch.tensor([0.1, 0.0, 0.02], dtype=torch.float64),
        torch.tensor([0.0, 0.05, 0.01], dtype=torch.float64),
    )
    v0 = se3_exp(
        torch.tensor([0.3, -0.1, 0.2], dtype=torch.float64),
        torch.tensor([0.2, 0.1, -0.3], dtype=torch.float64),
    )
    v1, v2 = step @ v0, step @ step @ v0
    np.testing.assert_allclose(constant_velocity_prior(v1, v0).numpy(), v2.numpy(), atol=1e-12)
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        constant_velocity_prior(torch.eye(3), torch.eye(4))


def test_photometric_loss_ignores_dark_pixels_and_weights_by_alpha():
    target = torch.zeros(2, 2, 3)
    target[0, 0] = 0.5
    rgb = torch.ones(2, 2, 3)
    alpha = torch.full((2, 2), 0.5)
    # only pixel (0, 0) counts: 0.5 · |1 − 0.5|
    assert float(photometric_loss(rgb, alpha, target, rgb_boundary=0.01)) == pytest.approx(0.25)


def _textured_wall(seed: int = 1, n: int = 300) -> GaussianMap:
    g = torch.Generator().manual_seed(seed)
    xy = (torch.rand(n, 2, generator=g) - 0.5) * torch.tensor([3.2, 2.4])
    z = 2.0 + 0.4 * torch.rand(n, 1, generator=g)
    colours = 0.1 + 0.9 * torch.rand(n, 3, generator=g)
    return GaussianMap.from_points(torch.cat([xy, z], 1), colours, scales=0.07, opacity=0.9)


def _pose_error(a: torch.Tensor, b: torch.Tensor) -> tuple[float, float]:
    d = a @ torch.linalg.inv(b)
    cos = max(-1.0, min(1.0, (float(torch.trace(d[:3, :3])) - 1) / 2))
    return float(d[:3, 3].norm()), math.degrees(math.acos(cos))


def test_tracking_recovers_a_small_known_pose_offset():
    gmap = _textured_wall()
    truth = Camera(
        **Camera.pinhole(48, 36, hfov_deg=70), width=48, height=36, world_to_camera=torch.eye(4)
    )
    observed = render(gmap, truth).rgb.detach()
    offset = se3_exp(torch.tensor([0.03, -0.02, 0.02]), torch.tensor([0.01, -0.012, 0.008]))
    start = offset @ truth.world_to_camera
    # larger steps than MonoGS's (1e-3 m, 3e-3 rad) so that 40 iterations suffice here
    cfg = TrackingConfig(iterations=40, lr_translation=0.003, lr_rotation=0.003)
    result = track_frame(gmap, observed, truth.with_pose(start), config=cfg)
    t0, r0 = _pose_error(start, truth.world_to_camera)
    t1, r1 = _pose_error(result.world_to_camera, truth.world_to_camera)
    assert t0 > 0.04 and r0 > 0.9
    assert t1 < t0 / 4 and r1 < r0 / 4, (t0, r0, t1, r1)
    assert result.iterations <= 40


def test_tracking_checks_the_image_shape():
    cam = Camera(
        **Camera.pinhole(16, 12, hfov_deg=60), width=16, height=12, world_to_camera=torch.eye(4)
    )
    with pytest.raises(ValueError, match=r"image must be \(12, 16, 3\), got \(16, 12, 3\)"):
        track_frame(_textured_wall(n=5), torch.zeros(16, 12, 3), cam)
