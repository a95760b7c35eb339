"""Real spherical harmonics up to degree 3, as 3DGS evaluates them (III-C).

The basis and its constants are those of the 3DGS reference rasteriser
(graphdeco-inria/diff-gaussian-rasterization, ``computeColorFromSH``): real
SH with the Condon–Shortley phase, ordered by degree l, then m = −l … l.
Colour = Σₖ cₖ·Yₖ(d) + 0.5, clamped at 0, where d is the unit vector from
the camera centre to the Gaussian's mean.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["SH_C0", "eval_sh_basis", "sh_to_colour", "rgb_to_sh_dc"]

SH_C0 = 0.28209479177387814
SH_C1 = 0.4886025119029199
SH_C2 = (
    1.0925484305920792,
    -1.0925484305920792,
    0.31539156525252005,
    -1.0925484305920792,
    0.5462742152960396,
)
SH_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


def eval_sh_basis(dirs: Tensor, *, degree: int = 3) -> Tensor:
    """The (degree + 1)² real SH basis functions at unit directions.

    Parameters
    ----------
    dirs : Tensor of shape (N, 3)
        Unit vectors.
    degree : int, default=3
        0 … 3.

    Returns
    -------
    Tensor of shape (N, (degree + 1)²)
    """
    if dirs.ndim != 2 or dirs.shape[1] != 3:
        raise ValueError(f"dirs must be (N, 3), got {tuple(dirs.shape)}")
    if degree not in (0, 1, 2, 3):
        raise ValueError(f"degree must be 0, 1, 2 or 3, got {degree}")
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, SH_C0)]
    if degree >= 1:
        out += [-SH_C1 * y, SH_C1 * z, -SH_C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [
            SH_C2[0] * x * y,
            SH_C2[1] * y * z,
            SH_C2[2] * (2 * zz - xx - yy),
            SH_C2[3] * x * z,
            SH_C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            SH_C3[0] * y * (3 * xx - yy),
            SH_C3[1] * x * y * z,
            SH_C3[2] * y * (4 * zz - xx - yy),
            SH_C3[3] * z * (2 * zz - 3 * xx - 3 * yy),
            SH_C3[4] * x * (4 * zz - xx - yy),
            SH_C3[5] * z * (xx - yy),
            SH_C3[6] * x * (xx - 3 * yy),
        ]
    return torch.stack(out, dim=-1)


def sh_to_colour(sh: Tensor, dirs: Tensor) -> Tensor:
    """RGB of each Gaussian seen along ``dirs``: SH(d) + 0.5, clamped at 0.

    Parameters
    ----------
    sh : Tensor of shape (N, 16, 3)
    dirs : Tensor of shape (N, 3)
        Camera centre → mean; normalised here.

    Returns
    -------
    Tensor of shape (N, 3)
    """
    if sh.ndim != 3 or sh.shape[2] != 3 or sh.shape[0] != dirs.shape[0]:
        raise ValueError(f"sh must be (N, K, 3) with N = {dirs.shape[0]}, got {tuple(sh.shape)}")
    degree = {1: 0, 4: 1, 9: 2, 16: 3}.get(sh.shape[1])
    if degree is None:
        raise ValueError(f"sh must hold 1, 4, 9 or 16 coefficients, got {sh.shape[1]}")
    d = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    basis = eval_sh_basis(d, degree=degree)  # (N, K)
    rgb = torch.einsum("nk,nkc->nc", basis, sh) + 0.5
    return rgb.clamp_min(0.0)


def rgb_to_sh_dc(rgb: Tensor) -> Tensor:
    """DC coefficient giving colour ``rgb`` from every direction: (rgb − 0.5) / C0."""
    return (rgb - 0.5) / SH_C0
