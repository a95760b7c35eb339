"""The route's centerline as a polyline: projection, arc length, distance.

The operator steers along the route (paper IV-B: "the optimal safe
centerline"); the trial measures RMSE from it. Distances are exact
point-to-segment distances (closed form, clamped projection parameter).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Centerline", "Projection"]


@dataclass(frozen=True)
class Projection:
    """Where a point lies relative to the centerline.

    Attributes
    ----------
    s : float
        Arc length of the closest point, m.
    point : ndarray of shape (3,)
        Closest point on the centerline, m.
    tangent : ndarray of shape (3,)
        Unit tangent of the route there.
    offset : ndarray of shape (3,)
        Query point − closest point, m.
    """

    s: float
    point: np.ndarray
    tangent: np.ndarray
    offset: np.ndarray


class Centerline:
    """A polyline with arc-length parametrisation.

    Parameters
    ----------
    points : array-like of shape (n, 3)
        Vertices in route order, m (n ≥ 2; repeated vertices are dropped).
    """

    def __init__(self, points) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ValueError(f"centerline must have shape (n>=2, 3), got {pts.shape}")
        keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9]
        pts = pts[keep]
        if pts.shape[0] < 2:
            raise ValueError("centerline has fewer than two distinct points")
        self.points = pts  # (n, 3)
        self._seg = np.diff(pts, axis=0)  # (n-1, 3)
        self._len = np.linalg.norm(self._seg, axis=1)  # (n-1,)
        self._dir = self._seg / self._len[:, None]
        self.s = np.r_[0.0, np.cumsum(self._len)]  # (n,)
        self.length = float(self.s[-1])

    def point_at(self, s: float) -> np.ndarray:
        """The point at arc length ``s`` (clamped to the route), shape (3,)."""
        s = min(max(float(s), 0.0), self.length)
        i = int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self._len) - 1))
        return self.points[i] + self._dir[i] * (s - self.s[i])

    def points_at(self, s) -> np.ndarray:
        """Points at arc lengths ``s`` (m,) (clamped to the route), shape (m, 3)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self._len) - 1)
        return self.points[i] + self._dir[i] * (s - self.s[i])[:, None]

    def tangent_at(self, s: float) -> np.ndarray:
        """Unit tangent at arc length ``s``, shape (3,)."""
        s = min(max(float(s), 0.0), self.length)
        i = int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self._len) - 1))
        return self._dir[i]

    def _closest(self, p: np.ndarray, seg: np.ndarray):
        """Clamped projection of points p (m, 3) on segments ``seg`` (indices, k)."""
        a = self.points[seg]  # (k, 3)
        d = self._seg[seg]
        rel = p[:, None, :] - a[None]  # (m, k, 3)
        u = np.clip(np.einsum("mkj,kj->mk", rel, d) / (self._len[seg] ** 2), 0.0, 1.0)
        q = a[None] + u[..., None] * d[None]  # (m, k, 3)
        dist = np.linalg.norm(p[:, None, :] - q, axis=2)  # (m, k)
        return u, q, dist

    def project(self, point, *, s_hint: float | None = None, window_m: float = 4.0) -> Projection:
        """Project ``point`` onto the centerline.

        Parameters
        ----------
        point : array-like of shape (3,)
        s_hint : float, optional
            Arc length the point was last near; only segments within
            [s_hint − window_m/2, s_hint + window_m] are searched, so a route
            that folds back on itself is not skipped ahead.
        window_m : float, default=4.0
            Search window, m.
        """
        p = np.asarray(point, dtype=float)[None]
        seg = np.arange(len(self._len))
        if s_hint is not None:
            lo, hi = s_hint - 0.5 * window_m, s_hint + window_m
            near = seg[(self.s[1:] >= lo) & (self.s[:-1] <= hi)]
            if near.size:
                seg = near
        u, q, dist = self._closest(p, seg)
        k = int(np.argmin(dist[0]))
        i = int(seg[k])
        s = float(self.s[i] + u[0, k] * self._len[i])
        return Projection(s=s, point=q[0, k], tangent=self._dir[i], offset=p[0] - q[0, k])

    def distance(self, points) -> np.ndarray:
        """Exact distance of each point to the polyline, m.

        Parameters
        ----------
        points : array-like of shape (m, 3)

        Returns
        -------
        ndarray of shape (m,)
        """
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        out = np.empty(p.shape[0])
        seg = np.arange(len(self._len))
        for start in range(0, p.shape[0], 2048):  # bound memory: m × segments × 3
            _, _, dist = self._closest(p[start : start + 2048], seg)
            out[start : start + 2048] = dist.min(axis=1)
        return out
