"""Tests of sim.splat.mapping: insertion from depth, map optimisation, pruning, keyframes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sim.splat import (
    Camera,
    GaussianMap,
    Keyframe,
    KeyframeConfig,
    MappingConfig,
    backproject,
    covisibility,
    insert_from_depth,
    is_keyframe,
    median_depth,
    optimise_map,
    prune,
    render,
)
from sim.splat.mapping import mapping_loss

torch.set_num_threads(1)
W, H = 32, 24


def _camera(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, 1.0)) -> Camera:
    return Camera.look_at(eye, target, up=(0.0, -1.0, 0.0), width=W, height=H, hfov_deg=70.0)


def test_backprojection_lands_on_a_known_plane():
    # camera at (1, 2, 0) looking along world +x at the plane x = 4: depth is 3 everywhere
    cam = _camera(eye=(1.0, 2.0, 0.0), target=(5.0, 2.0, 0.0))
    depth = torch.full((H, W), 3.0)
    pixels = torch.tensor([[0, 0], [W - 1, H - 1], [7, 13]])
    pts = backproject(depth, cam, pixels)
    np.testing.assert_allclose(pts[:, 0].numpy(), 4.0, atol=1e-5)
    # and they project back onto their pixels
    view = cam.world_to_camera
    p_cam = pts @ view[:3, :3].T + view[:3, 3]
    uv = torch.stack(
        [cam.fx * p_cam[:, 0] / p_cam[:, 2] + cam.cx, cam.fy * p_cam[:, 1] / p_cam[:, 2] + cam.cy],
        -1,
    )
    np.testing.assert_allclose(uv.numpy(), pixels.numpy(), atol=1e-4)


def test_insertion_samples_valid_pixels_with_their_colours():
    cam = _camera()
    g = torch.Generator().manual_seed(0)
    image = torch.rand(H, W, 3, generator=g)
    depth = torch.full((H, W), 2.0)
    depth[:, : W // 2] = 0.0  # unknown on the left half
    cfg = MappingConfig(downsample=8)
    before = GaussianMap.from_points(torch.zeros(1, 3), torch.zeros(1, 3))
    gm = insert_from_depth(before, image, depth, cam, rng=np.random.default_rng(3), config=cfg)
    again = insert_from_depth(before, image, depth, cam, rng=np.random.default_rng(3), config=cfg)
    assert len(before) == 1
    assert len(gm) == 1 + math.ceil(H * (W // 2) / 8)
    np.testing.assert_array_equal(gm.means.numpy(), again.means.numpy())
    new = gm.select(torch.arange(len(gm)) > 0)
    np.testing.assert_allclose(new.opacities.numpy(), 0.5, rtol=1e-6)
    np.testing.assert_allclose(
        new.means[:, 2].numpy(), 2.0, atol=1e-5
    )  # camera at origin, z forward
    u = torch.round(new.means[:, 0] / 2.0 * cam.fx + cam.cx).long()
    v = torch.round(new.means[:, 1] / 2.0 * cam.fy + cam.cy).long()
    assert bool((u >= W // 2).all())
    from sim.splat import sh_to_colour

    np.testing.assert_allclose(
        sh_to_colour(new.sh, new.means).numpy(), image[v, u].numpy(), atol=1e-5
    )
    # neighbours sit ~√8 pixels apart: scales of that order
    spacing = 2.0 / cam.fx * math.sqrt(8)
    assert 0.3 * spacing < float(new.scales.median()) < 3 * spacing


def _scene() -> GaussianMap:
    g = torch.Generator().manual_seed(4)
    n = 150
    xy = (torch.rand(n, 2, generator=g) - 0.5) * torch.tensor([2.6, 2.0])
    pts = torch.cat([xy, 2.0 + 0.2 * torch.rand(n, 1, generator=g)], 1)
    return GaussianMap.from_points(pts, torch.rand(n, 3, generator=g), scales=0.08, opacity=0.95)


def test_optimisation_reduces_the_photometric_error():
    truth, cam = _scene(), _camera()
    out = render(truth, cam)
    depth = (out.depth / out.alpha.clamp_min(1e-6)).detach()
    kf = Keyframe(out.rgb.detach(), cam, depth)
    gm = insert_from_depth(
        None, kf.image, depth, cam, rng=np.random.default_rng(0), config=MappingConfig(downsample=4)
    )
    # 3DGS's rates are tuned for thousands of steps; faster ones show the descent in 20
    cfg = MappingConfig(iterations=20, lr_sh_dc=0.05, lr_means=1e-3, lr_log_scales=0.01)
    before = float(mapping_loss(gm, kf, depth_weight=cfg.depth_weight))
    optimised = optimise_map(gm, [kf], scene_extent=2.0, config=cfg)
    after = float(mapping_loss(optimised, kf, depth_weight=cfg.depth_weight))
    assert after < 0.75 * before, (before, after)
    assert not gm.means.requires_grad and not optimised.means.requires_grad
    with pytest.raises(ValueError, match="at least one keyframe"):
        optimise_map(gm, [], scene_extent=2.0)


def test_pruning_removes_faint_huge_and_screen_filling_gaussians():
    pts = torch.tensor(
        [[0.0, 0.0, 2.0], [0.2, 0.0, 2.0], [0.0, 0.2, 2.0], [0.0, -0.2, 2.0], [0.3, 0.3, 2.0]]
    )
    gm = GaussianMap.from_points(
        pts,
        torch.full((5, 3), 0.5),
        scales=torch.tensor([0.01, 0.01, 0.3, 0.01, 0.12]),
        opacity=0.9,
    )
    logits = gm.opacity_logits.clone()
    logits[1] = torch.logit(torch.tensor(0.5))  # faint
    gm = GaussianMap(**{**gm.parameters(), "opacity_logits": logits})
    cam = _camera()
    # extent 2 m: scale 0.3 > 0.1·2 (huge, index 2); σ = 0.12 m at 2 m is ~1.4 px, radius 5 < 20
    kept = prune(gm, [cam], scene_extent=2.0, config=MappingConfig(prune_radius_px=20.0))
    np.testing.assert_allclose(kept.means.numpy(), pts[[0, 3, 4]].numpy())
    # index 4's radius (5 px) exceeds 4 px; the small ones have radius 3
    kept = prune(gm, [cam], scene_extent=2.0, config=MappingConfig(prune_radius_px=4.0))
    np.testing.assert_allclose(kept.means.numpy(), pts[[0, 3]].numpy())


def test_keyframe_thresholds():
    cfg = KeyframeConfig()
    last = _camera()
    near = _camera(eye=(0.07, 0.0, 0.0), target=(0.07, 0.0, 1.0))  # 7 cm
    far = _camera(eye=(0.09, 0.0, 0.0), target=(0.09, 0.0, 1.0))  # 9 cm
    turned = _camera(target=(1.0, 0.0, 1.0))  # 45° yaw
    # median depth 1 m: far if > 8 cm, or > 5 cm with overlap < 0.9
    assert not is_keyframe(near, last, overlap=0.95, median_depth=1.0, config=cfg)
    assert is_keyframe(near, last, overlap=0.85, median_depth=1.0, config=cfg)
    assert is_keyframe(far, last, overlap=0.95, median_depth=1.0, config=cfg)
    assert not is_keyframe(far, last, overlap=0.95, median_depth=2.0, config=cfg)
    assert is_keyframe(turned, last, overlap=0.95, median_depth=1.0, config=cfg)


def test_covisibility_and_median_depth():
    gm, cam = _scene(), _camera()
    assert covisibility(gm, cam, cam) == 1.0
    away = _camera(target=(0.0, 0.0, -1.0))
    assert covisibility(gm, cam, away) == 0.0
    out = render(gm, cam)
    assert 2.0 <= median_depth(out.depth, out.alpha) <= 2.2


def test_first_map_survives_the_default_schedule():
    """A first keyframe from a MuJoCo camera frame keeps ≥ 80 % of its Gaussians.

    The default schedule (MonoGS: the first frame's 0.005 opacity prune, no
    screen-radius prune, the 0.7 prune only on later windows); the first-frame
    iteration count is cut from 1050 to 200 to keep the test fast
    (benchmarks/bench_slam.py runs the full default).
    """
    from sim.camera import CameraConfig, RovCamera
    from sim.splat import SplatConfig, start_slam
    from sim.splat.survey import frame_tensors
    from sim.world import build_facility, preset

    fac = build_facility(preset("small"), 0)
    with RovCamera(fac, CameraConfig(width=48, height=36)) as cam:
        frame = cam.render(fac.route.point_at(2.0)[0], [0.0, 0.0, 0.0, 1.0], 0)
    image, depth = frame_tensors(frame)
    cfg = SplatConfig()
    cfg = cfg.model_copy(update={"mapping": cfg.mapping.model_copy(update={"first_frame_iterations": 200})})
    state = start_slam(image, depth, frame.splat_camera(), rng=np.random.default_rng(0),
                       scene_extent=1.0, config=cfg)
    inserted = math.ceil(int((depth > 0).sum()) / cfg.mapping.downsample)
    survivors = int((state.inserted_by == 0).sum())
    assert survivors >= 0.8 * inserted
    assert survivors <= 3 * inserted  # densification did not run away
    # the survivors sit on the facility's surfaces (closed-form distance, not our renderer)
    assert np.median(np.abs(fac.distance(state.gmap.means.numpy()))) < 0.1


def test_opacity_prune_spares_just_inserted_gaussians():
    cam = _camera()
    n = 40
    g = torch.Generator().manual_seed(2)
    pts = torch.cat([(torch.rand(n, 2, generator=g) - 0.5) * 1.5, torch.full((n, 1), 2.0)], 1)
    gm = GaussianMap.from_points(pts, torch.rand(n, 3, generator=g), scales=0.05, opacity=0.3)
    kf = Keyframe(torch.zeros(H, W, 3), cam, None)
    from sim.splat.mapping import optimise_window

    cfg = MappingConfig(prune_warmup=1, prune_every=1, iterations=3, lr_opacity=0.0)
    protected = np.arange(n) < 10
    out = optimise_window(gm, [kf], scene_extent=2.0, protected=protected, config=cfg)
    # α = 0.3 < 0.7: all unprotected go, the 10 protected stay
    np.testing.assert_array_equal(np.sort(out.origin), np.arange(10))
