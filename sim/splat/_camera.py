"""Pinhole camera in the OpenCV convention (X right, Y down, Z forward).

A pixel (u, v) = (column, row) has its centre at integer coordinates, and a
point (x, y, z) in the camera frame projects to u = fx·x/z + cx,
v = fy·y/z + cy. The pose is the world → camera 4 × 4 matrix
``world_to_camera`` = [R t; 0 1]: p_cam = R·p_world + t; it may require grad
(photometric tracking differentiates the render with respect to it).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

__all__ = ["Camera", "ROS_BODY_TO_OPTICAL"]

# Columns: the optical frame's axes (right, down, forward) in a ROS body frame
# (x forward, y left, z up).
ROS_BODY_TO_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Camera:
    """Intrinsics, image size and world → camera pose.

    Attributes
    ----------
    fx, fy : float
        Focal lengths, px.
    cx, cy : float
        Principal point, px (pixel centres at integers).
    width, height : int
        Image size W, H, px.
    world_to_camera : Tensor of shape (4, 4)
        [R t; 0 1], m.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    world_to_camera: Tensor  # (4, 4)

    def __post_init__(self) -> None:
        if tuple(self.world_to_camera.shape) != (4, 4):
            raise ValueError(
                f"world_to_camera must be (4, 4), got {tuple(self.world_to_camera.shape)}"
            )
        if self.width <= 0 or self.height <= 0 or self.fx <= 0 or self.fy <= 0:
            raise ValueError(
                f"need positive width, height, fx, fy; got {self.width}, {self.height}, "
                f"{self.fx}, {self.fy}"
            )

    @property
    def centre(self) -> Tensor:
        """Camera centre in world coordinates, shape (3,): −Rᵀt."""
        r, t = self.world_to_camera[:3, :3], self.world_to_camera[:3, 3]
        return -(r.T @ t)

    def with_pose(self, world_to_camera: Tensor) -> Camera:
        """The same intrinsics with another pose."""
        return replace(self, world_to_camera=world_to_camera)

    @staticmethod
    def pinhole(width: int, height: int, *, hfov_deg: float) -> dict[str, float]:
        """fx, fy, cx, cy of a square-pixel camera with horizontal field of view ``hfov_deg``."""
        f = float(0.5 * width / np.tan(np.radians(hfov_deg) / 2))
        return {"fx": f, "fy": f, "cx": (width - 1) / 2, "cy": (height - 1) / 2}

    @classmethod
    def look_at(
        cls,
        eye: np.ndarray,
        target: np.ndarray,
        *,
        width: int,
        height: int,
        hfov_deg: float = 60.0,
        up: np.ndarray = (0.0, 0.0, 1.0),
        dtype: torch.dtype = torch.float32,
    ) -> Camera:
        """Camera at ``eye`` (3,) looking at ``target`` (3,), image "up" towards ``up`` (world)."""
        eye, target, up = (np.asarray(a, dtype=float) for a in (eye, target, up))
        fwd = target - eye
        if np.linalg.norm(fwd) == 0:
            raise ValueError("eye and target coincide")
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, up)
        if np.linalg.norm(right) < 1e-9:  # looking along ``up``: any right will do
            right = np.cross(fwd, [1.0, 0.0, 0.0])
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        r_world_cam = np.stack([right, down, fwd], axis=1)  # columns: camera axes in world
        return cls._from_rotation(r_world_cam, eye, width, height, hfov_deg, dtype)

    @classmethod
    def from_body_pose(
        cls,
        position: np.ndarray,
        quat_xyzw: np.ndarray,
        *,
        width: int,
        height: int,
        hfov_deg: float = 60.0,
        dtype: torch.dtype = torch.float32,
    ) -> Camera:
        """Camera whose body frame (ROS: x forward, y left, z up) has this world pose.

        Parameters
        ----------
        position : array of shape (3,)
            Camera centre in the world, m.
        quat_xyzw : array of shape (4,)
            Body → world rotation as (x, y, z, w) (the ROS / ``/davs/viewpoint`` order).
        """
        x, y, z, w = np.asarray(quat_xyzw, dtype=float) / np.linalg.norm(quat_xyzw)
        r_world_body = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        r_world_cam = r_world_body @ ROS_BODY_TO_OPTICAL
        return cls._from_rotation(r_world_cam, np.asarray(position, float), width, height,
                                  hfov_deg, dtype)  # fmt: skip

    @classmethod
    def _from_rotation(cls, r_world_cam, eye, width, height, hfov_deg, dtype) -> Camera:
        view = np.eye(4)
        view[:3, :3] = r_world_cam.T
        view[:3, 3] = -r_world_cam.T @ eye
        return cls(
            **cls.pinhole(width, height, hfov_deg=hfov_deg),
            width=width,
            height=height,
            world_to_camera=torch.as_tensor(view, dtype=dtype),
        )
