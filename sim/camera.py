"""The ROV's forward camera (paper III-C's RGB stream): MuJoCo render, depth buffer, water.

:class:`RovCamera` renders the facility from the camera ``rov_camera`` that
:func:`sim.vehicle.model_xml` puts at the front of the hull, headless
(``MUJOCO_GL=egl``), and returns a :class:`CameraFrame`: RGB after the water
model, the depth buffer in metres, the intrinsics and the camera pose. The
trial loop decides when to call it (``CameraConfig.rate_hz``, 10 Hz as in
the paper) and applies the telemetry delay; a frame only carries its
capture time.

Water (simplified Jaffe–McGlamery / Akkaynak–Treibitz model, Akkaynak &
Treibitz 2018, "A revised underwater image formation model", CVPR,
doi:10.1109/CVPR.2018.00703), per colour channel c, with d the range along
the pixel's ray::

    I_c = J_c · exp(−β_c · d) + B∞_c · (1 − exp(−β_c · d))

J is the in-air render, β = ``turbidity`` × ``attenuation`` (one
coefficient for the direct and the backscatter term, the simplification the
issue allows) and B∞ the veiling light. The default coefficients are of the
order of Jerlov's coastal water type 1 (red attenuating fastest, then blue,
then green); they are stated, not fitted. Pixels with no surface within
``max_range`` see pure veiling light and have depth 0.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydantic import Field

from nirsflow.config import StrictModel

__all__ = ["CameraConfig", "Intrinsics", "CameraFrame", "RovCamera", "apply_water", "ray_range"]

logger = logging.getLogger(__name__)

CAMERA_NAME = "rov_camera"
_FACILITY_GROUP = 1  # geom group of the facility solids (sim.world.facility.mjcf_geoms)
# OpenCV camera axes (x right, y down, z forward) in MuJoCo's camera axes (x right, y up, −z forward)
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


class CameraConfig(StrictModel):
    """The ``[camera]`` section: image, rate and water.

    Attributes
    ----------
    width, height : int, default=320, 240
        px.
    hfov_deg : float, default=80.0
        Horizontal field of view, degrees. The paper does not state it; 80° is
        the in-water horizontal FOV Blue Robotics gives for the BlueROV2's
        low-light HD camera.
    rate_hz : float, default=10.0
        Frame rate (paper III-C: frames ingested at 10 Hz).
    attenuation : (3,) float, default=(0.37, 0.10, 0.13)
        β per RGB channel at ``turbidity`` 1, 1/m.
    veiling_light : (3,) float, default=(0.05, 0.30, 0.35)
        B∞ per RGB channel, in [0, 1].
    turbidity : float, default=1.0
        Multiplies ``attenuation``; 0 is clear water (no water effect).
    max_range : float, default=20.0
        Surfaces farther than this (m) are not seen (depth 0).
    """

    width: int = Field(320, ge=8)
    height: int = Field(240, ge=8)
    hfov_deg: float = Field(80.0, gt=0.0, lt=170.0)
    rate_hz: float = Field(10.0, gt=0.0)
    attenuation: tuple[float, float, float] = (0.37, 0.10, 0.13)
    veiling_light: tuple[float, float, float] = (0.05, 0.30, 0.35)
    turbidity: float = Field(1.0, ge=0.0)
    max_range: float = Field(20.0, gt=0.0)

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view of square pixels, degrees."""
        half = math.atan(math.tan(math.radians(self.hfov_deg) / 2) * self.height / self.width)
        return math.degrees(2 * half)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics, OpenCV convention (pixel centres at integers), px."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_config(cls, cfg: CameraConfig) -> Intrinsics:
        f = 0.5 * cfg.height / math.tan(math.radians(cfg.vfov_deg) / 2)
        return cls(f, f, (cfg.width - 1) / 2, (cfg.height - 1) / 2, cfg.width, cfg.height)

    def matrix(self) -> np.ndarray:
        """K, shape (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CameraFrame:
    """One camera frame.

    Attributes
    ----------
    rgb : ndarray of shape (H, W, 3), uint8
        Colour after the water model.
    depth : ndarray of shape (H, W), float32, or None
        Depth along the optical axis, m; 0 where nothing is within range
        (None: a screen frame, ``RovCamera.render(..., depth=False)``).
    time_ns : int
        Capture time (trial clock), ns.
    intrinsics : Intrinsics
    T_world_cam : ndarray of shape (4, 4), float64
        Camera → world transform, OpenCV camera axes (x right, y down, z forward).
    """

    rgb: np.ndarray
    depth: np.ndarray | None
    time_ns: int
    intrinsics: Intrinsics
    T_world_cam: np.ndarray

    def splat_camera(self, T_world_cam: np.ndarray | None = None, *, dtype=None):
        """This frame's camera as a :class:`sim.splat.Camera` (optionally at another pose)."""
        import torch

        from sim.splat import Camera

        pose = self.T_world_cam if T_world_cam is None else np.asarray(T_world_cam, float)
        k = self.intrinsics
        return Camera(k.fx, k.fy, k.cx, k.cy, k.width, k.height,
                      torch.as_tensor(np.linalg.inv(pose), dtype=dtype or torch.float32))  # fmt: skip


