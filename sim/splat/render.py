"""Differentiable 3DGS renderer (III-C): the public entry point.

``render(..., backend=)`` picks the implementation:

- ``"cpu"`` (default): fused numba kernels with a hand-written backward pass
  (``_cpu_kernels``, wrapped as one ``torch.autograd.Function`` in ``_cpu``);
- ``"torch"``: the readable reference below, every stage plain torch and
  differentiated by autograd; the tests hold ``"cpu"`` to it;
- ``"gsplat"``: gsplat's CUDA rasteriser (``_gsplat``), only where CUDA and the
  ``gsplat`` package exist; never required.

The ``"torch"`` backend runs the stages of the 3DGS rasteriser in order, each a function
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

import numpy as np
import torch
from torch import Tensor

from ._camera import Camera
from ._cpu import rasterise_cpu
from ._gaussians import GaussianMap
from ._project import project_gaussians
from ._raster import composite_tiles, intersect_tiles
from ._sh import sh_to_colour

__all__ = ["RasterizeMode", "RenderBackend", "RenderOutput", "render", "blend_opacities"]

RasterizeMode = Literal["classic", "antialiased"]
RenderBackend = Literal["cpu", "torch", "gsplat"]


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
    backend: RenderBackend = "cpu",
    constants: np.ndarray | None = None,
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
    backend : {"cpu", "torch", "gsplat"}, default="cpu"
        Implementation (see the module docstring); all give the same outputs and
        gradients (``"gsplat"`` within its own float32 CUDA arithmetic).
    constants : numpy.ndarray of shape (N, 12), optional
        :func:`sim.splat._cpu.fixed_map_constants` of ``gmap``, for a map rendered
        many times unchanged (tracking): the ``"cpu"`` backend reads Σ and the
        opacity terms from it instead of recomputing them (the same outputs and
        gradients); the other backends ignore it.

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
    match backend:
        case "torch":
            return _render_torch(gmap, camera, bg, mode)
        case "cpu":
            rgb, depth, alpha, radii = rasterise_cpu(gmap, camera, bg, mode, constants)
            return RenderOutput(rgb=rgb, depth=depth, alpha=alpha, visible=radii > 0, radii=radii)
        case "gsplat":
            from ._gsplat import rasterise_gsplat

            rgb, depth, alpha, radii = rasterise_gsplat(gmap, camera, bg, mode)
            return RenderOutput(rgb=rgb, depth=depth, alpha=alpha, visible=radii > 0, radii=radii)
        case _:
            raise ValueError(f"backend must be one of {get_args(RenderBackend)}, got {backend!r}")


def _render_torch(
    gmap: GaussianMap, camera: Camera, bg: Tensor, mode: RasterizeMode
) -> RenderOutput:
    """The reference pipeline, stage by stage in torch (autograd gives the backward)."""
    dtype = gmap.means.dtype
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
