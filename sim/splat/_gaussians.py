"""The Gaussian map of paper III-C: parameters and their activations.

Each Gaussian i carries a mean μᵢ ∈ R³, an orientation quaternion qᵢ ∈ R⁴
(stored (w, x, y, z), normalised at use), a log-scale sᵢ ∈ R³, an opacity
logit oᵢ and degree-3 spherical-harmonic colour coefficients (16 per colour
channel, 48 in all). At render time

    Σᵢ = R(qᵢ) · diag(exp sᵢ)² · R(qᵢ)ᵀ,        αᵢ = sigmoid(oᵢ)

(paper eq. in III-C; Kerbl et al. 2023, "3D Gaussian Splatting for Real-Time
Radiance Field Rendering", ACM TOG 42(4), doi:10.1145/3592433, eq. 6).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch
from torch import Tensor

__all__ = ["GaussianMap", "quat_to_rotmat", "covariance_3d"]

SH_COEFFS = 16  # (degree 3 + 1)²


def quat_to_rotmat(quats: Tensor) -> Tensor:
    """Rotation matrices of quaternions (w, x, y, z), normalised first.

    Parameters
    ----------
    quats : Tensor of shape (N, 4)

    Returns
    -------
    Tensor of shape (N, 3, 3)
    """
    q = quats / quats.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]  # fmt: skip
    return torch.stack(rows, dim=-1).reshape(*q.shape[:-1], 3, 3)


def covariance_3d(quats: Tensor, log_scales: Tensor) -> Tensor:
    """Σ = R(q) · diag(exp s)² · R(q)ᵀ.

    Parameters
    ----------
    quats : Tensor of shape (N, 4)
    log_scales : Tensor of shape (N, 3)
        Natural log of the standard deviations along the Gaussian's axes, log m.

    Returns
    -------
    Tensor of shape (N, 3, 3), m².
    """
    rot = quat_to_rotmat(quats)  # (N, 3, 3)
    m = rot * torch.exp(log_scales)[..., None, :]  # R · diag(exp s)
    return m @ m.transpose(-1, -2)


@dataclass(frozen=True)
class GaussianMap:
    """A set of N 3D Gaussians (tensors, any of which may require grad).

    Attributes
    ----------
    means : Tensor of shape (N, 3)
        μ, world coordinates, m.
    quats : Tensor of shape (N, 4)
        q as (w, x, y, z); need not be unit length.
    log_scales : Tensor of shape (N, 3)
        s, log of the per-axis standard deviation in m.
    opacity_logits : Tensor of shape (N,)
        o; α = sigmoid(o).
    sh : Tensor of shape (N, 16, 3)
        Degree-3 SH coefficients per colour channel (RGB), in the 3DGS
        ordering; colour = SH(d) + 0.5, clamped at 0.
    """

    means: Tensor  # (N, 3)
    quats: Tensor  # (N, 4)
    log_scales: Tensor  # (N, 3)
    opacity_logits: Tensor  # (N,)
    sh: Tensor  # (N, 16, 3)

    def __post_init__(self) -> None:
        n = self.means.shape[0] if self.means.ndim == 2 else -1
        expected = {
            "means": (n, 3),
            "quats": (n, 4),
            "log_scales": (n, 3),
            "opacity_logits": (n,),
            "sh": (n, SH_COEFFS, 3),
        }
        for name, shape in expected.items():
            got = tuple(getattr(self, name).shape)
            if got != shape or n < 0:
                raise ValueError(f"GaussianMap.{name} must have shape {shape} (N={n}), got {got}")

    # -- activations ---------------------------------------------------
    def __len__(self) -> int:
        return self.means.shape[0]

    @property
    def opacities(self) -> Tensor:
        """α = sigmoid(o), shape (N,)."""
        return torch.sigmoid(self.opacity_logits)

    @property
    def scales(self) -> Tensor:
        """exp(s), shape (N, 3), m."""
        return torch.exp(self.log_scales)

    def covariances(self) -> Tensor:
        """Σ, shape (N, 3, 3), m²."""
        return covariance_3d(self.quats, self.log_scales)

    # -- construction and bookkeeping -----------------------------------
    @classmethod
    def from_points(
        cls,
        points: Tensor,
        colours: Tensor,
        *,
        scales: Tensor | float = 0.01,
        opacity: float = 0.5,
    ) -> GaussianMap:
        """Isotropic Gaussians at ``points`` with view-independent ``colours``.

        Parameters
        ----------
        points : Tensor of shape (N, 3)
            Means, m.
        colours : Tensor of shape (N, 3)
            RGB in [0, 1]; stored as the SH DC term (rgb − 0.5) / C0.
        scales : Tensor of shape (N,) or float, default=0.01
            Standard deviation, m.
        opacity : float, default=0.5
            Initial α (MonoGS inserts at 0.5).
        """
        from ._sh import rgb_to_sh_dc

        if points.ndim != 2 or points.shape[1] != 3 or colours.shape != points.shape:
            raise ValueError(
                f"points and colours must both be (N, 3), got {tuple(points.shape)} "
                f"and {tuple(colours.shape)}"
            )
        if not 0.0 < opacity < 1.0:
            raise ValueError(f"opacity must be in (0, 1), got {opacity}")
        n = points.shape[0]
        dtype = points.dtype
        scale = torch.as_tensor(scales, dtype=dtype).expand(n)
        sh = torch.zeros(n, SH_COEFFS, 3, dtype=dtype)
        sh[:, 0, :] = rgb_to_sh_dc(colours)
        quats = torch.zeros(n, 4, dtype=dtype)
        quats[:, 0] = 1.0
        logit = torch.logit(torch.tensor(opacity, dtype=dtype))
        return cls(
            means=points.clone(),
            quats=quats,
            log_scales=torch.log(scale)[:, None].expand(n, 3).clone(),
            opacity_logits=logit.expand(n).clone(),
            sh=sh,
        )

    def detached(self, *, requires_grad: bool = False) -> GaussianMap:
        """A copy whose tensors are fresh leaves (optionally requiring grad)."""
        return GaussianMap(
            **{
                f.name: getattr(self, f.name).detach().clone().requires_grad_(requires_grad)
                for f in fields(self)
            }
        )

    def parameters(self) -> dict[str, Tensor]:
        """The five parameter tensors by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def select(self, keep: Tensor) -> GaussianMap:
        """The Gaussians where ``keep`` (bool, shape (N,)) is true, detached."""
        if keep.shape != (len(self),) or keep.dtype != torch.bool:
            raise ValueError(f"keep must be a bool tensor of shape ({len(self)},), got {keep}")
        return GaussianMap(**{k: v.detach()[keep].clone() for k, v in self.parameters().items()})

    def concat(self, other: GaussianMap) -> GaussianMap:
        """This map followed by ``other``, detached."""
        a, b = self.parameters(), other.parameters()
        return GaussianMap(**{k: torch.cat([a[k].detach(), b[k].detach()]) for k in a})
