"""EWA projection of 3D Gaussians to image-plane Gaussians (III-C).

Zwicker et al. 2002, "EWA Splatting", IEEE TVCG 8(3),
doi:10.1109/TVCG.2002.1021576, with the choices of the 3DGS reference
rasteriser (graphdeco-inria/diff-gaussian-rasterization, ``computeCov2D``,
``preprocessCUDA``):

1. t = R·μ + t_cam (camera frame); cull z ≤ 0.2 m.
2. J = [[fx/z, 0, −fx·x/z²], [0, fy/z, −fy·y/z²]] with x/z, y/z clamped to
   ±1.3·tan(fov/2) (the tangents of the half fields of view W/(2fx), H/(2fy)).
3. Σ' = J·R·Σ·Rᵀ·Jᵀ + 0.3·I (a low-pass filter of ~one pixel).
4. Conic = Σ'⁻¹; radius = ceil(3·√λmax) with λmax = m + √max(0.1, m² − det),
   m = trace/2; cull Gaussians whose square of that radius misses the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ._camera import Camera

__all__ = ["Projection", "project_gaussians", "NEAR_PLANE", "LOW_PASS", "FOV_CLAMP"]

NEAR_PLANE = 0.2  # m
LOW_PASS = 0.3  # px², added to the 2D covariance's diagonal
FOV_CLAMP = 1.3  # factor on tan(fov/2)


@dataclass(frozen=True)
class Projection:
    """Image-plane Gaussians of one camera.

    Attributes
    ----------
    means2d : Tensor of shape (N, 2)
        (u, v) of the projected mean, px.
    conics : Tensor of shape (N, 3)
        (a, b, c) of Σ'⁻¹ = [[a, b], [b, c]], px⁻².
    depths : Tensor of shape (N,)
        z of the mean in the camera frame, m.
    radii : Tensor of shape (N,)
        Integer screen radius ceil(3·√λmax), px; 0 where culled.
    visible : Tensor of shape (N,)
        bool, not culled.
    compensations : Tensor of shape (N,)
        √(det Σ'₀ / det Σ'), Σ'₀ before the low-pass term: the opacity factor of
        the "antialiased" mode (Mip-Splatting, Yu et al. CVPR 2024; gsplat).
    """

    means2d: Tensor  # (N, 2)
    conics: Tensor  # (N, 3)
    depths: Tensor  # (N,)
    radii: Tensor  # (N,)
    visible: Tensor  # (N,)
    compensations: Tensor  # (N,)


def project_gaussians(means: Tensor, covs: Tensor, camera: Camera) -> Projection:
    """Project N world-frame Gaussians into ``camera`` (differentiable in means, covs and pose).

    Parameters
    ----------
    means : Tensor of shape (N, 3)
        μ, m.
    covs : Tensor of shape (N, 3, 3)
        Σ, m².
    camera : Camera

    Returns
    -------
    Projection
    """
    if means.ndim != 2 or means.shape[1] != 3:
        raise ValueError(f"means must be (N, 3), got {tuple(means.shape)}")
    if covs.shape != (means.shape[0], 3, 3):
        raise ValueError(f"covs must be ({means.shape[0]}, 3, 3), got {tuple(covs.shape)}")
    view = camera.world_to_camera.to(means.dtype)
    rot, trans = view[:3, :3], view[:3, 3]
    p_cam = means @ rot.T + trans  # (N, 3)
    z = p_cam[:, 2]
    in_front = z > NEAR_PLANE
    z_safe = torch.where(in_front, z, torch.ones_like(z))  # keeps culled gradients finite
    x, y = p_cam[:, 0], p_cam[:, 1]

    lim_x = FOV_CLAMP * camera.width / (2 * camera.fx)
    lim_y = FOV_CLAMP * camera.height / (2 * camera.fy)
    tx = (x / z_safe).clamp(-lim_x, lim_x)
    ty = (y / z_safe).clamp(-lim_y, lim_y)
    zeros = torch.zeros_like(z)
    jac = torch.stack(
        [
            torch.stack([camera.fx / z_safe, zeros, -camera.fx * tx / z_safe], dim=-1),
            torch.stack([zeros, camera.fy / z_safe, -camera.fy * ty / z_safe], dim=-1),
        ],
        dim=-2,
    )  # (N, 2, 3)
    m = jac @ rot  # (N, 2, 3)
    cov2d = m @ covs @ m.transpose(-1, -2)  # (N, 2, 2)
    a = cov2d[:, 0, 0] + LOW_PASS
    b = cov2d[:, 0, 1]
    c = cov2d[:, 1, 1] + LOW_PASS
    det = a * c - b * b
    det_ok = det > 0
    det_safe = torch.where(det_ok, det, torch.ones_like(det))
    conics = torch.stack([c / det_safe, -b / det_safe, a / det_safe], dim=-1)
    det_0 = cov2d[:, 0, 0] * cov2d[:, 1, 1] - b * b
    compensations = torch.sqrt((det_0 / det_safe).clamp_min(0.0) + 1e-30)

    u = camera.fx * x / z_safe + camera.cx
    v = camera.fy * y / z_safe + camera.cy
    means2d = torch.stack([u, v], dim=-1)

    with torch.no_grad():
        mid = 0.5 * (a + c)
        lam_max = mid + torch.sqrt(torch.clamp(mid * mid - det, min=0.1))
        radii = torch.ceil(3.0 * torch.sqrt(lam_max)).to(torch.int64)
        on_screen = (
            (u + radii > -0.5)
            & (u - radii < camera.width - 0.5)
            & (v + radii > -0.5)
            & (v - radii < camera.height - 0.5)
        )
        visible = in_front & det_ok & (radii > 0) & on_screen
        radii = torch.where(visible, radii, torch.zeros_like(radii))
    return Projection(
        means2d=means2d,
        conics=conics,
        depths=z,
        radii=radii,
        visible=visible,
        compensations=compensations,
    )
