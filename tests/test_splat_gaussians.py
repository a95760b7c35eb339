"""Tests of sim.splat._gaussians and _sh: covariances, SH basis and colours (III-C)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from scipy.special import sph_harm_y

from sim.splat import GaussianMap, covariance_3d, eval_sh_basis, quat_to_rotmat, sh_to_colour

torch.set_num_threads(1)


def test_rotation_matches_scipy():
    q_wxyz = torch.randn(50, 4, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    expected = Rotation.from_quat(q_wxyz[:, [1, 2, 3, 0]].numpy()).as_matrix()
    np.testing.assert_allclose(quat_to_rotmat(q_wxyz).numpy(), expected, atol=1e-12)


def test_covariance_of_a_quarter_turn_swaps_axes():
    # 90° about z maps the x axis onto y: Σ = diag(sy², sx², sz²)
    q = torch.tensor(
        [[math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]], dtype=torch.float64
    )
    s = torch.tensor([[0.1, 0.2, 0.3]], dtype=torch.float64)
    cov = covariance_3d(q, torch.log(s))[0]
    np.testing.assert_allclose(cov.numpy(), np.diag([0.04, 0.01, 0.09]), atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    q=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1),
    s=st.lists(st.floats(-4, 1), min_size=3, max_size=3),
)
def test_covariance_eigenvalues_are_squared_scales(q, s):
    cov = covariance_3d(
        torch.tensor([q], dtype=torch.float64), torch.tensor([s], dtype=torch.float64)
    )[0]
    np.testing.assert_allclose(cov.numpy(), cov.numpy().T, atol=1e-15)
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvalsh(cov.numpy())),
        np.sort(np.exp(2 * np.array(s))),
        rtol=1e-9,
        atol=1e-15,
    )


def test_map_rejects_wrong_shapes_naming_them():
    n = 3
    good = dict(
        means=torch.zeros(n, 3),
        quats=torch.zeros(n, 4),
        log_scales=torch.zeros(n, 3),
        opacity_logits=torch.zeros(n),
        sh=torch.zeros(n, 16, 3),
    )
    GaussianMap(**good)
    with pytest.raises(ValueError, match=r"sh must have shape \(3, 16, 3\).*got \(3, 9, 3\)"):
        GaussianMap(**{**good, "sh": torch.zeros(n, 9, 3)})
    with pytest.raises(ValueError, match="opacity_logits"):
        GaussianMap(**{**good, "opacity_logits": torch.zeros(n, 1)})


def _sphere_quadrature(n: int = 24):
    """Gauss–Legendre in cos θ × uniform φ: exact for polynomials of low degree."""
    x, w = np.polynomial.legendre.leggauss(n)
    phi = np.arange(2 * n) * np.pi / n
    theta = np.arccos(x)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    weights = np.repeat(w[:, None], 2 * n, axis=1) * (np.pi / n)
    dirs = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    return dirs.reshape(-1, 3), th.ravel(), ph.ravel(), weights.ravel()


def test_sh_basis_is_orthonormal_and_spans_each_degree():
    dirs, th, ph, w = _sphere_quadrature()
    basis = eval_sh_basis(torch.tensor(dirs), degree=3).numpy()  # (P, 16)
    gram = basis.T @ (basis * w[:, None])
    np.testing.assert_allclose(gram, np.eye(16), atol=1e-10)
    # each degree-l block lies in the span of scipy's Y_l^m (projection keeps the norm)
    for ell in range(4):
        ours = basis[:, ell * ell : (ell + 1) ** 2]
        theirs = np.stack([sph_harm_y(ell, m, th, ph) for m in range(-ell, ell + 1)], -1)
        proj = ours.T @ (theirs.conj() * w[:, None])  # (2l+1, 2l+1), unitary iff same space
        np.testing.assert_allclose(proj @ proj.conj().T, np.eye(2 * ell + 1), atol=1e-10)


def test_colour_is_sh_plus_half_clamped_at_zero():
    sh = torch.zeros(2, 16, 3, dtype=torch.float64)
    sh[0, 0] = torch.tensor([1.0, -1.0, 0.0]) / 0.28209479177387814
    sh[1, 2, 0] = 1.0  # Y_1^0 = C1·z on red
    dirs = torch.tensor([[0.3, 0.1, 0.9], [0.0, 0.0, 2.0]], dtype=torch.float64)
    rgb = sh_to_colour(sh, dirs).numpy()
    np.testing.assert_allclose(rgb[0], [1.5, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(rgb[1], [0.5 + 0.4886025119029199, 0.5, 0.5], atol=1e-12)


def test_from_points_colours_are_view_independent():
    g = torch.Generator().manual_seed(2)
    cols = torch.rand(10, 3, generator=g, dtype=torch.float64)
    gm = GaussianMap.from_points(torch.randn(10, 3, dtype=torch.float64), cols, opacity=0.5)
    for d in (
        torch.randn(10, 3, generator=g, dtype=torch.float64),
        torch.ones(10, 3, dtype=torch.float64),
    ):
        np.testing.assert_allclose(sh_to_colour(gm.sh, d).numpy(), cols.numpy(), atol=1e-12)
    np.testing.assert_allclose(gm.opacities.numpy(), 0.5)
