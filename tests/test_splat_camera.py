"""Tests of sim.splat._camera: OpenCV axes, ROS body poses and look-at cameras."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sim.splat import Camera

torch.set_num_threads(1)


def _project(cam: Camera, p_world) -> np.ndarray:
    v = cam.world_to_camera.double().numpy()
    x, y, z = v[:3, :3] @ np.asarray(p_world, float) + v[:3, 3]
    assert z > 0
    return np.array([cam.fx * x / z + cam.cx, cam.fy * y / z + cam.cy])


def test_ros_body_pose_looks_along_body_x_with_z_up():
    # identity orientation at (1, 2, 3): looks along world +x, world +z is image up
    cam = Camera.from_body_pose((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), width=64, height=48)
    np.testing.assert_allclose(cam.centre.numpy(), [1, 2, 3], atol=1e-6)
    np.testing.assert_allclose(_project(cam, (6, 2, 3)), [cam.cx, cam.cy], atol=1e-5)
    u, v = _project(cam, (6, 2, 4))  # above
    assert v < cam.cy and abs(u - cam.cx) < 1e-5
    u, v = _project(cam, (6, 3, 3))  # to the body's left (+y)
    assert u < cam.cx and abs(v - cam.cy) < 1e-5
    # yaw of +90° (about z): now looking along world +y
    q = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    turned = Camera.from_body_pose((0.0, 0.0, 0.0), q, width=64, height=48)
    np.testing.assert_allclose(_project(turned, (0, 5, 0)), [turned.cx, turned.cy], atol=1e-5)


def test_look_at_and_intrinsics():
    cam = Camera.look_at((0.0, 0.0, 0.0), (0.0, 4.0, 0.0), width=100, height=50, hfov_deg=90.0)
    assert cam.fx == pytest.approx(50.0) and cam.cx == pytest.approx(49.5)
    np.testing.assert_allclose(_project(cam, (0, 4, 0)), [cam.cx, cam.cy], atol=1e-5)
    # 45° to the right of the line of sight lands on the right edge (u = cx + f)
    np.testing.assert_allclose(_project(cam, (4, 4, 0))[0], cam.cx + cam.fx, atol=1e-4)
    straight_up = Camera.look_at((0.0, 0.0, 0.0), (0.0, 0.0, 3.0), width=8, height=8)
    assert torch.isfinite(straight_up.world_to_camera).all()
    with pytest.raises(ValueError, match="coincide"):
        Camera.look_at((1.0, 1.0, 1.0), (1.0, 1.0, 1.0), width=8, height=8)
