"""Compiled kernels of the facility's 90 Hz queries (numba, optional).

**Haptic query** (:meth:`sim.world.Facility.distance_facing`). The NumPy path
(:func:`sim.world.primitives.facing_distance` on a cached, culled candidate
list) makes ~70 array calls on (116 × 8) arrays per query and is bound by
their per-call overhead. :func:`facing_min` does the same work in one
compiled pass: for every solid of the facility a broad phase against the
query's bounding box (a solid whose AABB lies farther than ``reach`` cannot
change ``min(d, reach)``; a solid lies inside its AABB), then per face of
the hull (a run of points with one normal n) two more culls — out of reach,
or, for axis-aligned solids, outside every point's cone: with h the largest
n·(x − p) over the AABB and g the gap between the AABB and the face's points,
h < cos·g means n·(x − p) < cos·|x − p| for every x of the solid — then for
each remaining point the closed-form signed distance of
:mod:`sim.world.primitives` and the cone test of
:func:`~sim.world.primitives.signed_distance_facing`.

**Ray casts** (:meth:`sim.world.Facility.raycast`): :func:`ray_broad_phase`
is the slab test of :func:`sim.world.primitives.ray_hits` against every
AABB, which for an axis-aligned box is already the exact hit; the other
candidate pairs go to the NumPy narrow phase.

Every number is evaluated with the same floating-point operations, in the
same order, as the NumPy code (elementwise, no fused multiply-add: numba
compiles without fast-math; NumPy's tie rule for ``maximum``/``minimum``),
and minima are exact, so results are the same to the bit
(``tests/test_world_kernels.py`` checks them against brute-force NumPy
evaluations on random solids).

Without numba :data:`AVAILABLE` is False and the facility uses the NumPy
paths. The compiled code is cached on disk next to this file.
"""

from __future__ import annotations

import math

import numpy as np

try:  # pragma: no cover - exercised where numba is installed
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = ["AVAILABLE", "facing_min", "ray_broad_phase"]

#: Whether the compiled kernel can be used.
AVAILABLE = numba is not None


def _max0(x):
    # np.maximum(x, 0.0) (the sign of a zero result never matters below)
    return x if x >= 0.0 else 0.0


def _min0(x):
    return x if x <= 0.0 else 0.0


