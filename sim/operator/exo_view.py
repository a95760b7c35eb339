"""Placeholder exocentric camera, logged as ``/davs/viewpoint`` until the DAVS optimiser exists.

*This is not DAVS.* It keeps a chase camera at the paper's radius
R = 1.7 m behind and above the vehicle (elevation 30°), smoothed with the
paper's EMA (α_s = 0.3, III-B), looking at the vehicle. It evaluates the
paper's cost terms that need no scene map, so the log has the shape the
DAVS work will fill:

- ``occlusion``: share of 5 sight lines (camera → vehicle centre and four
  corners of its box's top face) that meet the facility before the vehicle
  (a stand-in for J_occ, which counts map points in the ray cylinder);
- ``entropy``: 0 (J_ent needs the Gaussian map's depths; not computed);
- ``smoothness``: |c − c_{t−1}|²/R²;
- ``distance``: ((|c − p_rov| − R)/R)²;
- ``total``: α·J_occ − β·J_ent + γ·J_smooth + δ·J_dist with α = 1.0,
  β = 0.3, γ = 0.8, δ = 0.5; ``candidates`` = 1.

The camera's orientation is a look-at in the ROS convention (X along the
line of sight, Z up as far as possible); it survives a line of sight
straight up or down by taking world X as the reference instead of world Z.
"""

from __future__ import annotations

import math

import numpy as np

from .synthetic import Raycaster

__all__ = ["ChaseCamera", "look_at_quaternion"]

_R = 1.7
_ELEVATION = math.radians(30.0)
_EMA = 0.3
_WEIGHTS = {"occlusion": 1.0, "entropy": -0.3, "smoothness": 0.8, "distance": 0.5}


def _matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def look_at_quaternion(eye, target) -> np.ndarray:
    """Orientation (x, y, z, w) of a camera at ``eye`` looking at ``target``.

    Camera X points at the target, Z is as close to world up as possible
    (world X when the line of sight is vertical), Y = Z × X.
    """
    fwd = np.asarray(target, float) - np.asarray(eye, float)
    n = np.linalg.norm(fwd)
    fwd = np.array([1.0, 0.0, 0.0]) if n < 1e-12 else fwd / n
    up = np.array([0.0, 0.0, 1.0])
    if abs(fwd @ up) > 0.999:
        up = np.array([1.0, 0.0, 0.0])
    left = np.cross(up, fwd)
    left /= np.linalg.norm(left)
    z = np.cross(fwd, left)
    return _matrix_to_quat(np.column_stack([fwd, left, z]))


class ChaseCamera:
    """The placeholder viewpoint: an EMA-smoothed chase camera (see module docstring).

    Parameters
    ----------
    facility : Raycaster
    half_extents : array-like of shape (3,)
        Half length, width, height of the vehicle's box, m.
    """

    def __init__(self, facility: Raycaster, half_extents) -> None:
        self.facility = facility
        self.half = np.asarray(half_extents, float)
        self.position: np.ndarray | None = None

    def update(self, rov_position, rov_yaw: float) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """Move the camera for the vehicle at ``rov_position`` with heading ``rov_yaw``.

        Returns
        -------
        position : ndarray of shape (3,)
        orientation : ndarray of shape (4,)
            x, y, z, w.
        cost : dict
            occlusion, entropy, smoothness, distance, total.
        """
        p = np.asarray(rov_position, float)
        back = -np.array([math.cos(rov_yaw), math.sin(rov_yaw), 0.0])
        ideal = p + _R * (math.cos(_ELEVATION) * back + np.array([0.0, 0.0, math.sin(_ELEVATION)]))
        prev = ideal if self.position is None else self.position
        cam = _EMA * ideal + (1.0 - _EMA) * prev
        self.position = cam

        hx, hy, hz = self.half
        c, s = math.cos(rov_yaw), math.sin(rov_yaw)
        corners = [np.zeros(3)] + [
            np.array([c * x - s * y, s * x + c * y, hz]) for x in (-hx, hx) for y in (-hy, hy)
        ]
        targets = p + np.array(corners)
        to = targets - cam
        dist = np.linalg.norm(to, axis=1)
        hit = np.asarray(self.facility.raycast(np.repeat(cam[None], 5, 0), to, float(dist.max())))
        occlusion = float(np.mean(hit < dist - 0.05))
        terms = {
            "occlusion": occlusion,
            "entropy": 0.0,
            "smoothness": float(np.sum((cam - prev) ** 2) / _R**2),
            "distance": float(((np.linalg.norm(cam - p) - _R) / _R) ** 2),
        }
        terms["total"] = sum(_WEIGHTS[k] * v for k, v in terms.items())
        return cam, look_at_quaternion(cam, p), terms
