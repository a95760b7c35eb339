"""Compiled pair loops of the DAVS point terms (numba, optional), with an exact fallback.

:func:`sim.davs.costs.occlusion_cost` and :func:`~sim.davs.costs.depth_histogram`
count, for every candidate c and local point p, whether p lies in c's
sight-line cylinder and in which depth bin of c's view cone it falls. The
NumPy path takes the dot products from BLAS (``d @ q.T`` in blocks of 255
points) and compares them elementwise; here one compiled loop per block
computes the same products, skips a pair as soon as one test fails (behind
the camera, beyond the ROV, outside the cone) and counts.

**The same decisions, to the bit.** BLAS sums the three to five products of
a dot product in an order of its own (and with fused multiply-adds), so a
product computed here can differ from the NumPy one in its last bits. Every
decision therefore comes with a rigorous error bound: any evaluation order
of a K-term dot product is within γ_K·Σ|a_k·b_k| of the exact value
(γ_K = K·u/(1 − K·u), u = 2⁻⁵³; Higham 2002, *Accuracy and Stability of
Numerical Algorithms*, §3.1), so two evaluations differ by at most twice
that. A test whose value lies farther than this (we take ~4× the bound)
from its threshold has the same outcome in both; a pair nearer a threshold
marks its block as undecided, the kernel stops that block, and the caller
recounts it with the NumPy code (the same BLAS calls on the same block).
The counts — hence J_occ, J_ent and the candidate DAVS chooses — are those
of the NumPy path whatever BLAS does (``tests/test_davs_kernels.py``).

Without numba :data:`AVAILABLE` is False and the costs use NumPy only. The
compiled code is cached on disk next to this file.
"""

from __future__ import annotations

import numpy as np

try:  # pragma: no cover - exercised where numba is installed
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = ["AVAILABLE", "MAX_BINS", "ball_indices", "cone_histogram_blocks", "cylinder_counts_blocks"]

#: Whether the compiled kernels can be used.
AVAILABLE = numba is not None

_TOL = 4e-15
"""Relative slack of a decision: ≥ 4× the bound 2·γ_5·Σ|a·b| on two evaluations of a dot product."""


def _cylinder_block(d0, d1, d2, nl, tol, tol2, x, y, z, q2r):
    """(sure, unsure) occluders of one candidate in one block: s = q·d ≤ 0, ≥ −L, s² > q2r."""
    sure = 0
    unsure = 0
    for i in range(x.shape[0]):  # branch-free: the points come in random order
        s = d0 * x[i] + d1 * y[i] + d2 * z[i]
        s2 = s * s
        hit = (s < -tol) & (s > nl + tol) & (s2 > q2r[i] + tol2)
        miss = (s > tol) | (s < nl - tol) | (s2 < q2r[i] - tol2)
        sure += hit
        unsure += not (hit | miss)
    return sure, unsure


def _cylinder_counts(d, neg_len, q, q2r, block):
    """Counts (C,) of points with t ∈ [0, L] and r < r_cyl, per block; undecided blocks flagged.

    d (C, 3), neg_len = −L (C,), q = p − p_rov (n, 3), q2r = |q|² − r_cyl² (n,).
    A pair occludes when s = q·d satisfies s ≤ 0, s ≥ −L and s² > q2r. The
    slack of each test is one bound for the whole block and candidate
    (Σ|d_k·q_k| ≤ max Σ|q_k| there).
    """
    n_cand, n = d.shape[0], q.shape[0]
    n_blocks = (n + block - 1) // block
    x, y, z = q[:, 0].copy(), q[:, 1].copy(), q[:, 2].copy()
    qabs = np.abs(x) + np.abs(y) + np.abs(z)
    counts = np.zeros(n_cand, np.int64)
    undecided = np.zeros(n_blocks, np.bool_)
    block_counts = np.zeros(n_cand, np.int64)
    for b in range(n_blocks):
        lo, hi = b * block, min(n, (b + 1) * block)
        xb, yb, zb, rb = x[lo:hi], y[lo:hi], z[lo:hi], q2r[lo:hi]  # views: 0-based loops vectorise
        qa = qabs[lo:hi].max()
        ra = np.abs(rb).max()
        n_amb = 0
        for j in range(n_cand):
            nl = neg_len[j]
            tol = _TOL * (qa - nl)                     # bounds |s| and the rounding of s ± L
            tol2 = 2.0 * qa * tol + tol * tol + _TOL * (qa * qa + ra)
            sure, unsure = _cylinder_block(d[j, 0], d[j, 1], d[j, 2], nl, tol, tol2, xb, yb, zb, rb)
            n_amb += unsure
            block_counts[j] = sure
        if n_amb:
            undecided[b] = True
        else:
            counts += block_counts
    return counts, undecided


