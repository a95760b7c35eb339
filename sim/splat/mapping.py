"""Map building (III-C, MonoGS backend): insertion, optimisation, pruning, keyframes.

Matsuki et al. 2024, "Gaussian Splatting SLAM", CVPR,
doi:10.1109/CVPR52733.2024.01708, §3.3 (muskie82/MonoGS ``slam_backend``,
``gaussian_model.extend_from_pcd``, ``slam_frontend.is_keyframe``):

- Insertion: back-project a random 1/``downsample`` of the pixels of a depth
  map, one isotropic Gaussian each, coloured by the image, opacity 0.5, scale
  the RMS distance to the 3 nearest inserted neighbours (3DGS initialisation).
- Optimisation: Adam over all five parameter groups against the keyframe
  window, loss (1 − λ)·L1(rgb) + λ·L1(depth) (λ = ``depth_weight``; the depth
  term is the monocular depth prior of III-C, used where the keyframe has one).
- Pruning: α below ``prune_opacity``, screen radius above ``prune_radius_px``
  in a keyframe, or largest scale above ``prune_scale`` × scene extent.
- Keyframes: translation and covisibility thresholds (see ``KeyframeConfig``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from ._camera import Camera
from ._gaussians import GaussianMap
from ._gaussians import quat_to_rotmat as quat_rotmats
from ._project import project_gaussians
from .config import KeyframeConfig, MappingConfig
from .render import render

__all__ = [
    "Keyframe",
    "MapUpdate",
    "optimise_window",
    "isotropic_loss",
    "backproject",
    "insert_from_depth",
    "optimise_map",
    "prune",
    "covisibility",
    "is_keyframe",
    "median_depth",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Keyframe:
    """An observed frame the mapper optimises against.

    Attributes
    ----------
    image : Tensor of shape (H, W, 3)
        RGB in [0, 1].
    camera : Camera
    depth : Tensor of shape (H, W), optional
        Depth prior along the optical axis, m; 0 where unknown.
    """

    image: Tensor  # (H, W, 3)
    camera: Camera
    depth: Tensor | None = None  # (H, W)

    def __post_init__(self) -> None:
        h, w = self.camera.height, self.camera.width
        if self.image.shape != (h, w, 3):
            raise ValueError(f"image must be ({h}, {w}, 3), got {tuple(self.image.shape)}")
        if self.depth is not None and self.depth.shape != (h, w):
            raise ValueError(f"depth must be ({h}, {w}), got {tuple(self.depth.shape)}")


def backproject(depth: Tensor, camera: Camera, pixels: Tensor) -> Tensor:
    """World points of ``pixels`` (P, 2) as (u, v) int64 at their ``depth`` (H, W) → (P, 3)."""
    u, v = pixels[:, 0], pixels[:, 1]
    z = depth[v, u]
    x = (u.to(z.dtype) - camera.cx) / camera.fx * z
    y = (v.to(z.dtype) - camera.cy) / camera.fy * z
    p_cam = torch.stack([x, y, z], dim=-1)
    view = camera.world_to_camera.detach().to(z.dtype)
    return (p_cam - view[:3, 3]) @ view[:3, :3]  # Rᵀ(p − t)


def insert_from_depth(
    gmap: GaussianMap | None,
    image: Tensor,
    depth: Tensor,
    camera: Camera,
    *,
    rng: np.random.Generator,
    config: MappingConfig | None = None,
    mask: Tensor | None = None,
) -> GaussianMap:
    """``gmap`` (or nothing) plus new Gaussians back-projected from ``depth``.

    Parameters
    ----------
    gmap : GaussianMap or None
    image : Tensor of shape (H, W, 3)
    depth : Tensor of shape (H, W)
        m; pixels with depth ≤ 0 are skipped.
    camera : Camera
    rng : numpy.random.Generator
        Chooses the pixels.
    config : MappingConfig, optional
    mask : Tensor of shape (H, W), optional
        bool; insert only where true (e.g. where the map's alpha is low).

    Returns
    -------
    GaussianMap
        A new map; ``gmap`` is not modified.
    """
    cfg = config or MappingConfig()
    h, w = camera.height, camera.width
    if image.shape != (h, w, 3) or depth.shape != (h, w):
        raise ValueError(
            f"image and depth must be ({h}, {w}, 3) and ({h}, {w}), "
            f"got {tuple(image.shape)} and {tuple(depth.shape)}"
        )
    valid = depth > 0
    if mask is not None:
        valid = valid & mask
    candidates = torch.nonzero(valid.flatten()).flatten().numpy()
    n_new = math.ceil(candidates.size / cfg.downsample)
    if n_new == 0:
        return gmap if gmap is not None else _empty_like(depth.dtype)
    chosen = torch.as_tensor(np.sort(rng.choice(candidates, size=n_new, replace=False)))
    pixels = torch.stack([chosen % w, chosen // w], dim=-1)
    points = backproject(depth.detach(), camera, pixels)  # (P, 3)
    colours = image.detach()[pixels[:, 1], pixels[:, 0]]  # (P, 3)
    scales = _nn_scales(points, fallback=depth[pixels[:, 1], pixels[:, 0]] / camera.fx)
    new = GaussianMap.from_points(points, colours.to(points.dtype), scales=scales,
                                  opacity=cfg.initial_opacity)  # fmt: skip
    logger.debug("inserted %d Gaussians", len(new))
    return new if gmap is None else gmap.concat(new)


def _nn_scales(points: Tensor, *, fallback: Tensor) -> Tensor:
    """RMS distance to the 3 nearest other points, shape (P,); ``fallback`` if fewer than 4."""
    if points.shape[0] < 4:
        return fallback.to(points.dtype)
    dist, _ = cKDTree(points.numpy()).query(points.numpy(), k=4)
    rms = np.sqrt(np.mean(dist[:, 1:] ** 2, axis=1))
    return torch.as_tensor(np.maximum(rms, 1e-7), dtype=points.dtype)


def _empty_like(dtype: torch.dtype) -> GaussianMap:
    return GaussianMap(
        means=torch.zeros(0, 3, dtype=dtype),
        quats=torch.zeros(0, 4, dtype=dtype),
        log_scales=torch.zeros(0, 3, dtype=dtype),
        opacity_logits=torch.zeros(0, dtype=dtype),
        sh=torch.zeros(0, 16, 3, dtype=dtype),
    )


def mapping_loss(gmap: GaussianMap, keyframe: Keyframe, *, depth_weight: float) -> Tensor:
    """(1 − λ)·mean|rgb − I| + λ·mean over known depth of |depth − D| (MonoGS mapping loss)."""
    out = render(gmap, keyframe.camera)
    loss = (out.rgb - keyframe.image).abs().mean()
    if keyframe.depth is None or depth_weight == 0:
        return loss
    known = keyframe.depth > 0
    depth_err = (out.depth - keyframe.depth).abs()[known]
    depth_term = depth_err.mean() if depth_err.numel() else depth_err.sum()
    return (1 - depth_weight) * loss + depth_weight * depth_term


def _map_optimiser(work: GaussianMap, cfg: MappingConfig, scene_extent: float):
    """(SH DC leaf, SH rest leaf, Adam) over every parameter of ``work`` (3DGS's learning rates)."""
    sh_dc = work.sh[:, :1].detach().clone().requires_grad_(True)
    sh_rest = work.sh[:, 1:].detach().clone().requires_grad_(True)
    opt = torch.optim.Adam(
        [
            {"params": [work.means], "lr": cfg.lr_means * scene_extent},
            {"params": [sh_dc], "lr": cfg.lr_sh_dc},
            {"params": [sh_rest], "lr": cfg.lr_sh_rest},
            {"params": [work.opacity_logits], "lr": cfg.lr_opacity},
            {"params": [work.log_scales], "lr": cfg.lr_log_scales},
            {"params": [work.quats], "lr": cfg.lr_quats},
        ],
        eps=1e-15,
    )
    return sh_dc, sh_rest, opt


def optimise_map(
    gmap: GaussianMap,
    keyframes: list[Keyframe],
    *,
    scene_extent: float,
    config: MappingConfig | None = None,
) -> GaussianMap:
    """Adam over the map's parameters against the keyframes (summed losses).

    Parameters
    ----------
    gmap : GaussianMap
    keyframes : list of Keyframe
        The window (MonoGS keeps the last 8).
    scene_extent : float
        m; scales the position learning rate.
    config : MappingConfig, optional

    Returns
    -------
    GaussianMap
        Optimised copy (detached); ``gmap`` is not modified.
    """
    cfg = config or MappingConfig()
    if not keyframes:
        raise ValueError("optimise_map needs at least one keyframe")
    work = gmap.detached(requires_grad=True)
    sh_dc, sh_rest, opt = _map_optimiser(work, cfg, scene_extent)
    for _ in range(cfg.iterations):
        opt.zero_grad()
        current = GaussianMap(
            means=work.means,
            quats=work.quats,
            log_scales=work.log_scales,
            opacity_logits=work.opacity_logits,
            sh=torch.cat([sh_dc, sh_rest], dim=1),
        )
        loss = sum(mapping_loss(current, kf, depth_weight=cfg.depth_weight) for kf in keyframes)
        loss.backward()
        opt.step()
    return GaussianMap(
        means=work.means.detach(),
        quats=work.quats.detach(),
        log_scales=work.log_scales.detach(),
        opacity_logits=work.opacity_logits.detach(),
        sh=torch.cat([sh_dc, sh_rest], dim=1).detach(),
    )


@dataclass(frozen=True)
class MapUpdate:
    """Result of :func:`optimise_window`.

    Attributes
    ----------
    gmap : GaussianMap
    origin : ndarray of shape (N_out,)
        int64: the input Gaussian each output Gaussian comes from (a clone or
        split child points at its parent), so per-Gaussian bookkeeping (the
        keyframe that inserted it, its timestamp) follows pruning and
        densification.
    """

    gmap: GaussianMap
    origin: np.ndarray


def isotropic_loss(gmap: GaussianMap) -> Tensor:
    """mean over Gaussians and axes of |sᵢ − mean(sᵢ)|, scales in m (MonoGS regulariser)."""
    scales = gmap.scales
    if scales.shape[0] == 0:
        return scales.sum()
    return (scales - scales.mean(dim=1, keepdim=True)).abs().mean()


def _densify(gmap: GaussianMap, grad: Tensor, *, scene_extent: float, cfg: MappingConfig,
             rng: np.random.Generator) -> tuple[GaussianMap, np.ndarray]:
    """Clone small and split large Gaussians with a high mean position gradient (3DGS)."""
    n = len(gmap)
    hot = grad > cfg.densify_grad
    big = gmap.scales.max(dim=1).values > cfg.percent_dense * scene_extent
    clone, split = (hot & ~big).numpy(), (hot & big).numpy()
    if not (clone.any() or split.any()):
        return gmap, np.arange(n)
    params = {k: v.detach().clone() for k, v in gmap.parameters().items()}
    idx_split = np.nonzero(split)[0]
    new_parts, origins = [], [np.arange(n)]
    if clone.any():
        idx = np.nonzero(clone)[0]
        new_parts.append({k: v[idx] for k, v in params.items()})
        origins.append(idx)
    if idx_split.size:
        # two children sampled from the parent's Gaussian, scales / 1.6 (3DGS)
        sub = gmap.select(torch.as_tensor(split))
        std = sub.scales
        z = torch.as_tensor(rng.standard_normal((2, idx_split.size, 3)), dtype=std.dtype)
        rot = quat_rotmats(sub.quats)
        m0, m1 = ((sub.means + (rot @ (z[k] * std)[..., None])[..., 0]) for k in range(2))
        params["means"][idx_split] = m0  # the parent becomes the first child
        params["log_scales"][idx_split] -= math.log(1.6)
        child = {key: v[idx_split].clone() for key, v in params.items()}
        child["means"] = m1
        new_parts.append(child)
        origins.append(idx_split)
    out = GaussianMap(**{k: torch.cat([params[k], *(p[k] for p in new_parts)]) for k in params})
    logger.debug("densified %d (cloned %d, split %d)", len(out) - n, int(clone.sum()),
                 idx_split.size)
    return out, np.concatenate(origins)


def optimise_window(
    gmap: GaussianMap,
    keyframes: list[Keyframe],
    *,
    scene_extent: float,
    protected: np.ndarray | None = None,
    iterations: int | None = None,
    prune_opacity: float | None = None,
    rng: np.random.Generator | None = None,
    first_frame: bool = False,
    config: MappingConfig | None = None,
) -> MapUpdate:
    """MonoGS backend optimisation of one keyframe window, with its prune schedule.

    Adam over all parameters against the summed mapping loss of the window
    plus ``isotropic_weight`` × :func:`isotropic_loss`. At iterations
    ``prune_warmup + k·prune_every`` Gaussians with a high position gradient
    are densified, then those below ``prune_opacity`` are pruned — except the
    ``protected`` ones (those just inserted, which have not yet had a
    window's worth of optimisation to become opaque). At the end the
    size/screen-radius prune (:func:`prune` without its opacity test) runs on
    the unprotected ones; with ``first_frame`` (MonoGS ``initialize_map``)
    only Gaussians larger than ``prune_scale`` × max(extent,
    ``first_frame_extent``) go.

    Parameters
    ----------
    gmap : GaussianMap
    keyframes : list of Keyframe
    scene_extent : float
        m.
    protected : ndarray of shape (N,), optional
        bool; exempt from the opacity prune.
    iterations, prune_opacity : optional
        Override ``config.iterations`` / ``config.prune_opacity`` (the first
        keyframe uses ``first_frame_*``).
    rng : numpy.random.Generator, optional
        Samples split children; default seed 0.
    first_frame : bool, default=False
    config : MappingConfig, optional

    Returns
    -------
    MapUpdate
    """
    cfg = config or MappingConfig()
    if not keyframes:
        raise ValueError("optimise_window needs at least one keyframe")
    n_iter = cfg.iterations if iterations is None else int(iterations)
    threshold = cfg.prune_opacity if prune_opacity is None else float(prune_opacity)
    rng = np.random.default_rng(0) if rng is None else rng
    origin = np.arange(len(gmap))
    prot = np.zeros(len(gmap), bool) if protected is None else np.asarray(protected, bool).copy()
    if prot.shape != (len(gmap),):
        raise ValueError(f"protected must have shape ({len(gmap)},), got {prot.shape}")
    current = gmap.detached()
    it = 0
    while it < n_iter:
        next_update = _next_update(it, cfg)
        stop = min(n_iter, next_update)
        current, grad = _adam_run(current, keyframes, stop - it, scene_extent=scene_extent, cfg=cfg)
        it = stop
        if it == next_update and it < n_iter and len(current):
            current, o = _densify(current, grad, scene_extent=scene_extent, cfg=cfg, rng=rng)
            origin, prot = origin[o], prot[o]
            keep = (current.opacities >= threshold).numpy() | prot
            current, origin, prot = current.select(torch.as_tensor(keep)), origin[keep], prot[keep]
    if first_frame:  # MonoGS initialize_map: no screen-radius prune, world size vs a 30 m extent
        keep = (current.scales.max(dim=1).values
                <= cfg.prune_scale * max(scene_extent, cfg.first_frame_extent)).numpy()
    else:
        keep = _size_keep(current, [k.camera for k in keyframes], scene_extent=scene_extent,
                          cfg=cfg) | prot  # fmt: skip
    return MapUpdate(current.select(torch.as_tensor(keep)), origin[keep])


def _next_update(it: int, cfg: MappingConfig) -> int:
    """The first scheduled prune/densify iteration after ``it``."""
    if it < cfg.prune_warmup:
        return cfg.prune_warmup
    k = (it - cfg.prune_warmup) // cfg.prune_every + 1
    return cfg.prune_warmup + k * cfg.prune_every


def _adam_run(gmap: GaussianMap, keyframes: list[Keyframe], steps: int, *, scene_extent: float,
              cfg: MappingConfig) -> tuple[GaussianMap, Tensor]:
    """``steps`` Adam iterations; also the mean position-gradient norm per Gaussian (N,)."""
    work = gmap.detached(requires_grad=True)
    grad_sum = torch.zeros(len(gmap), dtype=gmap.means.dtype)
    if steps <= 0 or len(gmap) == 0:
        return gmap.detached(), grad_sum
    sh_dc, sh_rest, opt = _map_optimiser(work, cfg, scene_extent)
    for _ in range(steps):
        opt.zero_grad()
        current = GaussianMap(means=work.means, quats=work.quats, log_scales=work.log_scales,
                              opacity_logits=work.opacity_logits,
                              sh=torch.cat([sh_dc, sh_rest], dim=1))  # fmt: skip
        loss = sum(mapping_loss(current, kf, depth_weight=cfg.depth_weight) for kf in keyframes)
        if cfg.isotropic_weight:
            loss = loss + cfg.isotropic_weight * isotropic_loss(current)
        loss.backward()
        grad_sum += work.means.grad.detach().norm(dim=1)
        opt.step()
    out = GaussianMap(means=work.means.detach(), quats=work.quats.detach(),
                      log_scales=work.log_scales.detach(),
                      opacity_logits=work.opacity_logits.detach(),
                      sh=torch.cat([sh_dc, sh_rest], dim=1).detach())  # fmt: skip
    return out, grad_sum / steps


def _size_keep(gmap: GaussianMap, cameras: list[Camera], *, scene_extent: float,
               cfg: MappingConfig) -> np.ndarray:
    with torch.no_grad():
        keep = gmap.scales.max(dim=1).values <= cfg.prune_scale * scene_extent
        covs = gmap.covariances()
        for cam in cameras:
            keep &= project_gaussians(gmap.means, covs, cam).radii <= cfg.prune_radius_px
    return keep.numpy()


def prune(
    gmap: GaussianMap,
    cameras: list[Camera],
    *,
    scene_extent: float,
    config: MappingConfig | None = None,
) -> GaussianMap:
    """The map without low-opacity, oversized (3D) or screen-filling (2D) Gaussians."""
    cfg = config or MappingConfig()
    with torch.no_grad():
        keep = gmap.opacities >= cfg.prune_opacity
        keep &= gmap.scales.max(dim=1).values <= cfg.prune_scale * scene_extent
        covs = gmap.covariances()
        for cam in cameras:
            keep &= project_gaussians(gmap.means, covs, cam).radii <= cfg.prune_radius_px
    logger.debug("pruned %d of %d Gaussians", int((~keep).sum()), len(gmap))
    return gmap.select(keep)


def _seen(gmap: GaussianMap, camera: Camera) -> Tensor:
    with torch.no_grad():
        return project_gaussians(gmap.means, gmap.covariances(), camera).visible


def covisibility(gmap: GaussianMap, a: Camera, b: Camera) -> float:
    """|A ∩ B| / |A ∪ B| of the Gaussians each camera sees (MonoGS ``point_ratio``)."""
    sa, sb = _seen(gmap, a), _seen(gmap, b)
    union = int((sa | sb).sum())
    return float((sa & sb).sum()) / union if union else 0.0


def median_depth(depth: Tensor, alpha: Tensor) -> float:
    """Median of depth / alpha over pixels with alpha > 0.5, m (MonoGS ``get_median_depth``)."""
    sel = alpha > 0.5
    if not bool(sel.any()):
        return float("nan")
    return float(torch.median((depth[sel] / alpha[sel]).detach()))


def is_keyframe(
    camera: Camera,
    last_keyframe: Camera,
    *,
    overlap: float,
    median_depth: float,
    config: KeyframeConfig | None = None,
) -> bool:
    """MonoGS's keyframe test, plus the paper's angular threshold.

    Parameters
    ----------
    camera, last_keyframe : Camera
    overlap : float
        :func:`covisibility` of the two views.
    median_depth : float
        Of the last keyframe's render, m.
    config : KeyframeConfig, optional
    """
    cfg = config or KeyframeConfig()
    v1 = camera.world_to_camera.detach().double()
    v0 = last_keyframe.world_to_camera.detach().double()
    dist = float((camera.centre.detach().double() - last_keyframe.centre.detach().double()).norm())
    rel = v1[:3, :3] @ v0[:3, :3].T
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (float(torch.trace(rel)) - 1) / 2))))
    far = dist > cfg.translation * median_depth
    moved_and_new = overlap < cfg.overlap and dist > cfg.translation_with_overlap * median_depth
    return far or moved_and_new or angle > cfg.rotation_deg