def _facing_min(points, normals, cos_lim, reach, margin, max_spread, solids):
    m = points.shape[0]
    best = np.full(m, np.inf)
    # runs of points that share a normal (a face of the hull): their boxes and planes
    g_start = np.empty(m + 1, np.int64)
    g_lo = np.empty((m, 3))
    g_hi = np.empty((m, 3))
    g_plane = np.empty(m)  # min over the run of n·p
    n_groups = 0
    for i in range(m):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        if (i == 0 or nx != normals[i - 1, 0] or ny != normals[i - 1, 1]
                or nz != normals[i - 1, 2]):
            g_start[n_groups] = i
            g_lo[n_groups, 0], g_lo[n_groups, 1], g_lo[n_groups, 2] = x, y, z
            g_hi[n_groups, 0], g_hi[n_groups, 1], g_hi[n_groups, 2] = x, y, z
            g_plane[n_groups] = nx * x + ny * y + nz * z
            n_groups += 1
        g = n_groups - 1
        g_lo[g, 0], g_lo[g, 1], g_lo[g, 2] = min(g_lo[g, 0], x), min(g_lo[g, 1], y), min(g_lo[g, 2], z)
        g_hi[g, 0], g_hi[g, 1], g_hi[g, 2] = max(g_hi[g, 0], x), max(g_hi[g, 1], y), max(g_hi[g, 2], z)
        g_plane[g] = min(g_plane[g], nx * x + ny * y + nz * z)
    g_start[n_groups] = m
    lo0 = lo1 = lo2 = np.inf
    hi0 = hi1 = hi2 = -np.inf
    for g in range(n_groups):
        lo0, lo1, lo2 = min(lo0, g_lo[g, 0]), min(lo1, g_lo[g, 1]), min(lo2, g_lo[g, 2])
        hi0, hi1, hi2 = max(hi0, g_hi[g, 0]), max(hi1, g_hi[g, 1]), max(hi2, g_hi[g, 2])
    if hi0 - lo0 > max_spread or hi1 - lo1 > max_spread or hi2 - lo2 > max_spread:
        raise ValueError("distance_facing takes a cluster of points (a vehicle's hull)")
    lim = (reach + margin) ** 2
    for j in range(solids.shape[0]):
        # broad phase: the gap between the points' box and the solid's AABB
        g0 = max(max(solids[j, 18] - hi0, lo0 - solids[j, 21]), 0.0)
        g1 = max(max(solids[j, 19] - hi1, lo1 - solids[j, 22]), 0.0)
        g2 = max(max(solids[j, 20] - hi2, lo2 - solids[j, 23]), 0.0)
        if g0 * g0 + g1 * g1 + g2 * g2 > lim:
            continue
        c0, c1, c2 = solids[j, 3], solids[j, 4], solids[j, 5]
        k = int(solids[j, 0])
        for g in range(n_groups):
            # per face: out of reach, or (aligned solids) outside every point's cone: with
            # h = max over the AABB of n·(x - p) and gap = min |x - p|, h < cos·gap means
            # n·(x - p) < cos·|x - p| for every x in the solid; gap > margin: no p inside
            g0 = max(max(solids[j, 18] - g_hi[g, 0], g_lo[g, 0] - solids[j, 21]), 0.0)
            g1 = max(max(solids[j, 19] - g_hi[g, 1], g_lo[g, 1] - solids[j, 22]), 0.0)
            g2 = max(max(solids[j, 20] - g_hi[g, 2], g_lo[g, 2] - solids[j, 23]), 0.0)
            gap2 = g0 * g0 + g1 * g1 + g2 * g2
            if gap2 > lim:
                continue
            i0, i1 = g_start[g], g_start[g + 1]
            if k != 2 and cos_lim >= 0.0:
                gap = math.sqrt(gap2)
                nx, ny, nz = normals[i0, 0], normals[i0, 1], normals[i0, 2]
                h = (max(nx * solids[j, 18], nx * solids[j, 21])
                     + max(ny * solids[j, 19], ny * solids[j, 22])
                     + max(nz * solids[j, 20], nz * solids[j, 23])) - g_plane[g]
                if gap > margin and h + margin < cos_lim * gap:
                    continue
            if k == 0:  # axis-aligned box
                h0, h1, h2 = solids[j, 6], solids[j, 7], solids[j, 8]
                for i in range(i0, i1):
                    d0, d1, d2 = points[i, 0] - c0, points[i, 1] - c1, points[i, 2] - c2
                    q0, q1, q2 = abs(d0) - h0, abs(d1) - h1, abs(d2) - h2
                    o0 = math.copysign(_max0(q0), d0)
                    o1 = math.copysign(_max0(q1), d1)
                    o2 = math.copysign(_max0(q2), d2)
                    outside = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
                    sdf = outside + _min0(max(max(q0, q1), q2))
                    dot = normals[i, 0] * o0 + normals[i, 1] * o1 + normals[i, 2] * o2
                    if (-dot >= cos_lim * outside or sdf <= 0.0) and sdf < best[i]:
                        best[i] = sdf
            elif k == 1:  # cylinder along a world axis
                a = int(solids[j, 2])
                r, hl = solids[j, 6], solids[j, 8]
                for i in range(i0, i1):
                    dx, dy, dz = points[i, 0] - c0, points[i, 1] - c1, points[i, 2] - c2
                    nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
                    if a == 0:
                        along, n_along = dx, nx
                    elif a == 1:
                        along, n_along = dy, ny
                    else:
                        along, n_along = dz, nz
                    radial = math.sqrt(_max0(dx * dx + dy * dy + dz * dz - along * along))
                    qr = radial - r
                    qz = abs(along) - hl
                    out_r, out_z = _max0(qr), _max0(qz)
                    outside = math.hypot(out_r, out_z)
                    sdf = outside + _min0(max(qr, qz))
                    n_radial = (nx * dx + ny * dy + nz * dz - n_along * along) / max(radial, 1e-300)
                    sign = 1.0 if along > 0.0 else (-1.0 if along < 0.0 else 0.0)
                    facing = -(out_r * n_radial + out_z * sign * n_along) >= cos_lim * outside
                    if (facing or sdf <= 0.0) and sdf < best[i]:
                        best[i] = sdf
            else:  # rotated box or cylinder: always counts
                for i in range(i0, i1):
                    d0, d1, d2 = points[i, 0] - c0, points[i, 1] - c1, points[i, 2] - c2
                    l0 = d0 * solids[j, 9] + d1 * solids[j, 12] + d2 * solids[j, 15]
                    l1 = d0 * solids[j, 10] + d1 * solids[j, 13] + d2 * solids[j, 16]
                    l2 = d0 * solids[j, 11] + d1 * solids[j, 14] + d2 * solids[j, 17]
                    if solids[j, 1] != 0.0:
                        q0, q1, q2 = abs(l0) - solids[j, 6], abs(l1) - solids[j, 7], abs(l2) - solids[j, 8]
                        p0, p1, p2 = _max0(q0), _max0(q1), _max0(q2)
                        sdf = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2) + _min0(max(max(q0, q1), q2))
                    else:
                        qr = math.hypot(l0, l1) - solids[j, 6]
                        qz = abs(l2) - solids[j, 8]
                        sdf = math.hypot(_max0(qr), _max0(qz)) + _min0(max(qr, qz))
                    if sdf < best[i]:
                        best[i] = sdf
    for i in range(m):
        if best[i] > reach:
            best[i] = reach
    return best


