"""Tests of sim.splat.wireframe: the ROV's golden-yellow box on the exocentric frame."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from sim.splat import (
    GOLDEN_YELLOW,
    Camera,
    GaussianMap,
    draw_box_wireframe,
    render_exocentric_frame,
)
from sim.splat.wireframe import BOX_EDGES

torch.set_num_threads(1)
W, H = 64, 48


def _camera() -> Camera:
    # f = 40 px, principal point at pixel (32, 24), identity pose
    return Camera(
        fx=40.0, fy=40.0, cx=32.0, cy=24.0, width=W, height=H, world_to_camera=torch.eye(4)
    )


def _box(centre, half) -> np.ndarray:
    return np.array(
        [np.asarray(centre) + np.array(s) * half for s in itertools.product((-1, 1), repeat=3)]
    )


def test_box_has_twelve_edges_along_the_axes():
    corners = _box((0, 0, 0), np.array([1.0, 2.0, 3.0]))
    assert len(BOX_EDGES) == 12
    lengths = sorted(np.linalg.norm(corners[i] - corners[j]) for i, j in BOX_EDGES)
    np.testing.assert_allclose(lengths, [2.0] * 4 + [4.0] * 4 + [6.0] * 4)


def test_corners_and_edges_are_drawn_where_they_project():
    # box face at z = 2 with corners (±0.5, ±0.25): pixels 32 ± 10, 24 ± 5
    corners = _box((0.0, 0.0, 2.5), np.array([0.5, 0.25, 0.5]))
    image = np.full((H, W, 3), 0.2, dtype=np.float32)
    out = draw_box_wireframe(image, corners, _camera())
    assert np.all(image == np.float32(0.2))  # input untouched
    yellow = np.all(np.isclose(out, GOLDEN_YELLOW), axis=-1)
    for u, v in [(22, 19), (42, 19), (22, 29), (42, 29), (32, 19), (22, 24)]:
        assert yellow[v, u], (u, v)
    assert not yellow[24, 32]  # the middle of the face stays clear
    # the far face (z = 3) projects inside the near one: u = 32 ± 6.67
    assert yellow[24, 25] and not yellow[24, 27]


def test_box_behind_the_camera_draws_nothing_and_one_across_the_near_plane_is_clipped():
    image = np.zeros((H, W, 3))
    behind = draw_box_wireframe(image, _box((0, 0, -2.0), np.full(3, 0.5)), _camera())
    assert not behind.any()
    across = draw_box_wireframe(image, _box((0, 0, 0.2), np.full(3, 0.3)), _camera())
    assert np.isfinite(across).all() and np.all(np.isclose(across, GOLDEN_YELLOW), axis=-1).any()
    with pytest.raises(ValueError, match=r"box_corners_world must be \(8, 3\), got \(4, 3\)"):
        draw_box_wireframe(image, np.zeros((4, 3)), _camera())


def test_exocentric_frame_is_the_render_with_the_box():
    gm = GaussianMap.from_points(
        torch.tensor([[0.0, 0.0, 4.0]]), torch.tensor([[0.0, 0.0, 1.0]]), scales=0.3, opacity=0.9
    )
    frame = render_exocentric_frame(
        gm, _camera(), _box((0.0, 0.0, 2.5), np.array([0.5, 0.25, 0.5]))
    )
    assert frame.dtype == np.uint8 and frame.shape == (H, W, 3)
    np.testing.assert_array_equal(frame[19, 22], [255, 214, 0])
    assert frame[24, 32, 2] > 200 and frame[24, 32, 0] == 0  # the blue Gaussian shows through
