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

One iteration (:meth:`PoseRefiner.step`) renders at the current pose, evaluates
the loss and its image gradients in one pass (``_loss``; the torch expression is
:func:`tracking_loss_torch`) and back-propagates through the renderer to the
4 × 4 pose V only. τ is 0 at every render (folded in and reset after each step),
so the rest of the chain rule through exp(τ^)·V is written out on 16 numbers:
with G = ∂L/∂(exp(τ^)·V), the twist matrix's gradient B is the upper-right block
of exp([[0, G·Vᵀ], [0, 0]]) (torch's backward of ``matrix_exp`` at 0; B = G·Vᵀ
up to that polynomial's rounding), ∂L/∂ρ = B[:3, 3] and ∂L/∂φ =
(B₂₁ − B₁₂, B₀₂ − B₂₀, B₁₀ − B₀₁). Adam's update (``torch.optim.Adam``'s formulas,
op for op) and the fold follow, with no autograd graph or optimiser object.
The arithmetic is kept the same as the loop with ``se3_exp`` in the graph and
``torch.optim.Adam`` on purpose: a float32 tracking run moves by ~1e-4–1e-3 m
when its start moves by one rounding step (Adam normalises the late, tiny
gradients), so a change of rounding anywhere in the loop would change the
estimates at that level. (Scripted runs, float32 and float64, with and without
depth, and a SLAM sequence gave bit-identical poses before and after; the tests
hold the two loops to 1e-6 over 12 steps.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

from ._camera import Camera
from ._cpu import fixed_map_constants
from ._gaussians import GaussianMap
from ._loss import TrackingTarget, tracking_loss
from .config import TrackingConfig
from .render import render

__all__ = [
    "se3_exp",
    "constant_velocity_prior",
    "photometric_loss",
    "tracking_loss_torch",
    "PoseRefiner",
    "TrackResult",
    "track_frame",
]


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


def tracking_loss_torch(
    rgb: Tensor,
    depth: Tensor,
    alpha: Tensor,
    image: Tensor,
    *,
    rgb_boundary: float,
    depth_prior: Tensor | None = None,
    depth_weight: float = 0.0,
) -> Tensor:
    """MonoGS's tracking loss in torch: the readable reference of ``_loss.tracking_loss``.

    (1 − λ)·:func:`photometric_loss` + λ·mean over known depth (``depth_prior`` > 0)
    of |depth − depth_prior| when a prior is given and λ = ``depth_weight`` > 0;
    otherwise the photometric loss alone (MonoGS ``get_loss_tracking_rgbd``).
    """
    loss = photometric_loss(rgb, alpha, image, rgb_boundary=rgb_boundary)
    if depth_prior is not None and depth_weight > 0:
        known = depth_prior > 0
        err = (depth - depth_prior.to(depth.dtype)).abs()[known]
        depth_term = err.mean() if err.numel() else err.sum()
        loss = (1 - depth_weight) * loss + depth_weight * depth_term
    return loss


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


# flat indices into the 8 × 8 exp([[0, g], [0, 0]]) (its block g at columns 4–7) of the entries
# ∂L/∂(ρ, φ) add, and of those ∂L/∂φ subtracts (the −φₖ entries of φ×)
_GRAD_PLUS = torch.tensor([7, 15, 23, 21, 6, 12])  # (0,3) (1,3) (2,3) (2,1) (0,2) (1,0)
_GRAD_MINUS = torch.tensor([14, 20, 5])  # (1,2) (2,0) (0,1)
# flat indices into the 4 × 4 twist [[φ×, ρ], [0, 0]] of (ρ, φ, −φ)
_TWIST_AT = torch.tensor([3, 7, 11, 9, 2, 4, 6, 8, 1])


class PoseRefiner:
    """One frame's photometric pose refinement, one Adam iteration per :meth:`step`.

    The frame's constants (the detached map, the loss's mask and targets) are
    built once here; each step renders at the current pose, differentiates the
    loss to the pose only, takes one Adam step on the twist τ = (ρ, φ) and folds
    it in (see the module docstring). Adam is ``torch.optim.Adam``'s update
    (β = (0.9, 0.999), ε = 1e-8; learning rate ``lr_translation`` for ρ,
    ``lr_rotation`` for φ) in the same tensor operations, without the optimiser.

    Parameters
    ----------
    gmap, image, camera, depth, config
        As for :func:`track_frame`.
    backend : {"cpu", "torch"}, default="cpu"
        Renderer (see :func:`sim.splat.render`); the loss runs on CPU arrays, so not
        ``"gsplat"``.

    Attributes
    ----------
    iterations : int
        Steps taken.
    loss : float
        Loss at the last step's render (nan before the first step).
    """

    _BETAS = (0.9, 0.999)
    _EPS = 1e-8

    def __init__(
        self,
        gmap: GaussianMap,
        image: Tensor,
        camera: Camera,
        *,
        depth: Tensor | None = None,
        config: TrackingConfig | None = None,
        backend: Literal["cpu", "torch"] = "cpu",
    ) -> None:
        cfg = config or TrackingConfig()
        if image.shape != (camera.height, camera.width, 3):
            raise ValueError(
                f"image must be ({camera.height}, {camera.width}, 3), got {tuple(image.shape)}"
            )
        if backend not in ("cpu", "torch"):
            raise ValueError(f"backend must be 'cpu' or 'torch', got {backend!r}")
        self._map = gmap.detached()
        dtype = self._map.means.dtype
        self._camera = camera
        # the default backend is left to ``render`` (benchmarks/bench_slam.py swaps the module's
        # ``render`` for one bound to a backend)
        self._render_kw = {} if backend == "cpu" else {"backend": backend}
        if backend == "cpu":  # the map is fixed for the frame: its Σ and opacity terms once
            self._render_kw["constants"] = fixed_map_constants(self._map)
        self._target = TrackingTarget.build(
            image, rgb_boundary=cfg.rgb_boundary, dtype=dtype, depth=depth,
            depth_weight=cfg.depth_weight,
        )  # fmt: skip
        self._pose = camera.world_to_camera.detach().to(dtype).clone()
        # per part (ρ, φ): learning rate, Adam's moments
        self._lr = (cfg.lr_translation, cfg.lr_rotation)
        self._moments = [(torch.zeros(3, dtype=dtype), torch.zeros(3, dtype=dtype)) for _ in "ρφ"]
        # matrix_exp's backward at τ^ = 0 exponentiates [[0, g], [0, 0]]
        self._meta = torch.zeros(8, 8, dtype=dtype)
        self._twist = torch.zeros(4, 4, dtype=dtype)
        self.iterations = 0
        self.loss = float("nan")

    @property
    def world_to_camera(self) -> Tensor:
        """The current pose, shape (4, 4), in the map's dtype."""
        return self._pose.clone()

    def step(self) -> float:
        """One iteration; returns the norm of the twist folded in (m, rad)."""
        view = self._pose.clone().requires_grad_(True)
        out = render(self._map, self._camera.with_pose(view), **self._render_kw)
        loss = tracking_loss(out.rgb, out.depth, out.alpha, self._target)
        (g_view,) = torch.autograd.grad(loss, [view])
        self.loss = float(loss.detach())
        self.iterations += 1
        with torch.no_grad():
            g = self._twist_gradient(g_view)
            rho, phi = self._adam(0, g[:3]), self._adam(1, g[3:])
            update = torch.cat([rho, phi])
            self._pose = self._exp(rho, phi) @ self._pose
        return float(update.norm())

    def _twist_gradient(self, g_view: Tensor) -> Tensor:
        """∂L/∂(ρ, φ) at τ = 0, shape (6,): autograd's result through ``se3_exp(ρ, φ) @ V``."""
        self._meta[:4, 4:] = g_view @ self._pose.T  # mm backward: ∂L/∂exp(τ^)
        e = torch.linalg.matrix_exp(self._meta).view(-1)  # matrix_exp backward at τ^ = 0
        grad = e[_GRAD_PLUS]
        grad[3:] -= e[_GRAD_MINUS]
        return grad

    def _adam(self, k: int, grad: Tensor) -> Tensor:
        """Part ``k``'s parameter after one Adam step from 0 (``torch.optim.adam._single_tensor_adam``)."""
        b1, b2 = self._BETAS
        exp_avg, exp_avg_sq = self._moments[k]
        exp_avg.lerp_(grad, 1 - b1)
        exp_avg_sq.mul_(b2).addcmul_(grad, grad, value=1 - b2)
        step = float(self.iterations)
        step_size = self._lr[k] / (1 - b1**step)
        denom = (exp_avg_sq.sqrt() / (1 - b2**step) ** 0.5).add_(self._EPS)
        return torch.zeros_like(grad).addcdiv_(exp_avg, denom, value=-step_size)

    def _exp(self, rho: Tensor, phi: Tensor) -> Tensor:
        """:func:`se3_exp` (the same matrix exponential of the same matrix), built without ``stack``."""
        self._twist.view(-1)[_TWIST_AT] = torch.cat([rho, phi, -phi])
        return torch.linalg.matrix_exp(self._twist)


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
    refiner = PoseRefiner(gmap, image, camera, depth=depth, config=cfg)
    while refiner.iterations < cfg.iterations:
        if refiner.step() < cfg.converged:
            break
    return TrackResult(
        world_to_camera=refiner.world_to_camera, iterations=refiner.iterations, loss=refiner.loss
    )
