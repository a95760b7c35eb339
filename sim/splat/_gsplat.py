"""The ``"gsplat"`` backend of ``render``: gsplat's CUDA rasteriser (optional, never required).

gsplat (nerfstudio-project/gsplat, ``gsplat.rasterization``) implements the same
3DGS pipeline on CUDA. Mapped onto our conventions: quaternions (w, x, y, z),
scales exp(s), opacities sigmoid(o), colours as degree-3 SH (gsplat adds 0.5
and clamps at 0, as we do), ``eps2d=0.3`` (our low-pass), ``near_plane=0.2``,
16-px tiles, ``render_mode="RGB+D"`` (D = Σ zᵢαᵢTᵢ, our depth), the
``rasterize_mode`` of the same name as our ``mode``.

NOT verified on a device in this repository (no GPU was available when it
was written); gsplat's own radius rule (and, in recent versions, its per-axis
radii) may differ from ours by a pixel at footprint borders. Check it against
``backend="cpu"`` before relying on it.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ._camera import Camera
from ._gaussians import GaussianMap
from ._project import LOW_PASS, NEAR_PLANE

__all__ = ["gsplat_available", "rasterise_gsplat"]


def gsplat_available() -> bool:
    """True when a CUDA device and the ``gsplat`` package are both present."""
    if not torch.cuda.is_available():
        return False
    try:
        import gsplat  # noqa: F401
    except ImportError:
        return False
    return True


def rasterise_gsplat(
    gmap: GaussianMap, camera: Camera, background: Tensor, mode: str
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """rgb (H, W, 3), depth (H, W), alpha (H, W), radii (N,) on the map's device and dtype."""
    if not gsplat_available():
        raise RuntimeError(
            'backend="gsplat" needs a CUDA device and the gsplat package; '
            'use backend="cpu" (the default) instead'
        )
    from gsplat import rasterization

    dev = torch.device("cuda")
    dtype = gmap.means.dtype
    f32 = {"device": dev, "dtype": torch.float32}
    ks = torch.tensor(
        [[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]], **f32
    )
    bg = torch.cat([background.to(**f32), torch.zeros(1, **f32)])[None]  # depth channel: 0
    colours, alphas, meta = rasterization(
        means=gmap.means.to(**f32),
        quats=gmap.quats.to(**f32),
        scales=torch.exp(gmap.log_scales.to(**f32)),
        opacities=torch.sigmoid(gmap.opacity_logits.to(**f32)),
        colors=gmap.sh.to(**f32),
        viewmats=camera.world_to_camera.to(**f32)[None],
        Ks=ks[None],
        width=camera.width,
        height=camera.height,
        near_plane=NEAR_PLANE,
        eps2d=LOW_PASS,
        sh_degree=3,
        packed=False,
        tile_size=16,
        backgrounds=bg,
        render_mode="RGB+D",
        rasterize_mode=mode,
    )
    radii = meta["radii"][0]
    if radii.ndim == 2:  # gsplat ≥ 1.5: per-axis radii
        radii = radii.amax(-1)
    home = gmap.means.device
    return (
        colours[0, ..., :3].to(home, dtype),
        colours[0, ..., 3].to(home, dtype),
        alphas[0, ..., 0].to(home, dtype),
        radii.to(home, torch.int64),
    )