def ray_range(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Range along each pixel's ray, m, from depth along the optical axis (H, W)."""
    k = intrinsics
    u = (np.arange(k.width) - k.cx) / k.fx
    v = (np.arange(k.height) - k.cy) / k.fy
    return depth * np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2)


def apply_water(rgb: np.ndarray, range_m: np.ndarray, config: CameraConfig) -> np.ndarray:
    """I = J·e^{−βd} + B∞·(1 − e^{−βd}) per channel (module docstring); uint8 in, uint8 out.

    Parameters
    ----------
    rgb : ndarray of shape (H, W, 3), uint8
        J, the in-air render.
    range_m : ndarray of shape (H, W)
        d, m; ``inf`` where no surface is seen (pure veiling light).
    config : CameraConfig
    """
    beta = config.turbidity * np.asarray(config.attenuation, dtype=np.float32)
    b_inf = np.asarray(config.veiling_light, dtype=np.float32)
    d = np.asarray(range_m, dtype=np.float32)[..., None]
    finite = np.isfinite(d)
    t = np.where(finite, np.exp(-beta * np.where(finite, d, 0.0)), 0.0)  # transmission (H, W, 3)
    out = rgb.astype(np.float32) / 255.0 * t + b_inf * (1.0 - t)
    return np.clip(np.rint(out * 255.0), 0, 255).astype(np.uint8)


