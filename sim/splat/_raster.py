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

   The sequential loop is replaced by its closed form: per tile, Tᵢ₊₁ is the
   cumulative product of (1 − α) along the depth-sorted list, Tᵢ = Tᵢ₊₁/(1 − αᵢ)
   (α ≤ 0.99), and the early stop is the mask Tᵢ₊₁ ≥ 1e-4 (T only decreases,
   so the mask keeps exactly the Gaussians the loop would have blended). One
   batched product then sums αᵢTᵢ·(colour, depth, 1), the last giving the
   accumulated alpha 1 − T_final.

Depth is rendered as Σᵢ zᵢ αᵢ Tᵢ (MonoGS; divide by the accumulated alpha for
the mean surface depth) and alpha as 1 − T_final.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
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


def _chunks(counts: Tensor) -> list[Tensor]:
    """Non-empty tiles grouped, by increasing count, into batches of ≲ _CHUNK_ELEMENTS.

    A batch of T tiles whose largest list has K entries costs T·K·256 elements;
    sorting by count, and starting a new batch when K grows past 1.25 × the
    batch's shortest list, keeps the padding small.
    """
    tiles = torch.nonzero(counts).flatten()
    tiles = tiles[torch.argsort(counts[tiles], stable=True)]
    sizes = counts[tiles].tolist()
    out, start = [], 0
    for i, k in enumerate(sizes):
        too_big = (i + 1 - start) * k * TILE * TILE > _CHUNK_ELEMENTS
        too_padded = k > 1.25 * sizes[start] + 8
        if i > start and (too_big or too_padded):
            out.append(tiles[start:i])
            start = i
    if sizes:
        out.append(tiles[start:])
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

    Tiles are processed in batches of T tiles padded to the batch's longest
    list (K entries, padding has α = 0), as (T, K, 256) tensors.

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
    counts = torch.bincount(isect.tile_ids, minlength=n_tiles)  # (tiles,)
    offsets = torch.cumsum(counts, 0) - counts
    basis = _local_basis(dtype)  # (6, P)
    log_opac = torch.log(opacities.clamp_min(1e-30))  # (N,); finite gradients at α → 0
    # per Gaussian: colour, depth and 1, blended together (Σ αᵢTᵢ = 1 − T_final)
    blend = torch.cat([colours, proj.depths[:, None], torch.ones_like(proj.depths)[:, None]], 1)
    done_tiles, parts = [], []
    for tiles in _chunks(counts):
        k = int(counts[tiles[-1]])
        slot = torch.arange(k)
        valid = slot[None, :] < counts[tiles][:, None]  # (T, K)
        entry = torch.where(valid, offsets[tiles][:, None] + slot[None, :], 0)
        gid = isect.gauss_ids[entry]  # (T, K)
        origin = torch.stack([tiles % isect.tiles_x, tiles // isect.tiles_x], -1).to(dtype) * TILE
        coef = _power_coefficients(proj.means2d[gid] - origin[:, None, :], proj.conics[gid])
        coef[..., 0] = coef[..., 0] + log_opac[gid]  # log(o·exp(power))
        coef = torch.where(valid[..., None], coef, _PAD_COEF.to(dtype))  # (T, K, 6)
        # α = min(0.99, o·exp(power)), and 0 below 1/255
        alpha = torch.clamp(F.threshold(torch.exp(coef @ basis), ALPHA_MIN, 0.0), max=ALPHA_MAX)
        one_minus = 1.0 - alpha  # (T, K, P), ≥ 0.01
        t_after = torch.cumprod(one_minus, dim=1)  # T after each Gaussian
        weight = torch.where(t_after >= T_MIN, alpha * (t_after / one_minus), 0.0)  # αᵢ·Tᵢ
        parts.append(torch.einsum("tkp,tkc->tpc", weight, blend[gid]))  # (T, P, 5)
        done_tiles.append(tiles)
    acc = torch.zeros(n_tiles, TILE * TILE, 5, dtype=dtype)
    if done_tiles:
        acc = acc.index_add(0, torch.cat(done_tiles), torch.cat(parts))
    alpha_acc = acc[..., 4]
    rgb = acc[..., :3] + (1.0 - alpha_acc)[..., None] * background
    return (
        _untile(rgb, isect, width, height),
        _untile(acc[..., 3:4], isect, width, height)[..., 0],
        _untile(acc[..., 4:5], isect, width, height)[..., 0],
    )


# Padding entries: power = −1e4, so α = 0.
_PAD_COEF = torch.tensor([-1e4, 0.0, 0.0, 0.0, 0.0, 0.0])


def _local_basis(dtype: torch.dtype) -> Tensor:
    """Monomials (1, x, y, x², y², xy) of the pixel centres in tile coordinates, (6, P)."""
    offs = torch.arange(TILE, dtype=dtype)
    y, x = torch.meshgrid(offs, offs, indexing="ij")
    x, y = x.flatten(), y.flatten()
    return torch.stack([torch.ones_like(x), x, y, x * x, y * y, x * y])


def _power_coefficients(mu: Tensor, conics: Tensor) -> Tensor:
    """Coefficients of power(x, y) = −½(a·dx² + c·dy²) − b·dx·dy, d = μ − (x, y).

    In the monomials of ``_local_basis``; ``mu`` (…, 2) in tile coordinates,
    ``conics`` (…, 3) = (a, b, c). Returns (…, 6).
    """
    mx, my = mu[..., 0], mu[..., 1]
    a, b, c = conics[..., 0], conics[..., 1], conics[..., 2]
    return torch.stack(
        [
            -0.5 * (a * mx * mx + c * my * my) - b * mx * my,
            a * mx + b * my,
            c * my + b * mx,
            -0.5 * a,
            -0.5 * c,
            -b,
        ],
        dim=-1,
    )


def _untile(x: Tensor, isect: TileIntersections, width: int, height: int) -> Tensor:
    """(tiles, 256, K) → (H, W, K)."""
    k = x.shape[-1]
    img = x.reshape(isect.tiles_y, isect.tiles_x, TILE, TILE, k).permute(0, 2, 1, 3, 4)
    return img.reshape(isect.tiles_y * TILE, isect.tiles_x * TILE, k)[:height, :width]
