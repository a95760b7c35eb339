"""Camera tracking against the Gaussian map (III-C, MonoGS frontend).

Matsuki et al. 2024, "Gaussian Splatting SLAM", CVPR,
doi:10.1109/CVPR52733.2024.01708, §3.2 (muskie82/MonoGS
``slam_frontend.tracking`` and ``utils/pose_utils.update_pose``):

1. Prior: constant velocity, V̂ₖ = Vₖ₋₁ · Vₖ₋₂⁻¹ · Vₖ₋₁ (world → camera).
2. Refinement: Adam over a twist τ = (ρ, φ) ∈ se(3) applied on the left,
   V = exp(τ^) · V̂, minimising the opacity-weighted L1 photometric error
   mean(α · |render(V) − I|) over pixels brighter than a boundary threshold;
   after every step τ is folded into V and reset to 0 (Adam keeps its
   moments), until |Δτ| < 1e-4 or the iteration cap.

MonoGS also fits an affine exposure per frame; the simulated camera has a
fixed exposure, so that term is left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ._camera import Camera
from ._gaussians import GaussianMap
from .config import TrackingConfig
from .render import render

__all__ = ["se3_exp", "constant_velocity_prior", "photometric_loss", "TrackResult", "track_frame"]


def se3_exp(rho: Tensor, phi: Tensor) -> Tensor:
    """exp of the twist (ρ translation part, φ rotation part), shape (4, 4).

    Computed as the matrix exponential of [[φ×, ρ], [0, 0]], differentiable.
    """
    if rho.shape != (3,) or phi.shape != (3,):
        raise ValueError(f"rho and phi must be (3,), got {tuple(rho.shape)}, {tuple(phi.shape)}")
    z = torch.zeros((), dtype=phi.dtype)
    twist = torch.stack(
        [
            torch.stack([z, -phi[2], phi[1], rho[0]]),
            torch.stack([phi[2], z, -phi[0], rho[1]]),
            torch.stack([-phi[1], phi[0], z, rho[2]]),
            torch.stack([z, z, z, z]),
        ]
    )
    return torch.linalg.matrix_exp(twist)


def constant_velocity_prior(previous: Tensor, before_previous: Tensor) -> Tensor:
    """V̂ₖ = Vₖ₋₁·Vₖ₋₂⁻¹·Vₖ₋₁ for world → camera matrices of shape (4, 4)."""
    if previous.shape != (4, 4) or before_previous.shape != (4, 4):
        raise ValueError(
            f"poses must be (4, 4), got {tuple(previous.shape)}, {tuple(before_previous.shape)}"
        )
    return previous @ torch.linalg.inv(before_previous) @ previous


def photometric_loss(rgb: Tensor, alpha: Tensor, target: Tensor, *, rgb_boundary: float) -> Tensor:
    """mean(α·|rgb − target|) over pixels whose target intensity exceeds ``rgb_boundary``.

    Parameters
    ----------
    rgb : Tensor of shape (H, W, 3)
    alpha : Tensor of shape (H, W)
    target : Tensor of shape (H, W, 3)
    """
    if rgb.shape != target.shape or alpha.shape != rgb.shape[:2]:
        raise ValueError(
            f"rgb {tuple(rgb.shape)}, alpha {tuple(alpha.shape)} and target "
            f"{tuple(target.shape)} must be (H, W, 3), (H, W), (H, W, 3)"
        )
    mask = (target.mean(-1) > rgb_boundary).to(rgb.dtype)  # (H, W)
    err = (alpha * mask)[..., None] * (rgb - target).abs()
    return err.sum() / (3 * mask.sum().clamp_min(1.0))


@dataclass(frozen=True)
class TrackResult:
    """Outcome of :func:`track_frame`.

    Attributes
    ----------
    world_to_camera : Tensor of shape (4, 4)
        Refined pose.
    iterations : int
        Adam steps taken.
    loss : float
        Photometric loss at the refined pose's last evaluation.
    """

    world_to_camera: Tensor  # (4, 4)
    iterations: int
    loss: float


def track_frame(
    gmap: GaussianMap,
    image: Tensor,
    camera: Camera,
    *,
    depth: Tensor | None = None,
    config: TrackingConfig | None = None,
) -> TrackResult:
    """Refine ``camera``'s pose so that the map's render matches ``image``.

    With a ``depth`` prior the loss is MonoGS's RGB-D tracking loss,
    (1 − λ)·photometric + λ·mean over known depth of |D_render − D|
    (λ = ``config.depth_weight``; MonoGS ``get_loss_tracking_rgbd``, α = 0.95).

    Parameters
    ----------
    gmap : GaussianMap
        Held fixed (detached here).
    image : Tensor of shape (H, W, 3)
        Observed frame, RGB in [0, 1].
    camera : Camera
        Intrinsics and the initial pose (e.g. :func:`constant_velocity_prior`).
    depth : Tensor of shape (H, W), optional
        Depth prior, m; 0 where unknown.
    config : TrackingConfig, optional

    Returns
    -------
    TrackResult
    """
    cfg = config or TrackingConfig()
    if image.shape != (camera.height, camera.width, 3):
        raise ValueError(
            f"image must be ({camera.height}, {camera.width}, 3), got {tuple(image.shape)}"
        )
    fixed = gmap.detached()
    dtype = fixed.means.dtype
    pose = camera.world_to_camera.detach().to(dtype).clone()
    rho = torch.zeros(3, dtype=dtype, requires_grad=True)
    phi = torch.zeros(3, dtype=dtype, requires_grad=True)
    opt = torch.optim.Adam(
        [{"params": [rho], "lr": cfg.lr_translation}, {"params": [phi], "lr": cfg.lr_rotation}]
    )
    loss_value = float("nan")
    steps = 0
    while steps < cfg.iterations:
        steps += 1
        opt.zero_grad()
        out = render(fixed, camera.with_pose(se3_exp(rho, phi) @ pose))
        loss = photometric_loss(out.rgb, out.alpha, image, rgb_boundary=cfg.rgb_boundary)
        if depth is not None and cfg.depth_weight > 0:
            known = depth > 0
            err = (out.depth - depth.to(dtype)).abs()[known]
            depth_term = err.mean() if err.numel() else err.sum()
            loss = (1 - cfg.depth_weight) * loss + cfg.depth_weight * depth_term
        loss.backward()
        opt.step()
        loss_value = float(loss.detach())
        with torch.no_grad():
            update = torch.cat([rho, phi])
            pose = se3_exp(rho, phi) @ pose
            rho.zero_()
            phi.zero_()
        if float(update.norm()) < cfg.converged:
            break
    return TrackResult(world_to_camera=pose, iterations=steps, loss=loss_value)
