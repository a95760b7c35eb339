"""The route through the facility: centerline polyline, start pose, target zone."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Route:
    """An ordered route (paper IV-B: "the optimal safe centerline" and "a designated target zone").

    Attributes
    ----------
    centerline : ndarray of shape (n, 3)
        Polyline vertices in route order, world frame, m.
    start_position : ndarray of shape (3,)
        Where the vehicle starts, m (the first vertex).
    start_yaw : float
        Heading at the start, rad (world z-up, counter-clockwise from +x).
    target_center : ndarray of shape (3,)
        Centre of the target zone (the last vertex), m.
    target_radius : float
        Radius of the spherical target zone, m.
    """

    centerline: np.ndarray
    start_position: np.ndarray
    start_yaw: float
    target_center: np.ndarray
    target_radius: float

    @property
    def length(self) -> float:
        """Length of the centerline, m."""
        return float(np.linalg.norm(np.diff(self.centerline, axis=0), axis=1).sum())

    def _cumulative(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.centerline, axis=0), axis=1))])

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance from each point to the centerline and the arc length of its foot.

        Parameters
        ----------
        points : ndarray of shape (m, 3)

        Returns
        -------
        distance : ndarray of shape (m,)
            Euclidean distance to the polyline, m.
        arclength : ndarray of shape (m,)
            Arc length from the start of the closest point on the polyline, m.
        """
        p = np.atleast_2d(np.asarray(points, float))
        a, b = self.centerline[:-1], self.centerline[1:]  # [S, 3]
        ab = b - a
        seg_len2 = np.maximum((ab**2).sum(1), 1e-12)
        t = np.clip(np.einsum("msi,si->ms", p[:, None] - a[None], ab) / seg_len2, 0.0, 1.0)
        foot = a[None] + t[..., None] * ab[None]  # [m, S, 3]
        d = np.linalg.norm(p[:, None] - foot, axis=-1)
        k = d.argmin(axis=1)
        rows = np.arange(len(p))
        s = self._cumulative()[k] + t[rows, k] * np.sqrt(seg_len2[k])
        return d[rows, k], s

    def point_at(self, arclength) -> np.ndarray:
        """Points on the centerline at the given arc lengths (clipped to the route), shape (m, 3)."""
        s = np.clip(np.atleast_1d(np.asarray(arclength, float)), 0.0, self.length)
        cum = self._cumulative()
        return np.stack([np.interp(s, cum, self.centerline[:, i]) for i in range(3)], axis=1)

    def tangent_at(self, arclength) -> np.ndarray:
        """Unit tangent of the segment holding each arc length, shape (m, 3)."""
        s = np.clip(np.atleast_1d(np.asarray(arclength, float)), 0.0, self.length)
        cum = self._cumulative()
        k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(cum) - 2)
        seg = np.diff(self.centerline, axis=0)[k]
        return seg / np.linalg.norm(seg, axis=1, keepdims=True)

    def in_target(self, position) -> bool:
        """Whether a position (3,) lies inside the target zone."""
        p = np.asarray(position, float)
        r = self.target_radius
        # quick reject (exact: the norm is at least each component's size), then the norm
        if any(abs(a - b) > r for a, b in zip(p.tolist(), self.target_center.tolist(), strict=True)):
            return False
        return bool(np.linalg.norm(p - self.target_center) <= r)

    def to_dict(self) -> dict:
        """JSON-ready description (the MCAP ``route`` metadata)."""
        return {
            "centerline": self.centerline.round(6).tolist(),
            "start_position": self.start_position.round(6).tolist(),
            "start_yaw": round(float(self.start_yaw), 9),
            "target_center": self.target_center.round(6).tolist(),
            "target_radius": float(self.target_radius),
        }
