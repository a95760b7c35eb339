"""Tests of sim.world.kernels: the compiled haptic query equals the brute-force NumPy one.

The reference is the NumPy evaluation of every solid for every point
(:func:`sim.world.primitives.signed_distance_facing` over all primitives, no
culling at all), so the kernel's broad phase and per-face cone culling must
not change a single bit of ``min(d, reach)``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sim.haptics import HapticConfig, HapticDisplay
from sim.world import box, build_facility, cylinder, kernels, preset
from sim.world.primitives import PrimitiveArrays, ray_hits, signed_distance_facing


def _brute_force(points, normals, cos_lim, reach, arr):
    d = signed_distance_facing(points, normals, cos_lim, arr, np.arange(len(arr)))
    return np.minimum(d.min(axis=1), reach)


def _random_solids(rng, n):
    prims = []
    for _ in range(n):
        c = rng.uniform(-1.5, 1.5, 3)
        kind = rng.integers(0, 4)
        if kind == 0:
            prims.append(box(c, rng.uniform(0.02, 1.0, 3)))
        elif kind == 1:
            prims.append(cylinder(c, rng.uniform(0.02, 0.6), rng.uniform(0.05, 1.5),
                                  rng.choice(["x", "y", "z"])))
        else:  # rotated box or cylinder: no cone test, distance only
            rot = Rotation.from_quat(rng.normal(size=4)).as_matrix()
            p = box(c, rng.uniform(0.02, 1.0, 3), rotation=rot)
            if kind == 3:
                p = type(p)("cylinder", p.center, rot, np.array([p.size[0], p.size[0], p.size[2]]))
            prims.append(p)
    return PrimitiveArrays.from_primitives(tuple(prims))


def _hull_points(rng):
    """Sample points of a hull at a random pose: runs of points sharing a face normal."""
    display_pts = []
    display_nrm = []
    half = rng.uniform(0.1, 0.5, 3)
    rot = Rotation.from_quat(rng.normal(size=4)).as_matrix()
    centre = rng.uniform(-1.0, 1.0, 3)
    for axis in range(3):
        for sign in (1.0, -1.0):
            k = int(rng.integers(1, 12))
            p = rng.uniform(-1.0, 1.0, (k, 3)) * half
            p[:, axis] = sign * half[axis]
            n = np.zeros((k, 3))
            n[:, axis] = sign
            display_pts.append(p)
            display_nrm.append(n)
    pts = centre + np.concatenate(display_pts) @ rot.T
    nrm = np.concatenate(display_nrm) @ rot.T
    return np.ascontiguousarray(pts), np.ascontiguousarray(nrm)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 1.0), st.sampled_from([0.3, 1.0, 3.0]))
def test_kernel_equals_brute_force_bit_for_bit(seed, cos_lim, reach):
    rng = np.random.default_rng(seed)
    arr = _random_solids(rng, int(rng.integers(1, 25)))
    pts, nrm = _hull_points(rng)
    ours = kernels.facing_min(pts, nrm, cos_lim, reach, 1e-6, 4.0, arr)
    ref = _brute_force(pts, nrm, cos_lim, reach, arr)
    np.testing.assert_array_equal(ours, ref)


def test_kernel_point_inside_a_solid_counts_for_every_normal():
    arr = PrimitiveArrays.from_primitives((box([0, 0, 0], [1, 1, 1]),))
    pts = np.array([[0.5, 0.2, 0.0], [0.5, 0.2, 0.0], [3.0, 0.0, 0.0]])
    nrm = np.array([[1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]])  # the last looks away, 2 m off
    d = kernels.facing_min(pts, nrm, 0.5, 3.0, 1e-6, 4.0, arr)
    np.testing.assert_array_equal(d, [-0.5, -0.5, 3.0])


def test_kernel_refuses_a_spread_query():
    arr = PrimitiveArrays.from_primitives((box([0, 0, 0], [1, 1, 1]),))
    pts = np.array([[0.0, 0, 5.0], [0.0, 0, 8.0]])
    with pytest.raises(ValueError, match="cluster"):
        kernels.facing_min(pts, np.ones_like(pts) / np.sqrt(3), 0.5, 1.0, 1e-6, 2.0, arr)


def test_haptic_query_same_bits_with_and_without_the_kernel():
    fac = build_facility(preset("small"), seed=3)
    display = HapticDisplay(fac, HapticConfig(), half_extents=[0.23, 0.29, 0.13])
    rng = np.random.default_rng(7)
    s = rng.uniform(0, fac.route.length, 300)
    poses = fac.route.point_at(s) + rng.normal(0, 0.15, (300, 3))
    rots = Rotation.from_euler("zyx", rng.normal(0, [3.0, 0.05, 0.05], (300, 3))).as_matrix()
    fast = [display.clearance(p, r) for p, r in zip(poses, rots, strict=True)]
    fac.compiled_queries = False
    slow = [display.clearance(p, r) for p, r in zip(poses, rots, strict=True)]
    np.testing.assert_array_equal(np.array(fast), np.array(slow))
    assert np.isfinite(np.array(fast)).all() and (np.array(fast) < 1.0).any()


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([0.5, 3.0, 20.0]))
def test_ray_broad_phase_gives_the_numpy_hits_bit_for_bit(seed, max_dist):
    rng = np.random.default_rng(seed)
    arr = _random_solids(rng, int(rng.integers(1, 25)))
    m = int(rng.integers(1, 40))
    origins = rng.uniform(-2.5, 2.5, (m, 3))
    dirs = rng.normal(size=(m, 3))
    dirs[rng.random((m, 3)) < 0.15] = 0.0  # rays parallel to the slabs
    dirs[np.all(dirs == 0, axis=1)] = [0.0, 0.0, 1.0]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins[: m // 4] = np.round(origins[: m // 4], 1)  # origins on slab planes too
    ours = ray_hits(origins, dirs, arr, max_dist)
    ref = ray_hits(origins, dirs, arr, max_dist, compiled=False)
    np.testing.assert_array_equal(ours, ref)
    assert np.array_equal(np.signbit(ours), np.signbit(ref))


def test_raycast_same_bits_with_and_without_the_kernel():
    fac = build_facility(preset("small"), seed=3)
    rng = np.random.default_rng(11)
    s = rng.uniform(0, fac.route.length, 50)
    origins = np.repeat(fac.route.point_at(s), 27, axis=0)
    dirs = rng.normal(size=(len(origins), 3))
    fast = fac.raycast(origins, dirs, 20.0)
    fac.compiled_queries = False
    slow = fac.raycast(origins, dirs, 20.0)
    np.testing.assert_array_equal(fast, slow)
    assert np.isfinite(fast).mean() > 0.5
