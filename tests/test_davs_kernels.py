"""Tests of sim.davs.kernels: the compiled J_occ / J_ent pair loops decide as the NumPy path does.

The references are the NumPy (BLAS) path of :mod:`sim.davs.costs`, run with
the kernels switched off, and the literal per-candidate loops of
:mod:`sim.davs.reference`; outputs must be equal to the bit, on random
clouds and on clouds built to sit exactly on the tests' thresholds (where
the kernels must hand their blocks back to NumPy).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.davs import (
    candidate_offsets,
    depth_histogram,
    entropy_reward,
    kernels,
    occlusion_cost,
)
from sim.davs.reference import entropy_reward_loop, occlusion_cost_loop

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")

CONE = {"half_angle_deg": 60.0, "n_bins": 8, "depth_max": 3.4}
OFFSETS = candidate_offsets(64, 1.7, (0.8, 1.0, 1.2))


def _numpy_path(fn, *args, **kw):
    """``fn`` with the compiled kernels switched off (the NumPy / BLAS path)."""
    saved = kernels.AVAILABLE
    kernels.AVAILABLE = False
    try:
        return fn(*args, **kw)
    finally:
        kernels.AVAILABLE = saved


def _assert_same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    assert a.tobytes() == b.tobytes()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_points=st.integers(0, 900), spread=st.floats(0.5, 5.0))
def test_compiled_terms_equal_the_numpy_path_to_the_bit(seed, n_points, spread):
    rng = np.random.default_rng(seed)
    p_rov = rng.normal(0.0, 3.0, 3)
    points = p_rov + rng.uniform(-spread, spread, (n_points, 3))
    cand = p_rov + OFFSETS
    occ = occlusion_cost(cand, p_rov, points, cylinder_radius=0.3)
    _assert_same_bits(occ, _numpy_path(occlusion_cost, cand, p_rov, points, cylinder_radius=0.3))
    hist = depth_histogram(cand, p_rov, points, **CONE)
    ref = _numpy_path(depth_histogram, cand, p_rov, points, **CONE)
    _assert_same_bits(hist, ref)
    assert hist.strides == ref.strides            # same layout: J_ent sums in the same order
    _assert_same_bits(entropy_reward(cand, p_rov, points, **CONE),
                      _numpy_path(entropy_reward, cand, p_rov, points, **CONE))


def test_compiled_terms_equal_the_literal_loops():
    rng = np.random.default_rng(7)
    p_rov = np.array([1.0, -2.0, 0.5])
    points = p_rov + rng.uniform(-3.4, 3.4, (2000, 3))
    cand = p_rov + OFFSETS
    np.testing.assert_array_equal(occlusion_cost(cand, p_rov, points, cylinder_radius=0.3),
                                  occlusion_cost_loop(cand, p_rov, points, cylinder_radius=0.3))
    np.testing.assert_allclose(entropy_reward(cand, p_rov, points, **CONE),
                               entropy_reward_loop(cand, p_rov, points, **CONE), atol=1e-15)


def _prepared(points, cand, p_rov, r_cyl=0.3):
    """The inputs ``occlusion_cost`` and ``depth_histogram`` hand to the kernels."""
    length = np.linalg.norm(cand - p_rov, axis=1)
    d = (p_rov - cand) / length[:, None]
    q = points - p_rov
    q2 = np.einsum("ij,ij->i", q, q)
    cos2 = math.cos(math.radians(CONE["half_angle_deg"])) ** 2
    cone_rhs = cos2 * np.vstack([2.0 * length * d.T, length**2, np.ones(len(cand))])
    edges = np.arange(1, CONE["n_bins"]) * (CONE["depth_max"] / CONE["n_bins"])
    return d, length, q, q2, q2 - r_cyl**2, cone_rhs, edges


def test_points_on_the_thresholds_hand_their_block_back_to_numpy():
    """Points exactly on the cylinder's wall, the segment's ends, the bin edges and the far plane."""
    p_rov = np.zeros(3)
    cand = np.array([[-1.7, 0.0, 0.0], [0.0, -1.7, 0.0]])
    rng = np.random.default_rng(3)
    free = rng.uniform(-3.0, 3.0, (600, 3))                # blocks 0–1 (and 2's start): generic
    edges = np.arange(1, 8) * (3.4 / 8)
    on = np.vstack([
        [[0.0, 0.3, 0.0], [-1.7, 0.0, 0.0], [0.0, 0.0, 0.0]],       # r = r_cyl, t = 0, t = L
        np.column_stack([edges - 1.7, np.zeros(7), np.zeros(7)]),   # t on every bin edge
        [[3.4 - 1.7, 0.0, 0.0]],                                   # t = depth_max
    ])
    points = np.vstack([free, on])                          # the thresholds all fall in block 2
    d, length, q, q2, q2r, cone_rhs, edges = _prepared(points, cand, p_rov)
    _, undecided = kernels.cylinder_counts_blocks(d, -length, q, q2r, block=255)
    assert undecided.tolist() == [False, False, True]
    _, undecided = kernels.cone_histogram_blocks(d, length, cone_rhs, q, q2, 3.4 / 8, 8, 3.4, block=255)
    assert undecided.tolist() == [False, False, True]
    # and the costs still equal the NumPy path's (the block recounted there) and the loops'
    occ = occlusion_cost(cand, p_rov, points, cylinder_radius=0.3)
    _assert_same_bits(occ, _numpy_path(occlusion_cost, cand, p_rov, points, cylinder_radius=0.3))
    np.testing.assert_array_equal(occ, occlusion_cost_loop(cand, p_rov, points, cylinder_radius=0.3))
    _assert_same_bits(depth_histogram(cand, p_rov, points, **CONE),
                      _numpy_path(depth_histogram, cand, p_rov, points, **CONE))


def test_generic_clouds_are_decided_in_the_kernel():
    """Random points are never within ~1e-14 m of a threshold: no block goes back to NumPy."""
    rng = np.random.default_rng(11)
    p_rov = np.array([0.3, 0.1, -0.2])
    points = p_rov + rng.uniform(-3.4, 3.4, (1500, 3))
    d, length, q, q2, q2r, cone_rhs, edges = _prepared(points, p_rov + OFFSETS, p_rov)
    counts, undecided = kernels.cylinder_counts_blocks(d, -length, q, q2r, block=255)
    assert not undecided.any() and counts.sum() > 0
    hist, undecided = kernels.cone_histogram_blocks(d, length, cone_rhs, q, q2, 3.4 / 8, 8, 3.4, block=255)
    assert not undecided.any() and hist.sum() > 0


def test_candidate_costs_equal_the_separate_terms_to_the_bit():
    """candidate_costs shares the sight lines between the terms; the numbers stay those of each term."""
    from sim.davs import DavsConfig, candidate_costs, distance_cost

    rng = np.random.default_rng(5)
    cfg = DavsConfig()
    p_rov = np.array([2.0, 1.0, -1.0])
    points = p_rov + rng.uniform(-3.0, 3.0, (700, 3))
    cand = p_rov + OFFSETS
    got = candidate_costs(cand, p_rov, points, None, cfg)
    from sim.davs import occlusion_expected_count

    expected = occlusion_expected_count(points, cfg)
    _assert_same_bits(got.occlusion, occlusion_cost(cand, p_rov, points, cylinder_radius=cfg.cylinder_radius,
                                                    expected_count=expected))
    share = candidate_costs(cand, p_rov, points, None, cfg.model_copy(update={"occlusion_normalisation": "share"}))
    _assert_same_bits(share.occlusion, occlusion_cost(cand, p_rov, points, cylinder_radius=cfg.cylinder_radius))
    _assert_same_bits(got.entropy, entropy_reward(cand, p_rov, points, half_angle_deg=cfg.cone_half_angle_deg,
                                                  n_bins=cfg.depth_bins, depth_max=cfg.depth_max))
    _assert_same_bits(got.distance, distance_cost(cand, p_rov, radius=cfg.radius))
