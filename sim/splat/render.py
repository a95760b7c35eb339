"""Differentiable 3DGS renderer (III-C): the public entry point.

``render`` runs the stages of the 3DGS rasteriser in order, each a function
of its own: covariance (``_gaussians.covariance_3d``) → EWA projection
(``_project.project_gaussians``) → view-dependent colour
(``_sh.sh_to_colour``) → tile intersection (``_raster.intersect_tiles``) →
front-to-back compositing (``_raster.composite_tiles``). Everything is plain
torch on the CPU, so autograd differentiates the image with respect to every
Gaussian parameter and the camera pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, assert_never, get_args

import torch
from torch import Tensor

from ._camera import Camera
from ._gaussians import GaussianMap
from ._project import project_gaussians
from ._raster import composite_tiles, intersect_tiles
from ._sh import sh_to_colour

__all__ = ["RasterizeMode", "RenderOutput", "render", "blend_opacities"]

RasterizeMode = Literal["classic", "antialiased"]


@dataclass(frozen=True)
class RenderOutput:
    """One rendered view.

    Attributes
    ----------
    rgb : Tensor of shape (H, W, 3)
        Colour, background blended in.
    depth : Tensor of shape (H, W)
        Σᵢ zᵢ αᵢ Tᵢ, m (alpha-weighted; depth / alpha is the mean surface depth).
    alpha : Tensor of shape (H, W)
        Accumulated opacity 1 − Π(1 − αᵢ), in [0, 1].
    visible : Tensor of shape (N,)
        bool, Gaussians not culled by the projection.
    radii : Tensor of shape (N,)
        Screen radius of each Gaussian, px (0 where culled).
    """

    rgb: Tensor  # (H, W, 3)
    depth: Tensor  # (H, W)
    alpha: Tensor  # (H, W)
    visible: Tensor  # (N,)
    radii: Tensor  # (N,)


def blend_opacities(opacities: Tensor, compensations: Tensor, mode: RasterizeMode) -> Tensor:
    """Opacity used in compositing, shape (N,).

    ``"classic"``: α = sigmoid(o) (3DGS). ``"antialiased"``: α·√(det Σ'₀ / det Σ'),
    which keeps a Gaussian's screen-space energy when the 0.3 px² low-pass widens
    it (Mip-Splatting; gsplat's ``rasterize_mode="antialiased"``).
    """
    match mode:
        case "classic":
            return opacities
        case "antialiased":
            return opacities * compensations
        case _:
            assert_never(mode)


def render(
    gmap: GaussianMap,
    camera: Camera,
    *,
    background: Tensor | None = None,
    mode: RasterizeMode = "classic",
) -> RenderOutput:
    """Render ``gmap`` seen by ``camera``.

    Parameters
    ----------
    gmap : GaussianMap
        N Gaussians.
    camera : Camera
        Pinhole camera (OpenCV axes), W × H pixels.
    background : Tensor of shape (3,), optional
        RGB behind the scene; default black.
    mode : {"classic", "antialiased"}, default="classic"
        See :func:`blend_opacities`.

    Returns
    -------
    RenderOutput
    """
    dtype = gmap.means.dtype
    bg = torch.zeros(3, dtype=dtype) if background is None else background.to(dtype)
    if bg.shape != (3,):
        raise ValueError(f"background must have shape (3,), got {tuple(bg.shape)}")
    if mode not in get_args(RasterizeMode):
        raise ValueError(f"mode must be one of {get_args(RasterizeMode)}, got {mode!r}")
    w, h = camera.width, camera.height

    covs = gmap.covariances()  # (N, 3, 3)
    proj = project_gaussians(gmap.means, covs, camera)
    dirs = gmap.means - camera.centre.to(dtype)  # (N, 3)
    colours = sh_to_colour(gmap.sh, dirs)  # (N, 3)
    isect = intersect_tiles(proj, width=w, height=h)
    opacities = blend_opacities(gmap.opacities, proj.compensations, mode)  # (N,)
    rgb, depth, alpha = composite_tiles(
        isect, proj, colours, opacities, width=w, height=h, background=bg
    )
    return RenderOutput(rgb=rgb, depth=depth, alpha=alpha, visible=proj.visible, radii=proj.radii)
