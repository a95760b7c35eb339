"""Tests of sim.splat.render: both backends against the per-Gaussian reference and known images.

Tests without a ``backend`` parameter run the default backend ("cpu", the fused kernels).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.splat import Camera, GaussianMap, render, render_reference
from sim.splat._sh import rgb_to_sh_dc

torch.set_num_threads(1)
W, H = 40, 36  # 3 × 3 tiles, partial at the right and bottom
F = 30.0


def _camera(pose: torch.Tensor | None = None, dtype=torch.float64) -> Camera:
    pose = torch.eye(4, dtype=dtype) if pose is None else pose
    return Camera(fx=F, fy=F, cx=19.0, cy=17.0, width=W, height=H, world_to_camera=pose)


def _random_scene(seed: int, n: int = 24) -> GaussianMap:
    g = torch.Generator().manual_seed(seed)
    f64 = torch.float64
    means = torch.randn(n, 3, generator=g, dtype=f64) * torch.tensor([0.6, 0.5, 0.6], dtype=f64)
    means[:, 2] += 2.5
    means[0, 2] = 0.1  # behind the near plane: culled
    return GaussianMap(
        means=means,
        quats=torch.randn(n, 4, generator=g, dtype=f64),
        log_scales=torch.log(0.03 + 0.15 * torch.rand(n, 3, generator=g, dtype=f64)),
        opacity_logits=2.0 * torch.randn(n, generator=g, dtype=f64),
        sh=0.4 * torch.randn(n, 16, 3, generator=g, dtype=f64),
    ).detached(requires_grad=True)


def _pose(seed: int) -> torch.Tensor:
    from sim.splat import se3_exp

    g = torch.Generator().manual_seed(100 + seed)
    tw = 0.05 * torch.randn(6, generator=g, dtype=torch.float64)
    return se3_exp(tw[:3], tw[3:]).requires_grad_(True)


def _loss(rgb, depth, alpha):
    # fixed, pixel-varying weights so that every output pixel's gradient counts
    g = torch.Generator().manual_seed(7)
    wr = torch.rand(H, W, 3, generator=g, dtype=torch.float64)
    wd = torch.rand(H, W, generator=g, dtype=torch.float64)
    return (wr * rgb).sum() + 0.1 * (wd * depth).sum() + (wd * alpha).sum()


@pytest.mark.parametrize("backend", ["torch", "cpu"])
@pytest.mark.parametrize(("seed", "mode"), [(0, "classic"), (1, "classic"), (2, "antialiased")])
def test_forward_and_backward_match_the_reference(seed, mode, backend):
    gm, pose = _random_scene(seed), _pose(seed)
    cam = _camera(pose)
    bg = torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64)
    out = render(gm, cam, background=bg, mode=mode, backend=backend)
    ref = render_reference(gm, cam, background=bg, mode=mode)
    assert out.alpha.max() > 0.5  # the scene is not empty
    for fast, slow in zip((out.rgb, out.depth, out.alpha), ref):
        np.testing.assert_allclose(fast.detach().numpy(), slow.detach().numpy(), atol=1e-10)
    inputs = [*gm.parameters().values(), pose]
    g_fast = torch.autograd.grad(_loss(out.rgb, out.depth, out.alpha), inputs)
    g_ref = torch.autograd.grad(_loss(*ref), inputs)
    for name, a, b in zip([*gm.parameters(), "pose"], g_fast, g_ref):
        assert float(b.abs().max()) > 0, name
        np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=1e-7, atol=1e-8, err_msg=name)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 40))
def test_outputs_stay_in_range(seed, n):
    gm = _random_scene(seed, n)
    out = render(gm.detached(), _camera())
    assert float(out.alpha.min()) >= 0.0 and float(out.alpha.max()) <= 1.0
    assert float(out.rgb.min()) >= 0.0
    assert float(out.depth.min()) >= 0.0


def _single(mean, sigma, opacity, colour, dtype=torch.float64) -> GaussianMap:
    return GaussianMap.from_points(
        torch.tensor([mean], dtype=dtype),
        torch.tensor([colour], dtype=dtype),
        scales=sigma,
        opacity=opacity,
    )


@settings(max_examples=20, deadline=None)
@given(
    z=st.floats(1.0, 4.0),
    sigma=st.floats(0.01, 0.08),
    opacity=st.floats(0.05, 0.95),
    mode=st.sampled_from(["classic", "antialiased"]),
)
def test_isotropic_gaussian_on_axis_is_the_analytic_blob(z, sigma, opacity, mode):
    # on the optical axis the EWA footprint is isotropic with variance (fσ/z)² + 0.3 px²;
    # the antialiased mode scales the opacity by det ratio^½ = (fσ/z)² / ((fσ/z)² + 0.3)
    cam = _camera()
    out = render(_single([0.0, 0.0, z], sigma, opacity, [0.2, 0.6, 1.0]), cam, mode=mode)
    var = (F * sigma / z) ** 2 + 0.3
    peak = opacity if mode == "classic" else opacity * (var - 0.3) / var
    vv, uu = np.mgrid[0:H, 0:W]
    d2 = (uu - cam.cx) ** 2 + (vv - cam.cy) ** 2
    expected = np.minimum(0.99, peak * np.exp(-0.5 * d2 / var))
    radius = math.ceil(3 * math.sqrt(var))
    near = d2 <= radius**2
    shown = expected >= 1 / 255
    alpha = out.alpha.numpy()
    np.testing.assert_allclose(alpha[near & shown], expected[near & shown], rtol=1e-9)
    assert np.all(alpha[~shown] == 0)
    np.testing.assert_allclose(out.rgb.numpy()[..., 1], 0.6 * alpha, rtol=1e-9)
    np.testing.assert_allclose(out.depth.numpy(), z * alpha, rtol=1e-9)
    # radially symmetric: invariant under the mirror and the transpose about the centre
    win = alpha[17 - 15 : 17 + 16, 19 - 15 : 19 + 16]
    np.testing.assert_allclose(win, win[::-1, ::-1], atol=1e-12)
    np.testing.assert_allclose(win, win.T, atol=1e-12)


@settings(max_examples=20, deadline=None)
@given(
    u2=st.integers(20, 58),
    v2=st.integers(20, 50),
    z=st.floats(2.0, 4.0),
    opacity=st.floats(0.05, 0.3),
)
def test_blob_is_centred_at_its_projection(u2, v2, z, opacity):
    # at integer and half-integer positions the pixel grid is point-symmetric about
    # the projection, so the (truncated, sampled) blob's centroid is exactly there
    u, v = u2 / 2, v2 / 2
    cam = _camera()
    mean = [(u - cam.cx) / F * z, (v - cam.cy) / F * z, z]
    alpha = render(_single(mean, 0.15, opacity, [1.0, 1.0, 1.0]), cam).alpha.numpy()
    vv, uu = np.mgrid[0:H, 0:W]
    assert alpha.sum() > 0
    centroid = (np.sum(alpha * uu) / alpha.sum(), np.sum(alpha * vv) / alpha.sum())
    np.testing.assert_allclose(centroid, (u, v), atol=1e-9)
    peak = np.unravel_index(np.argmax(alpha), alpha.shape)
    assert abs(peak[1] - u) <= 0.5 + 1e-9 and abs(peak[0] - v) <= 0.5 + 1e-9


@settings(max_examples=20, deadline=None)
@given(
    front=st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3),
    back=st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3),
    z_front=st.floats(1.0, 2.0),
    gap=st.floats(0.1, 2.0),
)
def test_opaque_front_gaussian_hides_the_one_behind(front, back, z_front, gap):
    cam = _camera()
    f64 = torch.float64
    gm = GaussianMap.from_points(
        torch.tensor([[0.0, 0.0, z_front + gap], [0.0, 0.0, z_front]], dtype=f64),  # back first
        torch.tensor([back, front], dtype=f64),
        scales=torch.tensor([0.1, 0.1], dtype=f64),
    )
    gm = GaussianMap(**{**gm.parameters(), "opacity_logits": torch.tensor([20.0, 20.0], dtype=f64)})
    centre = render(gm, cam).rgb[17, 19].numpy()
    # α = 0.99 in front; the one behind only gets the remaining 1 %
    np.testing.assert_allclose(centre, 0.99 * np.array(front) + 0.0099 * np.array(back), atol=1e-12)


def test_empty_view_shows_the_background():
    gm = _single([0.0, 0.0, -3.0], 0.1, 0.9, [1.0, 0.0, 0.0])  # behind the camera
    bg = torch.tensor([0.0, 0.3, 0.7], dtype=torch.float64)
    out = render(gm, _camera(), background=bg)
    np.testing.assert_allclose(out.rgb.numpy(), np.broadcast_to(bg.numpy(), (H, W, 3)))
    assert float(out.alpha.abs().max()) == 0 and not bool(out.visible.any())
    empty = gm.select(torch.zeros(1, dtype=torch.bool))  # N = 0
    np.testing.assert_allclose(
        render(empty, _camera(), background=bg).rgb.numpy()[3, 5], bg.numpy()
    )


def test_long_tile_lists_are_split_into_chunks(monkeypatch):
    # many overlapping Gaussians: more intersections than one chunk holds
    import sim.splat._raster as raster

    gm = _random_scene(5, n=60).detached()
    whole = render(gm, _camera(), backend="torch")
    monkeypatch.setattr(raster, "_CHUNK_ELEMENTS", 256 * 7)
    split = render(gm, _camera(), backend="torch")
    np.testing.assert_allclose(split.rgb.numpy(), whole.rgb.numpy(), atol=1e-12)
    np.testing.assert_allclose(split.alpha.numpy(), whole.alpha.numpy(), atol=1e-12)


def test_sh_dc_round_trip_and_entry_checks():
    np.testing.assert_allclose(rgb_to_sh_dc(torch.tensor(0.5)).item(), 0.0)
    with pytest.raises(ValueError, match=r"world_to_camera must be \(4, 4\), got \(3, 4\)"):
        Camera(fx=1, fy=1, cx=0, cy=0, width=4, height=4, world_to_camera=torch.eye(3, 4))
    with pytest.raises(ValueError, match="mode must be one of"):
        render(_single([0, 0, 2.0], 0.1, 0.5, [1, 1, 1]), _camera(), mode="mip")
    with pytest.raises(ValueError, match=r"background must have shape \(3,\)"):
        render(_single([0, 0, 2.0], 0.1, 0.5, [1, 1, 1]), _camera(), background=torch.ones(4))


@pytest.mark.parametrize("backend", ["torch", "cpu"])
def test_blending_stops_before_transmittance_falls_below_1e_4(backend):
    # five α = 0.95 Gaussians on the axis: T = 0.05, 2.5e-3, 1.25e-4, then 6.25e-6 < 1e-4,
    # so the 4th and 5th are never blended (graphdeco's early stop)
    f64 = torch.float64
    colours = torch.eye(3, dtype=f64).repeat(2, 1)[:5]  # red, green, blue, red, green
    gm = GaussianMap.from_points(
        torch.tensor([[0.0, 0.0, 1.0 + 0.1 * i] for i in range(5)], dtype=f64),
        colours,
        scales=0.05,
        opacity=0.95,
    )
    out = render(gm, _camera(), backend=backend)
    centre = out.rgb[17, 19].numpy()
    np.testing.assert_allclose(centre, [0.95, 0.0475, 0.002375], rtol=1e-12)
    np.testing.assert_allclose(float(out.alpha[17, 19]), 1 - 1.25e-4, rtol=1e-12)
    ref_rgb, ref_depth, ref_alpha = render_reference(gm, _camera())
    np.testing.assert_allclose(out.rgb.numpy(), ref_rgb.detach().numpy(), atol=1e-12)
    np.testing.assert_allclose(out.depth.numpy(), ref_depth.detach().numpy(), atol=1e-12)
    np.testing.assert_allclose(out.alpha.numpy(), ref_alpha.detach().numpy(), atol=1e-12)
