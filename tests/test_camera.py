"""Tests of sim.camera: the ROV camera's MuJoCo frames, their geometry and the water model.

References are independent of the renderer: the facility's closed-form ray
casts (sim.world.primitives) for depth and pose, the image-formation formula
written out here for the water.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.camera import CameraConfig, Intrinsics, RovCamera, apply_water, ray_range
from sim.world import build_facility, preset

W, H = 80, 60


@pytest.fixture(scope="module")
def facility():
    return build_facility(preset("small"), 0)


def _yaw(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


@pytest.fixture(scope="module")
def frames(facility):
    """Clear-water and default-water frames at two poses (start, and turned 30° in the first leg)."""
    poses = [(facility.route.start_position, _yaw(facility.route.start_yaw)),
             (facility.route.point_at(3.0)[0] + [0, 0.3, 0.1], _yaw(0.5))]
    out = {}
    for turbidity in (0.0, 1.0):
        with RovCamera(facility, CameraConfig(width=W, height=H, turbidity=turbidity)) as cam:
            out[turbidity] = [cam.render(p, q, 1_000 * i) for i, (p, q) in enumerate(poses)]
    return out


def _pixel_rays(frame, us, vs):
    k = frame.intrinsics
    d_cam = np.stack([(us - k.cx) / k.fx, (vs - k.cy) / k.fy, np.ones_like(us, float)], axis=1)
    r, t = frame.T_world_cam[:3, :3], frame.T_world_cam[:3, 3]
    d = d_cam @ r.T
    return np.repeat(t[None], len(us), 0), d / np.linalg.norm(d, axis=1, keepdims=True), d_cam


def test_depth_buffer_matches_closed_form_ray_casts(facility, frames):
    rng = np.random.default_rng(0)
    for frame in frames[1.0]:
        us, vs = rng.integers(0, W, 200), rng.integers(0, H, 200)
        o, d, d_cam = _pixel_rays(frame, us.astype(float), vs.astype(float))
        hit = facility.raycast(o, d, max_dist=20.0)  # range along the ray, inf if none
        z_ref = hit / np.linalg.norm(d_cam, axis=1)  # → depth along the optical axis
        got = frame.depth[vs, us]
        seen = np.isfinite(z_ref)
        assert seen.mean() > 0.9
        # pixels on a silhouette edge may see either side: all but a few agree to 1 cm
        close = np.abs(got[seen] - z_ref[seen]) < 0.01 + 0.002 * z_ref[seen]
        assert close.mean() > 0.95, np.abs(got[seen] - z_ref[seen]).max()


def test_camera_looks_along_the_body_x_axis_from_the_hull_front(facility, frames):
    frame = frames[0.0][1]
    yaw = 0.5
    fwd = frame.T_world_cam[:3, 2]
    np.testing.assert_allclose(fwd, [math.cos(yaw), math.sin(yaw), 0.0], atol=1e-9)
    np.testing.assert_allclose(frame.T_world_cam[:3, 1], [0, 0, -1], atol=1e-9)  # image down = world down
    np.testing.assert_allclose(np.linalg.det(frame.T_world_cam[:3, :3]), 1.0, atol=1e-12)
    hx = 0.457 / 2
    body = facility.route.point_at(3.0)[0] + [0, 0.3, 0.1]
    np.testing.assert_allclose(frame.T_world_cam[:3, 3], body + hx * fwd, atol=1e-9)


def test_intrinsics_give_the_configured_field_of_view():
    cfg = CameraConfig(width=W, height=H)
    k = Intrinsics.from_config(cfg)
    assert 2 * math.degrees(math.atan((W / 2) / k.fx)) == pytest.approx(80.0, abs=1e-9)
    assert k.fx == k.fy


def test_water_follows_the_image_formation_formula(frames):
    cfg = CameraConfig(width=W, height=H)
    beta = np.array(cfg.attenuation)
    b_inf = np.array(cfg.veiling_light)
    for clear, murky in zip(frames[0.0], frames[1.0], strict=True):
        np.testing.assert_array_equal(clear.depth, murky.depth)
        d = ray_range(clear.depth.astype(np.float64), clear.intrinsics)
        t = np.where(clear.depth[..., None] > 0, np.exp(-beta * d[..., None]), 0.0)
        expected = clear.rgb / 255.0 * t + b_inf * (1 - t)
        assert np.abs(murky.rgb / 255.0 - expected).max() <= 1.0 / 255 + 1e-9


def test_red_fades_first_with_range():
    cfg = CameraConfig()
    grey = np.full((1, 3, 3), 200, np.uint8)
    rng_m = np.array([[1.0, 5.0, 10.0]])
    out = apply_water(grey, rng_m, cfg.model_copy(update={"veiling_light": (0.0, 0.0, 0.0)}))
    # transmission per channel: red < blue < green at every range, falling with range
    assert np.all(out[0, :, 0] < out[0, :, 2]) and np.all(out[0, :, 2] <= out[0, :, 1])
    assert np.all(np.diff(out[0, :, 0].astype(int)) < 0)
    # more turbidity: every pixel closer to the veiling light
    b = 255 * np.array(cfg.veiling_light)
    base = apply_water(grey, rng_m, cfg).astype(int)
    murkier = apply_water(grey, rng_m, cfg.model_copy(update={"turbidity": 2.0})).astype(int)
    assert np.all(np.abs(murkier - b) <= np.abs(base - b))
    assert np.abs(murkier - b).sum() < np.abs(base - b).sum()


def test_nothing_in_range_is_veiling_light_with_no_depth(facility):
    cfg = CameraConfig(width=W, height=H, max_range=0.5)
    with RovCamera(facility, cfg) as cam:
        f = cam.render(facility.route.start_position, _yaw(facility.route.start_yaw), 7)
    far = f.depth == 0
    assert far.mean() > 0.5 and f.time_ns == 7
    np.testing.assert_array_equal(f.rgb[far], np.rint(255 * np.array(cfg.veiling_light)).astype(np.uint8)[None].repeat(far.sum(), 0))


def test_textured_surfaces_give_image_gradients(frames):
    """Photometric tracking needs texture: many distinct colours, strong gradients."""
    rgb = frames[0.0][1].rgb.astype(float).mean(axis=2)
    grad = np.abs(np.diff(rgb, axis=1))
    assert len(np.unique(frames[0.0][1].rgb.reshape(-1, 3), axis=0)) > 500
    assert (grad > 8).mean() > 0.05


def test_screen_frame_one_pass_matches_the_two_pass_frame(facility, frames):
    """render(depth=False): one GL pass, colour and z-buffer read together; the water uses that
    z-buffer. Against the two-pass frames (whose depth the ray-cast test above checks): the same
    colour in clear water; in water within a few levels but on silhouette edges; no depth."""
    poses = [(facility.route.start_position, _yaw(facility.route.start_yaw)),
             (facility.route.point_at(3.0)[0] + [0, 0.3, 0.1], _yaw(0.5))]
    for turbidity in (0.0, 1.0):
        with RovCamera(facility, CameraConfig(width=W, height=H, turbidity=turbidity)) as cam:
            for i, (p, q) in enumerate(poses):
                screen = cam.render(p, q, 1_000 * i, depth=False)
                ref = frames[turbidity][i]
                assert screen.depth is None and screen.time_ns == ref.time_ns
                np.testing.assert_array_equal(screen.T_world_cam, ref.T_world_cam)
                diff = np.abs(screen.rgb.astype(int) - ref.rgb.astype(int)).max(axis=2)
                if turbidity == 0.0:  # clear water: no depth used, the same pixels
                    assert diff.max() == 0
                else:
                    # the colour pass's (multisampled) z-buffer: ~0.2 % off the depth pass in the
                    # open, either side on silhouette edges (measured: 98 % within 2/255, max 39/255)
                    assert (diff <= 2).mean() >= 0.975, (diff <= 2).mean()
                    assert (diff <= 8).mean() >= 0.995, (diff <= 8).mean()
                    assert np.median(diff) == 0
