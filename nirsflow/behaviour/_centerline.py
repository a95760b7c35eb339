"""Polyline geometry for trajectory RMSE (paper IV-B).

Closest-point distance from samples to a route polyline (exact projection on
every segment, vectorised in blocks), arc-length resampling of a path, and the
consensus centerline: the point-wise median of all trials' paths resampled to
the same normalised arc length.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

_BLOCK = 4096  # points per block: bounds the (block, segments, 3) temporaries


def _as_points(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    return a


def distance_to_polyline(points, polyline) -> np.ndarray:
    """Distance from each point to the nearest point of a polyline.

    Parameters
    ----------
    points : array-like of shape (n, 3)
        Positions, m.
    polyline : array-like of shape (m, 3), m >= 1
        Vertices of the polyline, m; consecutive vertices are joined by segments.

    Returns
    -------
    ndarray of shape (n,)
        Euclidean distance, m.

    Notes
    -----
    For a segment a→b and a point p the closest point is
    ``a + clip(((p - a)·(b - a)) / |b - a|², 0, 1) (b - a)``; the distance to
    the polyline is the minimum over its segments (degenerate segments reduce
    to their vertex). The squared distances to every segment are expanded into
    matrix products to find each point's nearest segment; the distances to it
    and its two neighbours are then computed directly (the expansion only
    ranks; a rounding-level tie between non-adjacent segments can cost at most
    ~1e-7 of the coordinates' scale).
    """
    p = _as_points(points, "points")
    v = _as_points(polyline, "polyline")
    if len(v) == 0:
        raise ValueError("polyline has no vertices")
    if len(v) == 1:
        return np.linalg.norm(p - v[0], axis=1)
    origin = v.mean(axis=0)  # centred coordinates keep the expansion below accurate
    p, v = p - origin, v - origin
    a, ab = v[:-1], np.diff(v, axis=0)  # (s, 3)
    ab2 = np.einsum("ij,ij->i", ab, ab)
    inv = np.divide(1.0, ab2, out=np.zeros_like(ab2), where=ab2 > 0)
    a_ab = np.einsum("ij,ij->i", a, ab)
    a2 = np.einsum("ij,ij->i", a, a)
    out = np.empty(len(p))
    for start in range(0, len(p), _BLOCK):
        blk = p[start:start + _BLOCK]  # (b, 3)
        # Candidates by |p - a - u·ab|² = |p|² - 2p·a + |a|² - 2u(p·ab - a·ab) + u²|ab|²,
        # all from matrix products; the exact distance is then taken near the best.
        p_ab = blk @ ab.T - a_ab  # (b, s) = (p - a)·ab
        u = np.clip(p_ab * inv, 0.0, 1.0)
        d2 = (np.einsum("ij,ij->i", blk, blk)[:, None] - 2 * blk @ a.T + a2
              - 2 * u * p_ab + u**2 * ab2)
        j = np.argmin(d2, axis=1)  # the nearest segment and its neighbours, (b, 3)
        best = np.clip(j[:, None] + np.array([-1, 0, 1]), 0, len(a) - 1)
        ap = blk[:, None, :] - a[best]  # (b, k, 3)
        uu = np.clip(np.einsum("bkj,bkj->bk", ap, ab[best]) * inv[best], 0.0, 1.0)
        diff = ap - uu[..., None] * ab[best]
        out[start:start + _BLOCK] = np.sqrt(np.einsum("bkj,bkj->bk", diff, diff).min(axis=1))
    return out


def path_length(points) -> float:
    """Length of the polyline through ``points`` (n, 3), m."""
    p = _as_points(points, "points")
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def resample_by_arc_length(points, n: int) -> np.ndarray:
    """Resample a path at ``n`` points equally spaced in arc length.

    Parameters
    ----------
    points : array-like of shape (k, 3), k >= 2
        The path, m; repeated points (a stationary vehicle) are allowed.
    n : int, >= 2
        Number of output points; the first and last are the path's ends.

    Returns
    -------
    ndarray of shape (n, 3)
        Points at arc lengths ``L·i/(n-1)``, linearly interpolated.
    """
    p = _as_points(points, "points")
    if n < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    if len(p) < 2 or s[-1] <= 0:
        raise ValueError("the path has zero length")
    keep = np.concatenate([[True], np.diff(s) > 0])  # drop stationary repeats
    s, p = s[keep], p[keep]
    q = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(q, s, p[:, k]) for k in range(3)])


def consensus_centerline(paths: Iterable, *, n_points: int = 200) -> np.ndarray:
    """Median of several paths resampled to the same normalised arc length.

    Parameters
    ----------
    paths : iterable of array-like of shape (k_i, 3), or of TrialLog
        Executed paths, m. A :class:`~nirsflow.io.trial_log.TrialLog` stands
        for the positions of its traversal (trial_start → end, see
        :func:`nirsflow.behaviour.trial_metrics`).
    n_points : int, default=200
        Points of the consensus polyline.

    Returns
    -------
    ndarray of shape (n_points, 3)
        Coordinate-wise median over the paths of the i-th resampled point, m.

    Notes
    -----
    An option of issue 4 (point 2) for studies whose route centerline is not
    what operators could follow: RMSE is then measured from the path most
    trials took instead.
    """
    from ._metrics import traversal_positions  # TrialLog → positions

    resampled = []
    for path in paths:
        pts = traversal_positions(path) if hasattr(path, "state") else path
        pts = _as_points(pts, "path")
        if len(pts) >= 2 and path_length(pts) > 0:
            resampled.append(resample_by_arc_length(pts, n_points))
    if not resampled:
        raise ValueError("no path with non-zero length to build a consensus centerline from")
    return np.median(np.stack(resampled), axis=0)
