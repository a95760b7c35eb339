"""MonoGS's tracking loss, value and gradient in one pass (a ``torch.autograd.Function``).

The loss is the one ``tracking`` states (Matsuki et al. 2024, §3.2; MonoGS
``utils/slam_utils.get_loss_tracking_rgb`` / ``get_loss_tracking_rgbd``):

    L = (1 − λ) · Σₚ mₚ αₚ Σ_c |rgbₚc − Iₚc| / (3 · max(Σₚ mₚ, 1))
        +  λ  · mean over known depth of |Dₚ − D̂ₚ|

with mₚ = [mean_c Iₚc > rgb_boundary] and "known" = D̂ₚ > 0 (λ = 0 and no depth
sum without a depth prior). :func:`sim.splat.tracking.tracking_loss_torch` writes
the same expression in torch; this module evaluates it, and its gradient with
respect to rgb, depth and alpha, in the forward pass by numba loops over the
pixels (the gradients in a branch-free pass, the sums in another), so that a
tracking iteration runs no torch element-wise operations on the images (in
torch the loss and its backward were ~12 operations over 230 400 values at
320 × 240, the forward alone 1.8 ms CPU per iteration; each may go to torch's thread
pool, which on a busy 2-core machine costs ms); the backward hands the saved
gradients back.

The frame's constants (mask, count, target in the render's dtype, the depth
prior and its known pixels) are built once per frame (:class:`TrackingTarget`),
not once per iteration.

The gradient is the one torch's autograd gives for the torch expression, in the
same arithmetic: in float32 the per-pixel gradients are the same floats
(``s = (1 − λ) / den`` rounded as torch rounds it, then ``s · α`` and the sign of
the residual; for alpha, the three channels' ``s · |residual|`` summed in order).
The loss value sums in float64 and rounds once, so it can differ from torch's
float32 sum in the last bits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numba import njit
from torch import Tensor

from ._cpu import _numpy

__all__ = ["TrackingTarget", "tracking_loss"]


# The kernels take the images flattened (C order: rgb as p·3 + c). Gradient loops have no
# branches and no reduction, so LLVM vectorises them; the sums are separate loops that may
# reassociate (the value is reported, never differentiated: only its rounding can change).


@njit(cache=True, error_model="numpy")
def _photometric_grads(rgb, alpha, target, weight, s, g_rgb, g_alpha):
    """∂L/∂rgb and ∂L/∂α of s·Σ w·α·Σ_c|rgb − I| (w the 0/1 mask), as torch's autograd forms them.

    Per pixel: (s·(α·w))·sgn(rgb − I) and (s·|d₀| + s·|d₁| + s·|d₂|)·w, in the
    images' dtype (the scale ``s`` is of that dtype).
    """
    one = s - s + 1
    for p in range(alpha.shape[0]):
        ws = s * (alpha[p] * weight[p])
        d0 = rgb[3 * p] - target[3 * p]
        d1 = rgb[3 * p + 1] - target[3 * p + 1]
        d2 = rgb[3 * p + 2] - target[3 * p + 2]
        g_rgb[3 * p] = ws * (one * (d0 > 0) - one * (d0 < 0))
        g_rgb[3 * p + 1] = ws * (one * (d1 > 0) - one * (d1 < 0))
        g_rgb[3 * p + 2] = ws * (one * (d2 > 0) - one * (d2 < 0))
        g_alpha[p] = (s * abs(d0) + s * abs(d1) + s * abs(d2)) * weight[p]


@njit(cache=True, error_model="numpy", fastmath={"reassoc", "nsz"})
def _photometric_sum(rgb, alpha, target, weight):
    """Σ_p Σ_c (α·w)·|rgb − I| (the summands in the images' dtype), accumulated in float64."""
    total = 0.0
    for p in range(alpha.shape[0]):
        a = alpha[p] * weight[p]
        e0 = np.float64(a * abs(rgb[3 * p] - target[3 * p]))
        e1 = np.float64(a * abs(rgb[3 * p + 1] - target[3 * p + 1]))
        e2 = np.float64(a * abs(rgb[3 * p + 2] - target[3 * p + 2]))
        total += e0 + e1 + e2
    return total


@njit(cache=True, error_model="numpy")
def _depth_grads(depth, prior, known, s, g_depth):
    """∂L/∂D of s·Σ_known |D − D̂|: (s·k)·sgn(D − D̂), k the 0/1 known mask."""
    one = s - s + 1
    for p in range(depth.shape[0]):
        d = depth[p] - prior[p]
        g_depth[p] = (s * known[p]) * (one * (d > 0) - one * (d < 0))


@njit(cache=True, error_model="numpy", fastmath={"reassoc", "nsz"})
def _depth_sum(depth, prior, known):
    """Σ_known |D − D̂|, accumulated in float64."""
    total = 0.0
    for p in range(depth.shape[0]):
        if known[p] != 0:
            total += np.float64(abs(depth[p] - prior[p]))
    return total


@dataclass(frozen=True, eq=False)
class TrackingTarget:
    """A frame's constants of the tracking loss, built once per frame.

    Attributes
    ----------
    shape : tuple of int
        (H, W).
    image : numpy.ndarray of shape (H·W·3,)
        Observed RGB in the render's dtype, flattened.
    mask : numpy.ndarray of shape (H·W,)
        1 where the observed intensity (mean of RGB) exceeds the boundary, else 0,
        in the render's dtype (torch's ``mask.to(rgb.dtype)``).
    depth_prior : numpy.ndarray of shape (H·W,) or None
        D̂ in the render's dtype, m (None: no depth term).
    known : numpy.ndarray of shape (H·W,) or None
        1 where D̂ > 0, else 0, in the render's dtype.
    n_mask, n_known : int
        Pixels in ``mask`` and in ``known`` (0 without a depth term).
    depth_weight : float
        λ (0 without a depth term).
    dtype : torch.dtype
        The render's dtype.
    """

    shape: tuple[int, int]
    image: np.ndarray
    mask: np.ndarray
    depth_prior: np.ndarray | None
    known: np.ndarray | None
    n_mask: int
    n_known: int
    depth_weight: float
    dtype: torch.dtype

    @classmethod
    def build(
        cls,
        image: Tensor,
        *,
        rgb_boundary: float,
        dtype: torch.dtype,
        depth: Tensor | None = None,
        depth_weight: float = 0.0,
    ) -> TrackingTarget:
        """The constants for ``image`` (H, W, 3) and an optional depth prior (H, W), m, 0 = unknown.

        The depth term is used when ``depth`` is given and ``depth_weight`` > 0.
        The mask is computed by the torch expression it replaces (the mean in
        ``image``'s own dtype), so it selects the same pixels.
        """
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"image must be (H, W, 3), got {tuple(image.shape)}")
        image = image.detach()
        mask = (image.mean(-1) > rgb_boundary).to(dtype)
        use_depth = depth is not None and depth_weight > 0
        if use_depth and depth.shape != image.shape[:2]:
            raise ValueError(f"depth must be {tuple(image.shape[:2])}, got {tuple(depth.shape)}")
        known = (depth.detach() > 0).to(dtype) if use_depth else None
        return cls(
            shape=(int(image.shape[0]), int(image.shape[1])),
            image=_numpy(image.to(dtype)).reshape(-1),
            mask=_numpy(mask).reshape(-1),
            depth_prior=_numpy(depth.detach().to(dtype)).reshape(-1) if use_depth else None,
            known=_numpy(known).reshape(-1) if use_depth else None,
            n_mask=int(mask.sum()),
            n_known=int(known.sum()) if use_depth else 0,
            depth_weight=float(depth_weight) if use_depth else 0.0,
            dtype=dtype,
        )

    @property
    def use_depth(self) -> bool:
        return self.depth_prior is not None


