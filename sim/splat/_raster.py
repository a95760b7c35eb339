"""Tile intersection and front-to-back alpha compositing (III-C).

The stages of the 3DGS reference rasteriser (graphdeco-inria/
diff-gaussian-rasterization, ``duplicateWithKeys`` and ``renderCUDA``),
written as batched torch operations so that autograd gives the backward pass:

1. Tile intersection: each visible Gaussian is listed once per 16 × 16 tile
   that its square of half-side ``radius`` touches; the list is sorted by
   (tile, depth).
2. Compositing, per pixel p of a tile, over that tile's Gaussians in depth order:

       αᵢ = min(0.99, oᵢ·exp(powerᵢ)),  powerᵢ = −½ dᵀ Σ'⁻¹ d,  d = μ'ᵢ − p
       skip αᵢ < 1/255;  stop before the Gaussian that takes T below 1e-4
       C = Σᵢ cᵢ αᵢ Tᵢ,  Tᵢ = Πⱼ<ᵢ (1 − αⱼ)

   The sequential loop is replaced by its closed form: log Tᵢ is a segmented
   (per-tile) exclusive cumulative sum of log(1 − α) in float64, and the early
   stop is the mask log Tᵢ₊₁ ≥ log 1e-4 (T only decreases, so the mask keeps
   exactly the Gaussians the loop would have blended).

Depth is rendered as Σᵢ zᵢ αᵢ Tᵢ (MonoGS; divide by the accumulated alpha for
the mean surface depth) and alpha as 1 − T_final.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from ._project import Projection

__all__ = ["TILE", "TileIntersections", "tile_ranges", "intersect_tiles", "composite_tiles"]

TILE = 16  # px
ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
T_MIN = 1e-4
_CHUNK_ELEMENTS = 1 << 22  # intersections × pixels composited at once (memory bound)


@dataclass(frozen=True)
class TileIntersections:
    """(tile, Gaussian) pairs sorted by tile, then depth.

    Attributes
    ----------
    tile_ids : Tensor of shape (M,)
        Row-major tile index ty·tiles_x + tx.
    gauss_ids : Tensor of shape (M,)
        Index into the N Gaussians.
    tiles_x, tiles_y : int
    """

    tile_ids: Tensor  # (M,)
    gauss_ids: Tensor  # (M,)
    tiles_x: int
    tiles_y: int


def tile_ranges(
    means2d: Tensor, radii: Tensor, *, width: int, height: int
) -> tuple[Tensor, Tensor]:
    """Inclusive tile ranges of each Gaussian's square |p − μ'|∞ ≤ radius.

    The square covers the integer pixel centres ceil(μ' − r) … floor(μ' + r),
    clipped to the image; a range with lo > hi is empty.

    Returns
    -------
    lo, hi : Tensor of shape (N, 2)
        (tx, ty) of the first and last tiles, int64.
    """
    m = means2d.detach()
    r = radii.to(m.dtype)[:, None]
    size = torch.tensor([width - 1, height - 1], dtype=m.dtype)
    first = torch.ceil(m - r).clamp_min(0.0)
    last = torch.minimum(torch.floor(m + r), size)
    lo = torch.div(first, TILE, rounding_mode="floor").to(torch.int64)
    hi = torch.div(last, TILE, rounding_mode="floor").to(torch.int64)
    empty = (first > size).any(-1) | (last < 0).any(-1) | (radii <= 0)
    hi = torch.where(empty[:, None], lo - 1, hi)
    return lo, hi


def intersect_tiles(proj: Projection, *, width: int, height: int) -> TileIntersections:
    """List and sort the (tile, Gaussian) pairs of one projection."""
    tiles_x, tiles_y = math.ceil(width / TILE), math.ceil(height / TILE)
    lo, hi = tile_ranges(proj.means2d, proj.radii, width=width, height=height)
    extent = (hi - lo + 1).clamp_min(0)  # (N, 2)
    counts = extent[:, 0] * extent[:, 1]  # (N,)
    gauss_ids = torch.repeat_interleave(torch.arange(counts.shape[0]), counts)  # (M,)
    starts = torch.cumsum(counts, 0) - counts
    local = torch.arange(gauss_ids.shape[0]) - starts[gauss_ids]
    nx = extent[gauss_ids, 0]
    tx = lo[gauss_ids, 0] + local % nx.clamp_min(1)
    ty = lo[gauss_ids, 1] + torch.div(local, nx.clamp_min(1), rounding_mode="floor")
    tile_ids = ty * tiles_x + tx
    depth_rank = torch.empty_like(counts)
    depth_rank[torch.argsort(proj.depths.detach(), stable=True)] = torch.arange(counts.shape[0])
    key = tile_ids * counts.shape[0] + depth_rank[gauss_ids]
    order = torch.argsort(key)
    return TileIntersections(tile_ids[order], gauss_ids[order], tiles_x, tiles_y)


def _tile_pixels(tile_ids: Tensor, tiles_x: int, dtype: torch.dtype) -> Tensor:
    """Pixel-centre coordinates (u, v) of the tiles, shape (T, 256, 2)."""
    offs = torch.arange(TILE, dtype=dtype)
    grid = torch.stack(torch.meshgrid(offs, offs, indexing="xy"), dim=-1).reshape(-1, 2)
    origin = torch.stack([tile_ids % tiles_x, tile_ids // tiles_x], dim=-1).to(dtype) * TILE
    return origin[:, None, :] + grid[None, :, :]


def _chunks(tile_ids: Tensor) -> list[tuple[int, int]]:
    """[start, stop) ranges of the sorted list, whole tiles only, ~_CHUNK_ELEMENTS each."""
    if tile_ids.numel() == 0:
        return []
    bounds = torch.nonzero(tile_ids[1:] != tile_ids[:-1]).flatten() + 1
    edges = [0, *bounds.tolist(), tile_ids.numel()]
    per_chunk = max(1, _CHUNK_ELEMENTS // (TILE * TILE))
    out, start = [], 0
    for a, b in zip(edges[:-1], edges[1:]):
        if b - start > per_chunk and a > start:
            out.append((start, a))
            start = a
    out.append((start, edges[-1]))
    return out


def composite_tiles(
    isect: TileIntersections,
    proj: Projection,
    colours: Tensor,
    opacities: Tensor,
    *,
    width: int,
    height: int,
    background: Tensor,
) -> tuple[Tensor, Tensor, Tensor]:
    """Blend the sorted Gaussians of every tile front to back.

    Parameters
    ----------
    isect : TileIntersections
    proj : Projection
    colours : Tensor of shape (N, 3)
    opacities : Tensor of shape (N,)
    width, height : int
    background : Tensor of shape (3,)
        Colour behind the last Gaussian.

    Returns
    -------
    rgb : Tensor of shape (H, W, 3)
    depth : Tensor of shape (H, W)
    alpha : Tensor of shape (H, W)
    """
    n_tiles = isect.tiles_x * isect.tiles_y
    dtype = colours.dtype
    px = TILE * TILE
    acc_rgb = torch.zeros(n_tiles, px, 3, dtype=dtype)
    acc_depth = torch.zeros(n_tiles, px, dtype=dtype)
    acc_log_t = torch.zeros(n_tiles, px, dtype=torch.float64)
    log_t_min = math.log(T_MIN)
    for a, b in _chunks(isect.tile_ids):
        tid, gid = isect.tile_ids[a:b], isect.gauss_ids[a:b]  # (M,)
        pix = _tile_pixels(tid, isect.tiles_x, dtype)  # (M, P, 2)
        mu = proj.means2d[gid]  # (M, 2)
        dx = mu[:, None, 0] - pix[..., 0]  # (M, P)
        dy = mu[:, None, 1] - pix[..., 1]
        con = proj.conics[gid]  # (M, 3); positive definite, so power ≤ 0
        power = (-0.5 * con[:, None, 0]) * dx * dx + (-0.5 * con[:, None, 2]) * dy * dy
        power = power - con[:, None, 1] * dx * dy
        alpha = torch.clamp(opacities[gid][:, None] * torch.exp(power), max=ALPHA_MAX)
        alpha = torch.where(alpha < ALPHA_MIN, 0.0, alpha)
        log_1m = torch.log1p(-alpha.to(torch.float64))  # (M, P)
        # segmented exclusive cumsum of log(1 − α) within each tile
        incl = torch.cumsum(log_1m, dim=0)
        excl = incl - log_1m
        seg_start = torch.ones_like(tid, dtype=torch.bool)
        seg_start[1:] = tid[1:] != tid[:-1]
        start_idx = torch.cummax(torch.where(seg_start, torch.arange(tid.numel()), 0), 0).values
        base = excl[start_idx]  # (M, P)
        log_t_incl = incl - base
        keep = log_t_incl >= log_t_min
        weight = torch.where(keep, alpha * torch.exp(excl - base).to(dtype), 0.0)  # (M, P)
        acc_rgb = acc_rgb.index_add(0, tid, weight[..., None] * colours[gid][:, None, :])
        acc_depth = acc_depth.index_add(0, tid, weight * proj.depths[gid][:, None])
        acc_log_t = acc_log_t.index_add(0, tid, torch.where(keep, log_1m, 0.0))
    t_final = torch.exp(acc_log_t).to(dtype)  # (T, P)
    acc_rgb = acc_rgb + t_final[..., None] * background
    return (
        _untile(acc_rgb, isect, width, height),
        _untile(acc_depth[..., None], isect, width, height)[..., 0],
        _untile((1.0 - t_final)[..., None], isect, width, height)[..., 0],
    )


def _untile(x: Tensor, isect: TileIntersections, width: int, height: int) -> Tensor:
    """(tiles, 256, K) → (H, W, K)."""
    k = x.shape[-1]
    img = x.reshape(isect.tiles_y, isect.tiles_x, TILE, TILE, k).permute(0, 2, 1, 3, 4)
    return img.reshape(isect.tiles_y * TILE, isect.tiles_x * TILE, k)[:height, :width]
