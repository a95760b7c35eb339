"""Slow, obviously-correct 3DGS renderer: the check on ``render``.

No tiles, no sorting tricks, no closed forms: one Gaussian at a time in depth
order, every pixel at once, following the loop of the 3DGS reference kernel
(graphdeco-inria/diff-gaussian-rasterization, ``renderCUDA``) line by line.
The projection Jacobian comes from autograd of the pinhole map
π(x, y, z) = (fx·x/z + cx, fy·y/z + cy) instead of a hand-written formula.

Its footprint rule is the fast renderer's by definition: Gaussian i may touch
pixel p only if p's 16 × 16 tile meets the square |p − μ'|∞ ≤ radius. Test
sizes only (N of a few dozen, images of a few thousand pixels).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ._camera import Camera
from ._gaussians import GaussianMap, quat_to_rotmat
from ._sh import sh_to_colour

__all__ = ["render_reference"]


def _pinhole(p: Tensor, camera: Camera) -> Tensor:
    return torch.stack([camera.fx * p[0] / p[2] + camera.cx, camera.fy * p[1] / p[2] + camera.cy])


def render_reference(
    gmap: GaussianMap,
    camera: Camera,
    *,
    background: Tensor | None = None,
    mode: str = "classic",
) -> tuple[Tensor, Tensor, Tensor]:
    """Render like :func:`sim.splat.render` (same ``mode`` values).

    Returns rgb (H, W, 3), depth (H, W), alpha (H, W).
    """
    dtype = gmap.means.dtype
    bg = torch.zeros(3, dtype=dtype) if background is None else background.to(dtype)
    h, w = camera.height, camera.width
    view = camera.world_to_camera.to(dtype)
    rot_cam, t_cam = view[:3, :3], view[:3, 3]
    centre = -(rot_cam.T @ t_cam)
    lim = (1.3 * w / (2 * camera.fx), 1.3 * h / (2 * camera.fy))

    vv, uu = torch.meshgrid(torch.arange(h, dtype=dtype), torch.arange(w, dtype=dtype),
                            indexing="ij")  # fmt: skip
    pix_tile_x, pix_tile_y = (uu // 16).long(), (vv // 16).long()

    splats = []  # (depth, mean2d, conic, radius, colour, opacity) of each kept Gaussian
    for i in range(len(gmap)):
        p = rot_cam @ gmap.means[i] + t_cam
        if p[2].detach() <= 0.2:
            continue
        # Σ = R S S Rᵀ, written out
        r = quat_to_rotmat(gmap.quats[i : i + 1])[0]
        s = torch.diag(torch.exp(gmap.log_scales[i]))
        sigma = r @ s @ s @ r.T
        # J of the pinhole map at the point pulled back inside 1.3 × the field of view
        pz = p[2]
        p_clamped = torch.stack(
            [(p[0] / pz).clamp(-lim[0], lim[0]) * pz, (p[1] / pz).clamp(-lim[1], lim[1]) * pz, pz]
        )
        jac = torch.autograd.functional.jacobian(
            lambda q: _pinhole(q, camera), p_clamped, create_graph=torch.is_grad_enabled()
        )  # (2, 3)
        cov2d_0 = jac @ rot_cam @ sigma @ rot_cam.T @ jac.T
        cov2d = cov2d_0 + 0.3 * torch.eye(2, dtype=dtype)
        det = torch.linalg.det(cov2d)
        if det.detach() <= 0:
            continue
        conic = torch.linalg.inv(cov2d)
        mid = 0.5 * (cov2d[0, 0] + cov2d[1, 1])
        lam = float(mid.detach()) + math.sqrt(max(0.1, float((mid * mid - det).detach())))
        radius = math.ceil(3.0 * math.sqrt(lam))
        colour = sh_to_colour(gmap.sh[i : i + 1], (gmap.means[i] - centre)[None])[0]
        opacity = gmap.opacities[i]
        if mode == "antialiased":
            opacity = opacity * torch.sqrt(torch.linalg.det(cov2d_0) / det)
        splats.append((float(pz.detach()), _pinhole(p, camera), conic, radius, colour, opacity, pz))
    splats.sort(key=lambda s: s[0])

    rgb = torch.zeros(h, w, 3, dtype=dtype)
    depth = torch.zeros(h, w, dtype=dtype)
    big_t = torch.ones(h, w, dtype=dtype)
    done = torch.zeros(h, w, dtype=torch.bool)
    for _, mean2d, conic, radius, colour, opacity, z in splats:
        u, v = (float(c) for c in mean2d.detach())
        first_x, last_x = max(math.ceil(u - radius), 0), min(math.floor(u + radius), w - 1)
        first_y, last_y = max(math.ceil(v - radius), 0), min(math.floor(v + radius), h - 1)
        if first_x > last_x or first_y > last_y:
            continue
        in_footprint = (
            (pix_tile_x >= first_x // 16) & (pix_tile_x <= last_x // 16)
            & (pix_tile_y >= first_y // 16) & (pix_tile_y <= last_y // 16)
        )  # fmt: skip
        dx, dy = mean2d[0] - uu, mean2d[1] - vv
        power = -0.5 * (conic[0, 0] * dx * dx + conic[1, 1] * dy * dy) - conic[0, 1] * dx * dy
        alpha = torch.clamp(opacity * torch.exp(power), max=0.99)
        blends = in_footprint & (power <= 0) & (alpha >= 1.0 / 255.0) & ~done
        test_t = big_t * (1.0 - alpha)
        stops = blends & (test_t < 1e-4)
        done = done | stops
        blends = blends & ~stops
        weight = torch.where(blends, alpha * big_t, 0.0)
        rgb = rgb + weight[..., None] * colour
        depth = depth + weight * z
        big_t = torch.where(blends, test_t, big_t)
    rgb = rgb + big_t[..., None] * bg
    return rgb, depth, 1.0 - big_t
