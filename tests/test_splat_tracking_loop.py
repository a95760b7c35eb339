"""Tests of the tracking iteration's pieces (sim.splat._loss, sim.splat.tracking.PoseRefiner).

References: the torch expression of MonoGS's tracking loss differentiated by
autograd (``tracking_loss_torch``), ``torch.optim.Adam``, and the loop written
with the twist in the autograd graph (``se3_exp(ρ, φ) @ V``) — the iteration
before the fused loss and the closed-form pose gradient.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.splat import Camera, GaussianMap, TrackingConfig, render, se3_exp, track_frame
from sim.splat._loss import TrackingTarget, tracking_loss
from sim.splat.tracking import PoseRefiner, tracking_loss_torch

torch.set_num_threads(1)

DTYPES = {"float32": torch.float32, "float64": torch.float64}


def _images(seed: int, h: int, w: int, dtype: torch.dtype, dark: float, unknown: float):
    """rgb, depth, alpha (requiring grad), the observed image and a depth prior with holes."""
    g = torch.Generator().manual_seed(seed)
    image = torch.rand(h, w, 3, generator=g)
    image[torch.rand(h, w, generator=g) < dark] *= 0.02  # some pixels at or below the boundary
    rgb = torch.rand(h, w, 3, generator=g).to(dtype)
    rgb[0, 0] = image[0, 0].to(dtype)  # a zero residual (sign 0)
    alpha = torch.rand(h, w, generator=g).to(dtype)
    depth = (0.5 + 3 * torch.rand(h, w, generator=g)).to(dtype)
    prior = 0.5 + 3 * torch.rand(h, w, generator=g)
    prior[torch.rand(h, w, generator=g) < unknown] = 0.0
    return rgb.requires_grad_(), depth.requires_grad_(), alpha.requires_grad_(), image, prior


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    h=st.integers(1, 12),
    w=st.integers(1, 12),
    dtype=st.sampled_from(sorted(DTYPES)),
    dark=st.sampled_from([0.0, 0.3, 1.0]),
    unknown=st.sampled_from([0.0, 0.4, 1.0]),
    depth_weight=st.sampled_from([0.0, 0.05, 0.5]),
    use_prior=st.booleans(),
    scale=st.sampled_from([1.0, 2.5]),
)
def test_fused_loss_equals_the_torch_expression_and_its_autograd_gradients(
    seed, h, w, dtype, dark, unknown, depth_weight, use_prior, scale
):
    dt = DTYPES[dtype]
    rgb, depth, alpha, image, prior = _images(seed, h, w, dt, dark, unknown)
    kw = dict(rgb_boundary=0.01, depth_weight=depth_weight)
    prior = prior if use_prior else None
    ref = tracking_loss_torch(rgb, depth, alpha, image, depth_prior=prior, **kw)
    ours = tracking_loss(
        rgb, depth, alpha, TrackingTarget.build(image, dtype=dt, depth=prior, **kw)
    )
    assert ours.dtype == dt and ours.shape == ()
    rtol = 1e-6 if dt == torch.float32 else 1e-13
    np.testing.assert_allclose(float(ours.detach()), float(ref.detach()), rtol=rtol, atol=1e-30)
    inputs = [rgb, depth, alpha]
    g_ref = torch.autograd.grad(scale * ref, inputs, allow_unused=True)
    g_ours = torch.autograd.grad(scale * ours, inputs, allow_unused=True)
    for name, a, b in zip(("rgb", "depth", "alpha"), g_ref, g_ours):
        if a is None:  # no depth term: torch leaves depth out of the graph
            assert b is None or not b.any(), name
            continue
        assert b is not None and b.dtype == dt, name
        np.testing.assert_allclose(b.numpy(), a.numpy(), rtol=rtol, atol=0, err_msg=name)


def test_fused_loss_with_nothing_to_compare():
    # all pixels dark and no depth known: loss 0 and zero gradients, as the torch expression gives
    rgb, depth, alpha, image, prior = _images(3, 5, 4, torch.float32, dark=1.0, unknown=1.0)
    kw = dict(rgb_boundary=0.5, depth_weight=0.05)
    target = TrackingTarget.build(image, dtype=torch.float32, depth=prior, **kw)
    assert target.n_mask == 0 and target.n_known == 0
    loss = tracking_loss(rgb, depth, alpha, target)
    assert float(loss.detach()) == 0.0
    ref = tracking_loss_torch(rgb, depth, alpha, image, depth_prior=prior, **kw)
    assert float(ref.detach()) == 0.0
    for g in torch.autograd.grad(loss, [rgb, depth, alpha], allow_unused=True):
        assert g is None or not g.any()
    with pytest.raises(ValueError, match=r"must be \(5, 4, 3\)"):
        tracking_loss(rgb[:, :3], depth, alpha, target)


def _scene(dtype: torch.dtype, n: int = 400):
    g = torch.Generator().manual_seed(5)
    xy = (torch.rand(n, 2, generator=g) - 0.5) * torch.tensor([3.2, 2.4])
    z = 2.0 + 0.4 * torch.rand(n, 1, generator=g)
    colours = 0.1 + 0.9 * torch.rand(n, 3, generator=g)
    gmap = GaussianMap.from_points(torch.cat([xy, z], 1), colours, scales=0.07, opacity=0.9)
    gmap = GaussianMap(**{k: v.to(dtype) for k, v in gmap.parameters().items()})
    truth = Camera(
        **Camera.pinhole(40, 30, hfov_deg=70), width=40, height=30,
        world_to_camera=torch.eye(4, dtype=dtype),
    )  # fmt: skip
    with torch.no_grad():
        out = render(gmap, truth)
    prior = torch.where(out.alpha > 0.5, out.depth / out.alpha.clamp_min(1e-6), 0.0)
    start = se3_exp(
        torch.tensor([0.03, -0.02, 0.02], dtype=dtype),
        torch.tensor([0.01, -0.012, 0.008], dtype=dtype),
    ) @ truth.world_to_camera  # fmt: skip
    return gmap, out.rgb, prior, truth.with_pose(start)


def _autograd_loop(gmap, image, camera, depth, cfg, steps):
    """The tracking loop with the twist in the graph and torch's Adam (the previous track_frame)."""
    dtype = gmap.means.dtype
    pose = camera.world_to_camera.clone()
    rho = torch.zeros(3, dtype=dtype, requires_grad=True)
    phi = torch.zeros(3, dtype=dtype, requires_grad=True)
    opt = torch.optim.Adam(
        [{"params": [rho], "lr": cfg.lr_translation}, {"params": [phi], "lr": cfg.lr_rotation}]
    )
    poses, norms = [], []
    for _ in range(steps):
        opt.zero_grad()
        out = render(gmap, camera.with_pose(se3_exp(rho, phi) @ pose))
        loss = tracking_loss_torch(
            out.rgb, out.depth, out.alpha, image, rgb_boundary=cfg.rgb_boundary,
            depth_prior=depth, depth_weight=cfg.depth_weight,
        )  # fmt: skip
        loss.backward()
        opt.step()
        with torch.no_grad():
            norms.append(float(torch.cat([rho, phi]).norm()))
            pose = se3_exp(rho, phi) @ pose
            rho.zero_()
            phi.zero_()
        poses.append(pose.clone())
    return poses, norms