def _cone_block(d0, d1, d2, L, c0, c1, c2, c3, c4, depth_max, inv_w, n_bins, tol, tol2, eps,
                x, y, z, qsq):
    """Bin counts of one candidate's cone over one block, packed a byte per bin; and the unsure pairs.

    A block holds at most 255 points, so each bin's count fits a byte of one
    uint64: the loop adds 1 << 8k for a point in bin k, with no branch and
    no scatter, so it vectorises.
    """
    packed = np.uint64(0)
    unsure = 0
    for i in range(x.shape[0]):
        t = x[i] * d0 + y[i] * d1 + z[i] * d2 + L
        diff = t * t - (x[i] * c0 + y[i] * c1 + z[i] * c2 + c3 + qsq[i] * c4)
        inside = (t > tol) & (t < depth_max - tol) & (diff > tol2)
        outside = (t < -tol) | (t > depth_max + tol) | (diff < -tol2)
        kf = t * inv_w if inside else 0.0
        k = min(np.int64(kf), n_bins - 1)
        frac = kf - k
        near_edge = inside & ((frac < eps) | (frac > 1.0 - eps)) & (kf >= 1.0 - eps)
        unsure += (not (inside | outside)) | near_edge
        packed += np.uint64(inside) << np.uint64(8 * k)
    return packed, unsure


def _cone_histogram(d, length, cone_rhs, q, qsq, width, n_bins, depth_max, block):
    """Depth-bin counts (C, B) of the points in each view cone, per block; undecided blocks flagged.

    t = q·d + L; a pair counts when 0 < t ≤ depth_max and cone ≤ t², with
    cone = [q, 1, qsq]·cone_rhs[:, j] (qsq = |q|²); its bin is the number of
    edges k·width ≤ t (k = 1 … B − 1), here ⌊t/width⌋ — the same number for
    every t farther from an edge than the slack (B ≤ 8, blocks ≤ 255 points).
    Slacks: one bound per block and candidate.
    """
    n_cand, n = d.shape[0], q.shape[0]
    n_blocks = (n + block - 1) // block
    x, y, z = q[:, 0].copy(), q[:, 1].copy(), q[:, 2].copy()
    qabs = np.abs(x) + np.abs(y) + np.abs(z)
    hist = np.zeros((n_cand, n_bins), np.int64)
    undecided = np.zeros(n_blocks, np.bool_)
    block_hist = np.zeros((n_cand, n_bins), np.int64)
    inv_w = 1.0 / width
    for b in range(n_blocks):
        lo, hi = b * block, min(n, (b + 1) * block)
        xb, yb, zb, sb = x[lo:hi], y[lo:hi], z[lo:hi], qsq[lo:hi]
        qa = qabs[lo:hi].max()
        qs = sb.max()
        n_amb = 0
        for j in range(n_cand):
            d0, d1, d2, L = d[j, 0], d[j, 1], d[j, 2], length[j]
            c0, c1, c2, c3, c4 = cone_rhs[0, j], cone_rhs[1, j], cone_rhs[2, j], cone_rhs[3, j], cone_rhs[4, j]
            cone_abs = qa * max(abs(c0), max(abs(c1), abs(c2))) + abs(c3) + qs * abs(c4)  # ≥ Σ|a·b|, ≥ |cone|
            t_abs = qa + L                                                                # ≥ Σ|a·b|, ≥ |t|
            tol = _TOL * (t_abs + depth_max)
            tol2 = 2.0 * t_abs * tol + tol * tol + _TOL * (2.0 * cone_abs + t_abs * t_abs)
            # t farther than tol from every edge k·w (each within u·k·w of its rounded value):
            # t/w lies farther than eps from an integer, however t/w rounds
            eps = 2.0 * tol * inv_w + 8.0 * _TOL * n_bins
            packed, unsure = _cone_block(d0, d1, d2, L, c0, c1, c2, c3, c4, depth_max, inv_w, n_bins,
                                         tol, tol2, eps, xb, yb, zb, sb)
            n_amb += unsure
            for k in range(n_bins):
                block_hist[j, k] = np.int64((packed >> np.uint64(8 * k)) & np.uint64(255))
        if n_amb:
            undecided[b] = True
        else:
            hist += block_hist
    return hist, undecided


def _ball(points, c0, c1, c2, r2_in, r2_out, max_points):
    """Indices (ascending) of the points with |p − c|² < r2_in, and whether one lies in [r2_in, r2_out]."""
    n = points.shape[0]
    idx = np.empty(n, np.int64)
    m = 0
    unsure = False
    for i in range(n):
        dx, dy, dz = points[i, 0] - c0, points[i, 1] - c1, points[i, 2] - c2
        d2 = dx * dx + dy * dy + dz * dz
        if d2 < r2_in:
            idx[m] = i
            m += 1
            if m == max_points:
                break
        elif d2 <= r2_out:
            unsure = True
            break
    return idx[:m], unsure


