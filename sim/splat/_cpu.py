"""The fused CPU rasteriser as a ``torch.autograd.Function`` (the ``"cpu"`` backend of ``render``).

Forward and backward run the numba kernels of ``_cpu_kernels`` (see there for
the stages and their sources); torch only sees one differentiable operation

    (means, quats, log_scales, opacity_logits, sh, world_to_camera, camera centre,
     background) → (rgb, depth, alpha)

so the gradients reach every Gaussian parameter and, through the pose matrix
and the camera centre (computed from it in torch), the tracking twist. Memory
per frame is O(N + intersections + pixels): nothing scales with pixels × Gaussians.
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
import torch
from torch import Tensor

from . import _cpu_kernels as K
from ._camera import Camera
from ._gaussians import GaussianMap

__all__ = ["rasterise_cpu", "fixed_map_constants"]

_TILES_PER_TASK = 4  # dynamic schedule of the tile loops


def _start_numba_threads() -> None:
    """Start numba's thread pool with idle OpenMP workers that sleep, not spin.

    numba's OpenMP layer loads its own ``libgomp`` when the first parallel kernel
    runs, and libgomp reads ``OMP_WAIT_POLICY`` once, at load. By default its idle
    workers spin at every barrier, which on a busy 2-core machine takes the core
    the working thread needs (measured by raster4: a small parallel kernel, 20k
    Gaussians, 10.2 ms median with the default policy against 0.53 ms with
    ``PASSIVE``, the second core busy; no difference on an idle machine). So the
    pool is started here with ``PASSIVE`` set for that moment only: the process's
    environment (and torch's own, already loaded OpenMP runtime) is left as it was.
    An ``OMP_WAIT_POLICY`` the user set is kept; a pool already started is left alone.
    """
    from numba.np.ufunc import parallel

    # numba's private start-up hooks (present in numba 0.68); if a release renames them the pool
    # starts as numba starts it, at the first parallel kernel, with libgomp's default policy
    launch = getattr(parallel, "_launch_threads", None)
    if (
        launch is None
        or getattr(parallel, "_is_initialized", True)
        or "OMP_WAIT_POLICY" in os.environ
    ):
        return
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    try:
        launch()
    finally:
        del os.environ["OMP_WAIT_POLICY"]


def _numpy(t: Tensor, dtype=None) -> np.ndarray:
    """``t`` as a C-contiguous numpy array (a view where it can be one), cast by numpy to ``dtype``.

    Converted by numpy, not ``Tensor.to``: torch runs an element-wise cast over
    more than 32 768 elements on its intra-op thread pool, and on a busy 2-core
    machine waiting for the second thread costs ~4 ms per cast (measured, 20k
    Gaussians: the map's casts 20 ms wall with 2 torch threads, 0.5 ms in numpy).
    """
    return np.ascontiguousarray(t.detach().resolve_conj().resolve_neg().numpy(), dtype=dtype)


def _f64(t: Tensor) -> np.ndarray:
    """A C-contiguous float64 copy (or view, for float64 input) of ``t`` (:func:`_numpy`)."""
    return _numpy(t, np.float64)


def _sh_array(t: Tensor) -> np.ndarray:
    """The SH coefficients for the kernels: a C-contiguous float32 view or float64 array.

    The kernels use each SH coefficient only in a product with a float64 factor
    (the basis value or a colour gradient), so a float32 array gives the same
    float64 arithmetic as its float64 copy, without the copy (N × 48 values, the
    largest cast of a frame: 1.0 ms of a 20k tracking iteration on the loaded
    machine). numba compiles the projection kernels once more for it. Like the
    float64 view of a float64 map, it shares the parameter's memory: the map must
    not change in place between a forward pass and its backward (mapping steps
    the optimiser after the backward).
    """
    return _numpy(t) if t.dtype == torch.float32 else _f64(t)


_NUMPY_DTYPES = {torch.float32: np.dtype(np.float32), torch.float64: np.dtype(np.float64)}


def _tensor(a: np.ndarray, dtype: torch.dtype) -> Tensor:
    """``a`` as a torch tensor of ``dtype``, cast by numpy (see :func:`_f64`)."""
    np_dtype = _NUMPY_DTYPES.get(dtype)
    if np_dtype is None:
        np_dtype = torch.empty((), dtype=dtype).numpy().dtype
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np_dtype))


def _image_dtype(dtype: torch.dtype) -> np.dtype:
    """The numpy dtype the compositing kernels write the images in (and read their gradients in).

    float32 or float64 as the map's dtype: the kernels store each float64 result
    into a float32 array with the rounding of numpy's (and ``Tensor.to``'s) cast and
    read float32 gradients exactly, so the bytes are those of float64 images cast
    afterwards, without the casts (0.3–0.5 ms of a 20k tracking iteration: rgb,
    depth, alpha and their gradients). Other dtypes: float64, cast by :func:`_tensor`.
    """
    return np.dtype(np.float32) if dtype == torch.float32 else np.dtype(np.float64)


def _image_grads(grads, dtype: np.dtype, shapes) -> list[np.ndarray]:
    """The images' gradients as C-contiguous arrays of ``dtype`` (zeros where ``None``)."""
    if dtype == np.float32 and all(g is None or g.dtype == torch.float32 for g in grads):
        return [
            np.zeros(shape, dtype=dtype) if g is None else _numpy(g)
            for g, shape in zip(grads, shapes)
        ]  # fmt: skip
    return [np.zeros(shape) if g is None else _f64(g) for g, shape in zip(grads, shapes)]


class _Rasterise(torch.autograd.Function):
    @staticmethod
    def forward(ctx, means, quats, log_scales, logits, sh, view, campos, background, intr, mode,
                consts):
        fx, fy, cx, cy, width, height = intr
        antialiased = mode == "antialiased"
        arrays = [
            _f64(t) if t is not sh else _sh_array(t)
            for t in (means, quats, log_scales, logits, sh, view, campos, background)
        ]
        m64, q64, s64, o64, sh64, v64, c64, bg64 = arrays
        n, n_coeffs = m64.shape[0], sh64.shape[1]
        radii = np.empty(n, dtype=np.int64)
        splats = np.empty((n, K.N_SPLAT))
        rects = np.empty((n, 4), dtype=np.int64)
        K.project_forward(
            m64, q64, s64, o64, sh64, n_coeffs, v64, c64,
            fx, fy, cx, cy, width, height, antialiased, radii, splats, rects, consts,
        )  # fmt: skip
        order = K.depth_order(radii, splats)
        tiles_x, tiles_y = math.ceil(width / K.TILE), math.ceil(height / K.TILE)
        offsets, gids = K.bin_tiles(order, rects, tiles_x, tiles_y)
        img = _image_dtype(means.dtype)
        rgb = np.empty((height, width, 3), dtype=img)
        depth = np.empty((height, width), dtype=img)
        alpha = np.empty((height, width), dtype=img)
        t_final = np.empty((height, width))
        n_used = np.empty((height, width), dtype=np.int64)
        old_chunk = numba.set_parallel_chunksize(
            _TILES_PER_TASK
        )  # tiles' costs differ: hand out few at a time
        K.composite_forward(
            offsets, gids, splats, bg64,
            tiles_x, width, height, rgb, depth, alpha, t_final, n_used,
        )  # fmt: skip
        numba.set_parallel_chunksize(old_chunk)
        ctx.arrays = arrays
        ctx.frame = (radii, splats, offsets, gids, t_final, n_used)
        ctx.meta = (fx, fy, width, height, antialiased, tiles_x, n_coeffs, img)
        ctx.consts = consts
        ctx.dtypes = [
            t.dtype for t in (means, quats, log_scales, logits, sh, view, campos, background)
        ]
        dtype = means.dtype
        radii_t = torch.from_numpy(radii)
        ctx.mark_non_differentiable(radii_t)
        return _tensor(rgb, dtype), _tensor(depth, dtype), _tensor(alpha, dtype), radii_t

    @staticmethod
    def backward(ctx, g_rgb, g_depth, g_alpha, _g_radii):
        m64, q64, s64, o64, sh64, v64, c64, bg64 = ctx.arrays
        radii, splats, offsets, gids, t_final, n_used = ctx.frame
        fx, fy, width, height, antialiased, tiles_x, n_coeffs, img = ctx.meta
        n = m64.shape[0]
        # only the pose (tracking): skip the Gaussians' own parameter gradients
        params = any(ctx.needs_input_grad[:5])

        gr, gd, ga = _image_grads(
            (g_rgb, g_depth, g_alpha), img, ((height, width, 3), (height, width), (height, width))
        )
        g_isect = np.empty((gids.shape[0], K.N_GRAD))
        g_bg_tiles = np.zeros((offsets.shape[0] - 1, 3))
        old_chunk = numba.set_parallel_chunksize(_TILES_PER_TASK)
        K.composite_backward(
            offsets, gids, splats, bg64,
            tiles_x, width, height, t_final, n_used, gr, gd, ga, g_isect, g_bg_tiles,
            params or antialiased,  # ∂L/∂α₀ feeds the logits, or the pose through the compensation
        )  # fmt: skip
        numba.set_parallel_chunksize(old_chunk)
        g2d = K.reduce_intersections(gids, g_isect, n, numba.get_num_threads())
        g_means = np.empty((n, 3))
        m = n if params else 0  # pose only: the map's own gradients are not written
        g_quats = np.empty((m, 4))
        g_scales = np.empty((m, 3))
        g_logits = np.empty(m)
        g_sh = np.empty((m, *sh64.shape[1:]))
        g_view_rows = np.empty((K.n_pose_chunks(n), 12))
        g_campos_rows = np.empty((K.n_pose_chunks(n), 3))
        K.project_backward(
            m64, q64, s64, o64, sh64, n_coeffs, v64, c64,
            fx, fy, width, height, antialiased, radii, g2d, params,
            g_means, g_quats, g_scales, g_logits, g_sh, g_view_rows, g_campos_rows, ctx.consts,
        )  # fmt: skip
        g_view = np.zeros((4, 4))
        g_view[:3, :] = g_view_rows.sum(0).reshape(3, 4)
        grads = (g_means, g_quats, g_scales, g_logits, g_sh, g_view,
                 g_campos_rows.sum(0), g_bg_tiles.sum(0))  # fmt: skip
        out = [
            _tensor(g, dt) if need else None
            for g, dt, need in zip(grads, ctx.dtypes, ctx.needs_input_grad[:8])
        ]
        return (*out, None, None, None)


_NO_CONSTANTS = np.empty((0, K.N_CONST))


def fixed_map_constants(gmap: GaussianMap) -> np.ndarray:
    """The pose-independent per-Gaussian constants of ``gmap`` (Σ, α₀, its logarithms), (N, 12).

    For a map rendered many times unchanged at different poses (tracking: ~100
    renders of one fixed map per frame), :func:`rasterise_cpu` given them skips
    those stages of the projection and of the pose-only backward, with the same
    bytes (:func:`._cpu_kernels.map_constants`). They describe ``gmap`` as it is
    now: recompute after any change to its quaternions, scales or opacities.
    """
    return K.map_constants(_f64(gmap.quats), _f64(gmap.log_scales), _f64(gmap.opacity_logits))


def rasterise_cpu(
    gmap: GaussianMap, camera: Camera, background: Tensor, mode: str,
    constants: np.ndarray | None = None,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """rgb (H, W, 3), depth (H, W), alpha (H, W) and radii (N,) int64 of ``gmap`` seen by ``camera``.

    ``constants``: :func:`fixed_map_constants` of ``gmap`` (optional; the same outputs).
    """
    if constants is None:
        constants = _NO_CONSTANTS
    elif constants.shape != (len(gmap), K.N_CONST) or constants.dtype != np.float64:
        raise ValueError(
            f"constants must be fixed_map_constants(gmap), float64 ({len(gmap)}, {K.N_CONST}); "
            f"got {constants.dtype} {constants.shape}"
        )
    _start_numba_threads()
    dtype = gmap.means.dtype
    view = camera.world_to_camera.to(dtype)
    intr = (float(camera.fx), float(camera.fy), float(camera.cx), float(camera.cy),
            int(camera.width), int(camera.height))  # fmt: skip
    return _Rasterise.apply(
        gmap.means, gmap.quats, gmap.log_scales, gmap.opacity_logits, gmap.sh,
        view, camera.centre.to(dtype), background, intr, mode, constants,
    )  # fmt: skip