class _TrackingLoss(torch.autograd.Function):
    @staticmethod
    def forward(ctx, rgb, depth, alpha, target: TrackingTarget):
        h, w = target.shape
        if rgb.shape != (h, w, 3) or alpha.shape != (h, w) or depth.shape != (h, w):
            raise ValueError(
                f"rgb {tuple(rgb.shape)}, depth {tuple(depth.shape)}, alpha {tuple(alpha.shape)} "
                f"must be ({h}, {w}, 3), ({h}, {w}), ({h}, {w})"
            )
        np_dtype = target.image.dtype
        f = np_dtype.type
        rgb_a = _flat(rgb, np_dtype)
        alpha_a = _flat(alpha, np_dtype)
        lam = target.depth_weight
        # the gradient scales as torch rounds them: den = 3·max(Σ mask, 1) as a tensor,
        # (1 − λ) (or 1) divided by it; λ divided by the number of known depths
        den = f(3) * f(max(target.n_mask, 1))
        photo_factor = f(1 - lam) if target.use_depth else f(1)
        g_rgb = np.empty_like(rgb_a)
        g_alpha = np.empty_like(alpha_a)
        _photometric_grads(rgb_a, alpha_a, target.image, target.mask, f(photo_factor / den),
                           g_rgb, g_alpha)  # fmt: skip
        photo = f(f(_photometric_sum(rgb_a, alpha_a, target.image, target.mask)) / den)
        g_depth = None
        if target.use_depth:
            n_known = target.n_known
            depth_a = _flat(depth, np_dtype)
            g_depth = np.empty_like(depth_a)
            _depth_grads(depth_a, target.depth_prior, target.known,
                         f(f(lam) / f(n_known)) if n_known else f(0), g_depth)  # fmt: skip
            depth_term = (
                f(f(_depth_sum(depth_a, target.depth_prior, target.known)) / f(n_known))
                if n_known
                else f(0)
            )
            value = f(photo_factor * photo) + f(f(lam) * depth_term)
        else:
            value = photo
        ctx.grads = (
            g_rgb.reshape(h, w, 3),
            None if g_depth is None else g_depth.reshape(h, w),
            g_alpha.reshape(h, w),
        )
        ctx.dtypes = (rgb.dtype, depth.dtype, alpha.dtype)
        return torch.tensor(value, dtype=target.dtype)

    @staticmethod
    def backward(ctx, g_loss):
        scale = float(g_loss)
        out = []
        for g, dt, need in zip(ctx.grads, ctx.dtypes, ctx.needs_input_grad[:3]):
            if g is None or not need:
                out.append(None)
                continue
            t = torch.from_numpy(g if scale == 1.0 else g * g.dtype.type(scale))
            out.append(t if t.dtype == dt else t.to(dt))
        return (*out, None)


def _flat(t: Tensor, np_dtype: np.dtype) -> np.ndarray:
    return _numpy(t, np_dtype).reshape(-1)


def tracking_loss(rgb: Tensor, depth: Tensor, alpha: Tensor, target: TrackingTarget) -> Tensor:
    """MonoGS's tracking loss of a render against ``target`` (see the module docstring), 0-d.

    Parameters
    ----------
    rgb : Tensor of shape (H, W, 3)
    depth : Tensor of shape (H, W)
        Rendered alpha-weighted depth (unused without a depth prior).
    alpha : Tensor of shape (H, W)
    target : TrackingTarget

    Returns
    -------
    Tensor
        0-d, in ``target.dtype``; differentiable with respect to rgb, depth and alpha.
    """
    return _TrackingLoss.apply(rgb, depth, alpha, target)