@pytest.mark.parametrize("dtype", sorted(DTYPES))
@pytest.mark.parametrize("with_depth", [False, True])
def test_pose_refiner_follows_the_autograd_loop(dtype, with_depth):
    dt = DTYPES[dtype]
    gmap, image, prior, camera = _scene(dt)
    depth = prior if with_depth else None
    cfg = TrackingConfig(lr_translation=0.003, lr_rotation=0.003)
    steps = 12
    ref_poses, ref_norms = _autograd_loop(gmap, image, camera, depth, cfg, steps)
    refiner = PoseRefiner(gmap, image, camera, depth=depth, config=cfg)
    # float32 tracking amplifies round-off (a one-ulp change of the start moves a 100-step run
    # by ~1e-4 m), so the comparison is over a few steps, where it stays at round-off
    tol = 1e-6 if dt == torch.float32 else 1e-12
    for k in range(steps):
        norm = refiner.step()
        np.testing.assert_allclose(norm, ref_norms[k], rtol=tol * 10)
        np.testing.assert_allclose(
            refiner.world_to_camera.numpy(), ref_poses[k].numpy(), rtol=0, atol=tol
        )
    assert refiner.iterations == steps and refiner.world_to_camera.dtype == dt
    moved = float((ref_poses[-1] - camera.world_to_camera).abs().max())
    assert moved > 1e-3  # the steps did move the pose


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), dtype=st.sampled_from(sorted(DTYPES)))
def test_twist_gradient_adam_and_fold_match_autograd_and_torch_adam(seed, dtype):
    dt = DTYPES[dtype]
    g = torch.Generator().manual_seed(seed)
    gmap, image, _, camera = _scene(dt, n=5)
    refiner = PoseRefiner(gmap, image, camera)
    view = refiner.world_to_camera
    rho = torch.zeros(3, dtype=dt, requires_grad=True)
    phi = torch.zeros(3, dtype=dt, requires_grad=True)
    opt = torch.optim.Adam([{"params": [rho], "lr": 1e-3}, {"params": [phi], "lr": 3e-3}])
    tol = 1e-6 if dt == torch.float32 else 1e-13
    for step in range(1, 4):
        size = 10 ** float(2 * torch.rand(1, generator=g) - 1)
        g_view = (size * torch.randn(4, 4, generator=g)).to(dt)
        g_view[3] = 0
        opt.zero_grad()
        (se3_exp(rho, phi) @ view).backward(g_view)
        ours = refiner._twist_gradient(g_view)
        ref = torch.cat([rho.grad, phi.grad])
        np.testing.assert_allclose(
            ours.numpy(), ref.numpy(), rtol=tol, atol=tol * float(ref.abs().max())
        )
        opt.step()
        refiner.iterations = step
        r, p = refiner._adam(0, ref[:3]), refiner._adam(1, ref[3:])
        np.testing.assert_allclose(torch.cat([r, p]).numpy(), torch.cat([rho, phi]).detach().numpy(),
                                   rtol=tol, atol=0)  # fmt: skip
        with torch.no_grad():
            np.testing.assert_allclose(refiner._exp(r, p).numpy(), se3_exp(rho, phi).numpy(),
                                       rtol=0, atol=tol)  # fmt: skip
            rho.zero_()
            phi.zero_()


def test_track_frame_runs_the_refiner_to_convergence_or_the_cap():
    gmap, image, prior, camera = _scene(torch.float32)
    cfg = TrackingConfig(iterations=7)
    result = track_frame(gmap, image, camera, depth=prior, config=cfg)
    refiner = PoseRefiner(gmap, image, camera, depth=prior, config=cfg)
    for _ in range(7):
        refiner.step()
    assert result.iterations == 7
    assert torch.equal(result.world_to_camera, refiner.world_to_camera)
    assert result.loss == refiner.loss
    loose = track_frame(gmap, image, camera, config=TrackingConfig(iterations=50, converged=1.0))
    assert loose.iterations == 1  # the first update's norm is below 1