class RovCamera:
    """Renders what the ROV's forward camera sees at a given vehicle pose.

    Parameters
    ----------
    facility : sim.world.Facility
        Its textured solids are what the camera sees (the hull is hidden).
    config : CameraConfig, optional
    vehicle_config : sim.vehicle.config.VehicleConfig, optional
        Hull size (where the camera sits); default the vehicle's defaults.

    Notes
    -----
    The camera owns a kinematic copy of the vehicle's MuJoCo model, so
    rendering never touches the physics state. Call :meth:`close` (or use it
    as a context manager) to free the OpenGL context.
    """

    def __init__(self, facility, config: CameraConfig | None = None, *, vehicle_config=None):
        from sim.vehicle import VehicleConfig, model_xml

        self.config = CameraConfig() if config is None else config
        vcfg = VehicleConfig() if vehicle_config is None else vehicle_config
        self.model = mujoco.MjModel.from_xml_string(model_xml(facility, vcfg))
        cam = self.model.camera(CAMERA_NAME).id
        self.model.cam_fovy[cam] = self.config.vfov_deg
        self.model.vis.map.zfar = max(self.config.max_range * 1.5 / self.model.stat.extent, 1.0)
        self.data = mujoco.MjData(self.model)
        self.intrinsics = Intrinsics.from_config(self.config)
        self._cam = cam
        self._option = mujoco.MjvOption()
        self._option.geomgroup[:] = 0
        self._option.geomgroup[_FACILITY_GROUP] = 1
        self._renderer = mujoco.Renderer(self.model, self.config.height, self.config.width)

    def __enter__(self) -> RovCamera:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Free the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def pose(self, position, quat_xyzw) -> np.ndarray:
        """Camera → world (OpenCV axes), shape (4, 4), of the vehicle body at this pose."""
        self._place(position, quat_xyzw)
        return self._camera_pose()

    def _place(self, position, quat_xyzw) -> None:
        x, y, z, w = np.asarray(quat_xyzw, dtype=float)
        self.data.qpos[:3] = np.asarray(position, dtype=float)
        self.data.qpos[3:7] = np.array([w, x, y, z]) / math.sqrt(w * w + x * x + y * y + z * z)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def _camera_pose(self) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, :3] = self.data.cam_xmat[self._cam].reshape(3, 3) @ _MJ_TO_CV
        pose[:3, 3] = self.data.cam_xpos[self._cam]
        return pose

    def render(self, position, quat_xyzw, time_ns: int = 0, *, depth: bool = True) -> CameraFrame:
        """The frame at vehicle body pose ``position`` (3,) m, ``quat_xyzw`` (4,) (ROS body).

        Parameters
        ----------
        position, quat_xyzw
            The vehicle body's pose.
        time_ns : int, default=0
        depth : bool, default=True
            True: two passes, the colour and MuJoCo's segmentation-mode depth
            render (the accurate depth that mapping and tracking read).
            False: a screen frame, one pass — colour and the same pass's
            z-buffer read back in one ``mjr_readPixels``; the water model
            uses that z-buffer (about 0.2 % shorter than the depth pass's
            in the open, either side on antialiased silhouette edges: the
            colour within 2/255 on ~98 % of pixels) and ``frame.depth`` is None.
            About half the cost (benchmarks/bench_camera.py).

        Returns
        -------
        CameraFrame
        """
        if self._renderer is None:
            raise RuntimeError("RovCamera is closed")
        self._place(position, quat_xyzw)
        if depth:
            rgb, z = self._colour_then_depth_pass()
        else:
            rgb, z = self._one_pass()
        rng_m = ray_range(z, self.intrinsics)
        seen = rng_m <= self.config.max_range
        rgb = apply_water(rgb, np.where(seen, rng_m, np.inf), self.config)
        depth_m = np.where(seen, z, 0.0).astype(np.float32) if depth else None
        return CameraFrame(rgb=rgb, depth=depth_m, time_ns=int(time_ns),
                           intrinsics=self.intrinsics, T_world_cam=self._camera_pose())  # fmt: skip

    def _colour_then_depth_pass(self) -> tuple[np.ndarray, np.ndarray]:
        r = self._renderer
        r.update_scene(self.data, camera=self._cam, scene_option=self._option)
        rgb = r.render()
        r.enable_depth_rendering()
        try:
            r.update_scene(self.data, camera=self._cam, scene_option=self._option)
            z = r.render().astype(np.float32)
        finally:
            r.disable_depth_rendering()
        return rgb, z

    def _one_pass(self) -> tuple[np.ndarray, np.ndarray]:
        """Colour and z-buffer of one ``mjr_render`` in one ``mjr_readPixels``.

        The z-buffer → metric depth inversion is mujoco.Renderer's (reverse-Z
        perspective, float32 frustum coefficients, float64 division; MuJoCo
        4.x ``rendering/classic/renderer.py``), done here because the
        Renderer reads colour and depth only in separate passes.
        """
        r = self._renderer
        r.update_scene(self.data, camera=self._cam, scene_option=self._option)
        ctx, rect = r._mjr_context, r._rect  # mujoco.Renderer's GL objects (no public accessor)
        if r._gl_context:
            r._gl_context.make_current()
        mujoco.mjr_render(rect, r.scene, ctx)
        h, w = self.config.height, self.config.width
        rgb = np.empty((h, w, 3), np.uint8)
        zbuf = np.empty((h, w), np.float32)
        mujoco.mjr_readPixels(rgb, zbuf, rect, ctx)
        extent = self.model.stat.extent
        znear = np.float32(self.model.vis.map.znear * extent)
        zfar = np.float32(self.model.vis.map.zfar * extent)
        c = np.float32(-0.5) * (-(zfar + znear) / (zfar - znear)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * zfar * znear) / (zfar - znear))
        z = (d / (zbuf.astype(np.float64) + c)).astype(np.float32)
        if r._gl_context:  # EGL/OSMesa/GLFW images come bottom-up
            rgb, z = np.ascontiguousarray(rgb[::-1]), np.ascontiguousarray(z[::-1])
        return rgb, z
