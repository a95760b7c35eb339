"""Geometry of DAVS (paper III-B): candidate layout, look-at orientation, camera frames.

Frames: the world is ROS ENU (Z up). The virtual camera V uses the ROS body
convention, X forward (towards the ROV), Y left, Z up; the rasteriser wants
the OpenCV camera convention (Bradski 2000), X right, Y down, Z forward
(paper III-C, ref. [17]). :data:`ROS_TO_OPENCV` converts between the two.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "ROS_TO_OPENCV",
    "candidate_offsets",
    "fibonacci_sphere",
    "look_at",
    "opencv_pose",
    "pose_matrix",
    "rotation_to_quaternion",
    "view_matrix",
]

ROS_TO_OPENCV = np.array(
    [[0.0, -1.0, 0.0],
     [0.0, 0.0, -1.0],
     [1.0, 0.0, 0.0]]
)
"""Rotation taking a vector from the ROS body frame (X fwd, Y left, Z up) to the
OpenCV camera frame (X right, Y down, Z fwd): ``v_cv = ROS_TO_OPENCV @ v_ros``.
Forward → +Z, left → −X, up → −Y (REP-103's ``*_optical_frame``)."""
ROS_TO_OPENCV.setflags(write=False)

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))
_PARALLEL_SIN = 1e-6   # |up × forward| below this: the view is vertical, use the fallback axis


def fibonacci_sphere(n: int) -> np.ndarray:
    """Unit vectors of a Fibonacci lattice that includes both poles.

    Point i has z_i = 1 − 2i/(n − 1) and azimuth i·π(3 − √5) (the golden
    angle), so the points are spread nearly evenly in area, the first is
    straight up (+Z) and the last straight down (−Z).

    Parameters
    ----------
    n : int
        Number of points, ≥ 2.

    Returns
    -------
    ndarray of shape (n, 3)
    """
    if n < 2:
        raise ValueError(f"a Fibonacci lattice with poles needs n >= 2, got {n}")
    i = np.arange(n)
    z = 1.0 - 2.0 * i / (n - 1)
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = i * _GOLDEN_ANGLE
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def candidate_offsets(n_directions: int, radius: float, radius_factors) -> np.ndarray:
    """Candidate positions relative to the ROV, m.

    Every direction of :func:`fibonacci_sphere` is repeated at each radius
    ``radius * f`` for f in ``radius_factors`` (factor-major order: all
    directions at the first factor, then at the second, ...).

    Returns
    -------
    ndarray of shape (n_directions * len(radius_factors), 3)
    """
    dirs = fibonacci_sphere(n_directions)
    return np.concatenate([dirs * (radius * float(f)) for f in radius_factors])


def look_at(eye, target, *, world_up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Rotation of a camera at ``eye`` whose X axis looks at ``target`` (paper III-B).

    forward f = (target − eye)/|target − eye|, left l = up × f (normalised),
    true up u = f × l; the columns of the result are (f, l, u), i.e. the
    camera's ROS body axes expressed in the world. When the sight line is
    vertical (|up × f| < 1e-6) up × f vanishes; the fallback left axis is then
    up × e with e the world axis least aligned with ``world_up`` (for +Z up:
    left = +Y, so the image top points to world +X from above and −X from
    below), which keeps the matrix a proper rotation.

    Parameters
    ----------
    eye, target : array-like of shape (3,) or (N, 3)
        Camera and target positions, m.
    world_up : array-like of shape (3,), default=(0, 0, 1)

    Returns
    -------
    ndarray of shape (3, 3) or (N, 3, 3)
        World-from-camera rotation R_wv (det +1).
    """
    eye = np.asarray(eye, float)
    target = np.asarray(target, float)
    if eye.shape[-1:] != (3,) or target.shape[-1:] != (3,):
        raise ValueError(f"eye and target must end in 3 coordinates, got {eye.shape}, {target.shape}")
    up = np.asarray(world_up, float)
    up = up / np.linalg.norm(up)
    fwd = target - eye
    norm = np.linalg.norm(fwd, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ValueError("look_at: eye and target coincide, the sight line is undefined")
    fwd = fwd / norm
    left = np.cross(up, fwd)
    sin = np.linalg.norm(left, axis=-1, keepdims=True)
    fallback = np.cross(up, np.eye(3)[int(np.argmin(np.abs(up)))])
    fallback /= np.linalg.norm(fallback)
    vertical = sin < _PARALLEL_SIN
    left = np.where(vertical, fallback, left / np.where(vertical, 1.0, sin))
    left = left - np.sum(left * fwd, axis=-1, keepdims=True) * fwd   # Gram–Schmidt against rounding
    left /= np.linalg.norm(left, axis=-1, keepdims=True)
    true_up = np.cross(fwd, left)
    return np.stack([fwd, left, true_up], axis=-1)


def rotation_to_quaternion(rotation) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (through scipy), w ≥ 0."""
    return Rotation.from_matrix(np.asarray(rotation, float)).as_quat(canonical=True)


def pose_matrix(rotation, position) -> np.ndarray:
    """Homogeneous transform T ∈ SE(3) of shape (4, 4) from R (3, 3) and t (3,)."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = position
    return t


def opencv_pose(t_wv) -> np.ndarray:
    """World-from-OpenCV-camera transform T_wc (4, 4) of a ROS-convention camera pose T_wv.

    T_wc = T_wv · diag(ROS_TO_OPENCVᵀ, 1): the same origin, axes relabelled.
    """
    t_wv = np.asarray(t_wv, float)
    out = t_wv.copy()
    out[:3, :3] = t_wv[:3, :3] @ ROS_TO_OPENCV.T
    return out


def view_matrix(t_wv) -> np.ndarray:
    """World-to-OpenCV-camera transform (4, 4), the extrinsics a rasteriser takes.

    A world point x maps to camera coordinates ``(view @ [x, 1])[:3]``, with
    +Z along the line of sight.
    """
    t_wc = opencv_pose(t_wv)
    rot = t_wc[:3, :3]
    out = np.eye(4)
    out[:3, :3] = rot.T
    out[:3, 3] = -rot.T @ t_wc[:3, 3]
    return out