def _np_max(a, b):
    # np.maximum's result for non-NaN a, b (on a tie it returns b: the sign of a zero)
    return a if a > b else b


def _np_min(a, b):
    return a if a < b else b


def _ray_broad(origins, directions, solids, max_dist):
    m, n = origins.shape[0], solids.shape[0]
    result = np.full(m, np.inf)
    pair_ray = np.empty(m * n, np.int64)
    pair_prim = np.empty(m * n, np.int64)
    n_pairs = 0
    for i in range(m):
        for j in range(n):
            t_near, t_far = 0.0, max_dist
            for a in range(3):
                o, d = origins[i, a], directions[i, a]
                lo, hi = solids[j, 18 + a], solids[j, 21 + a]
                parallel = d == 0.0
                inv = 0.0 if parallel else 1.0 / d
                t1, t2 = (lo - o) * inv, (hi - o) * inv
                t_near = _np_max(t_near, -np.inf if parallel else _np_min(t1, t2))
                if parallel:
                    far = -np.inf if (o < lo or o > hi) else np.inf
                else:
                    far = _np_max(t1, t2)
                t_far = _np_min(t_far, far)
            if t_near <= t_far:
                if solids[j, 24] != 0.0:
                    if t_near < result[i]:
                        result[i] = t_near
                else:
                    pair_ray[n_pairs], pair_prim[n_pairs] = i, j
                    n_pairs += 1
    return result, pair_ray[:n_pairs], pair_prim[:n_pairs]


if AVAILABLE:  # pragma: no branch
    _max0 = numba.njit(inline="always")(_max0)
    _min0 = numba.njit(inline="always")(_min0)
    _np_max = numba.njit(inline="always")(_np_max)
    _np_min = numba.njit(inline="always")(_np_min)

    def _jit(fn):
        try:  # cached on disk: compiled once (~5 s), loaded in ~0.1 s afterwards
            return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
        except RuntimeError:  # no writable cache location
            return numba.njit(nogil=True, error_model="numpy")(fn)

    _compiled = _jit(_facing_min)
    _compiled_rays = _jit(_ray_broad)
else:  # pragma: no cover
    _compiled = _compiled_rays = None


def pack(fast_kind, is_box, axis, center, size, rotation, aabb_min, aabb_max, aligned) -> np.ndarray:
    """The solids as one (P, 25) float array for the kernels (exact copies of the values).

    Columns: 0 fast kind (0 aligned box, 1 axis cylinder, 2 rotated), 1 is box,
    2 cylinder axis, 3–5 centre, 6–8 size, 9–17 rotation (row-major),
    18–20 AABB min, 21–23 AABB max, 24 axis-aligned box.
    """
    p = len(fast_kind)
    return np.ascontiguousarray(np.column_stack([
        fast_kind, is_box, axis, center, size, np.reshape(rotation, (p, 9)), aabb_min, aabb_max,
        aligned]).astype(float))


def ray_broad_phase(origins: np.ndarray, directions: np.ndarray, arr, max_dist: float):
    """Slab test of every ray against every solid's AABB.

    Parameters
    ----------
    origins, directions : ndarray of shape (M, 3), float64, C-contiguous
        Ray origins (m) and unit directions, world frame.
    arr : sim.world.primitives.PrimitiveArrays
    max_dist : float
        m.

    Returns
    -------
    result : ndarray of shape (M,)
        Nearest hit among the axis-aligned boxes (their slab entry is the
        exact hit), ``inf`` if none, m.
    ray, prim : ndarray of shape (K,) int
        The candidate pairs with the other solids (row-major order), for the
        exact narrow phase.
    """
    if _compiled_rays is None:  # pragma: no cover
        raise RuntimeError("the compiled ray kernel needs numba")
    return _compiled_rays(origins, directions, arr.packed, float(max_dist))


def facing_min(points: np.ndarray, normals: np.ndarray, cos_lim: float, reach: float,
               margin: float, max_spread: float, arr) -> np.ndarray:
    """min(distance to the nearest solid in front of each point, reach); shape (M,), m.

    Parameters
    ----------
    points, normals : ndarray of shape (M, 3), float64, C-contiguous
        World frame; unit normals.
    cos_lim : float
        Cosine of the cone's half angle.
    reach : float
        m.
    margin : float
        Slack of the broad phase, m (covers rounding).
    max_spread : float
        Largest extent of the points' bounding box on any axis, m.
    arr : sim.world.primitives.PrimitiveArrays
        All solids of the facility.

    Raises
    ------
    ValueError
        When the points spread wider than ``max_spread``.
    RuntimeError
        When numba is not installed (check :data:`AVAILABLE`).
    """
    if _compiled is None:  # pragma: no cover
        raise RuntimeError("the compiled facing kernel needs numba")
    return _compiled(points, normals, float(cos_lim), float(reach), float(margin),
                     float(max_spread), arr.packed)