if AVAILABLE:  # pragma: no branch

    def _jit(fn):
        try:  # cached on disk: compiled once, loaded in ~0.1 s afterwards
            return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
        except RuntimeError:  # no writable cache location
            return numba.njit(nogil=True, error_model="numpy")(fn)

    _cylinder_block = numba.njit(inline="always")(_cylinder_block)
    _cone_block = numba.njit(inline="always")(_cone_block)
    _compiled_cylinder = _jit(_cylinder_counts)
    _compiled_ball = _jit(_ball)
    _compiled_cone = _jit(_cone_histogram)
else:  # pragma: no cover
    _compiled_cylinder = _compiled_cone = _compiled_ball = None


def cylinder_counts_blocks(d, neg_len, q, q2r, *, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Occluding points per candidate over the decided blocks of ``block`` points.

    Parameters
    ----------
    d : ndarray of shape (C, 3)
        Unit sight-line directions (p_rov − c)/L.
    neg_len : ndarray of shape (C,)
        −L, m.
    q : ndarray of shape (n, 3)
        p − p_rov, m.
    q2r : ndarray of shape (n,)
        |q|² − r_cyl², m².
    block : int
        Points per block (the NumPy path's block).

    Returns
    -------
    counts : ndarray of int64, shape (C,)
        Over the decided blocks only.
    undecided : ndarray of bool, shape (ceil(n / block),)
        Blocks to recount with NumPy.
    """
    if _compiled_cylinder is None:  # pragma: no cover
        raise RuntimeError("the compiled DAVS kernels need numba")
    return _compiled_cylinder(np.ascontiguousarray(d, float), np.ascontiguousarray(neg_len, float),
                              np.ascontiguousarray(q, float), np.ascontiguousarray(q2r, float), int(block))


#: Most depth bins the compiled cone kernel packs into one uint64 (a byte per bin).
MAX_BINS = 8


def cone_histogram_blocks(d, length, cone_rhs, q, q2, width: float, n_bins: int, depth_max: float, *,
                          block: int) -> tuple[np.ndarray, np.ndarray]:
    """Depth-bin counts (C, B) of the view cones over the decided blocks of ``block`` points.

    ``cone_rhs`` (5, C) is the NumPy path's cos²θ·[2L·d, L², 1]; ``q2`` (n,) is |q|²;
    the bins have edges k·``width`` (k = 1 … B − 1), ``n_bins`` ≤ :data:`MAX_BINS`,
    ``block`` ≤ 255. Returns the counts and the undecided blocks, as
    :func:`cylinder_counts_blocks`.
    """
    if _compiled_cone is None:  # pragma: no cover
        raise RuntimeError("the compiled DAVS kernels need numba")
    if not 1 <= n_bins <= MAX_BINS or not 1 <= block <= 255:
        raise ValueError(f"the packed counts take 1-{MAX_BINS} bins and blocks of at most 255 points")
    return _compiled_cone(np.ascontiguousarray(d, float), np.ascontiguousarray(length, float),
                          np.ascontiguousarray(cone_rhs, float), np.ascontiguousarray(q, float),
                          np.ascontiguousarray(q2, float), float(width), int(n_bins),
                          float(depth_max), int(block))


_BALL_SLACK = 1e-9
"""Relative band around r² in which :func:`ball_indices` leaves the answer to the k-d tree."""


def ball_indices(points, centre, radius: float, max_points: int) -> np.ndarray | None:
    """The first ``max_points`` indices of the points within ``radius`` of ``centre``, ascending.

    A brute-force scan (the whole map in ~30 µs). Any distance computed in a
    different order (a k-d tree's) is within a few ulps of this one, so a
    point farther than a 10⁻⁹ relative band from the sphere is inside or
    outside for both; when a point falls in the band the function returns
    None and the caller asks the tree.

    Parameters
    ----------
    points : ndarray of shape (P, 3), float64, C-contiguous
    centre : array-like of shape (3,)
    radius : float
        m.
    max_points : int
        Stop after this many (use P for all).

    Returns
    -------
    ndarray of int64, shape (P',), or None
    """
    if _compiled_ball is None:  # pragma: no cover
        raise RuntimeError("the compiled DAVS kernels need numba")
    c = np.asarray(centre, dtype=float).reshape(3)
    r2 = float(radius) ** 2
    idx, unsure = _compiled_ball(points, float(c[0]), float(c[1]), float(c[2]), r2 * (1.0 - _BALL_SLACK),
                                 r2 * (1.0 + _BALL_SLACK), int(max_points))
    return None if unsure else idx
