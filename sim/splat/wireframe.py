"""The exocentric frame: the map's render with the ROV's box as a wireframe (III-C).

The paper's exocentric view shows the vehicle's bounding box as a
golden-yellow wireframe over the 3DGS render. The box is given by its 8
corners, indexed so that corner i and corner j share an edge exactly when i
and j differ in one bit (any assignment of the 3 bits to the box's axes,
e.g. ``trimesh.creation.box().vertices``, or itertools.product of ±half
extents). Edges are clipped at the near plane, projected with the render's
pinhole model, and drawn 1 px wide without antialiasing.
"""

from __future__ import annotations

import numpy as np
import torch

from ._camera import Camera
from ._gaussians import GaussianMap
from ._project import NEAR_PLANE
from .render import RasterizeMode, render

__all__ = ["GOLDEN_YELLOW", "BOX_EDGES", "draw_box_wireframe", "render_exocentric_frame"]

GOLDEN_YELLOW = (1.0, 0.84, 0.0)
BOX_EDGES = tuple((i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1)


def _clip_segment(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of the camera-frame segment a–b with z ≥ the near plane, or None."""
    za, zb = a[2] - NEAR_PLANE, b[2] - NEAR_PLANE
    if za < 0 and zb < 0:
        return None
    if za < 0:
        a = a + (b - a) * (za / (za - zb))
    elif zb < 0:
        b = b + (a - b) * (zb / (zb - za))
    return a, b


def draw_box_wireframe(
    image: np.ndarray,
    box_corners_world: np.ndarray,
    camera: Camera,
    *,
    colour: tuple[float, float, float] = GOLDEN_YELLOW,
) -> np.ndarray:
    """A copy of ``image`` with the 12 edges of the box drawn in ``colour``.

    Parameters
    ----------
    image : ndarray of shape (H, W, 3)
        float RGB in [0, 1].
    box_corners_world : ndarray of shape (8, 3)
        m; see the module docstring for the corner order.
    camera : Camera
    colour : (3,) float, default=(1.0, 0.84, 0.0)

    Returns
    -------
    ndarray of shape (H, W, 3), float32
    """
    img = np.array(image, dtype=np.float32)  # copy
    h, w = camera.height, camera.width
    corners = np.asarray(box_corners_world, dtype=float)
    if img.shape != (h, w, 3):
        raise ValueError(f"image must be ({h}, {w}, 3), got {img.shape}")
    if corners.shape != (8, 3):
        raise ValueError(f"box_corners_world must be (8, 3), got {corners.shape}")
    view = camera.world_to_camera.detach().double().numpy()
    cam = corners @ view[:3, :3].T + view[:3, 3]  # (8, 3)
    k = np.array([[camera.fx, 0, camera.cx], [0, camera.fy, camera.cy]])
    for i, j in BOX_EDGES:
        seg = _clip_segment(cam[i], cam[j])
        if seg is None:
            continue
        ends = np.stack([k @ (p / p[2]) for p in seg])  # (2, 2) pixel coordinates
        steps = int(min(np.ceil(np.abs(ends[1] - ends[0]).max()), 4 * (h + w))) + 1
        t = np.linspace(0.0, 1.0, steps + 1)[:, None]
        pts = np.rint(ends[0] + t * (ends[1] - ends[0])).astype(np.int64)
        inside = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
        img[pts[inside, 1], pts[inside, 0]] = colour
    return img


def render_exocentric_frame(
    gmap: GaussianMap,
    camera: Camera,
    box_corners_world: np.ndarray,
    *,
    background: tuple[float, float, float] = (0.0, 0.0, 0.0),
    mode: RasterizeMode = "classic",
) -> np.ndarray:
    """The exocentric frame: render, then the golden-yellow box; uint8 RGB of shape (H, W, 3).

    ``background`` is the RGB behind the map in [0, 1]; ``mode`` as in :func:`render`.
    """
    bg = torch.tensor(background, dtype=gmap.means.dtype)
    with torch.no_grad():
        out = render(gmap, camera, background=bg, mode=mode)
    rgb = out.rgb.clamp(0.0, 1.0).numpy()
    framed = draw_box_wireframe(rgb, box_corners_world, camera)
    return np.rint(framed * 255.0).astype(np.uint8)
