"""Fused numba kernels of the CPU 3DGS rasteriser: forward and hand-written backward (III-C).

The same stages and constants as the torch reference (``_project``, ``_sh``,
``_raster``) and the 3DGS CUDA rasteriser (graphdeco-inria/
diff-gaussian-rasterization: ``preprocessCUDA`` / ``renderCUDA`` forward,
``computeCov2DCUDA`` / ``preprocessCUDA`` / ``renderCUDA`` backward; gsplat's
``fully_fused_projection`` and ``rasterize_to_pixels`` derive the same
gradients), written as loops:

1. ``project_forward`` (parallel over Gaussians): p = R·μ + t, cull z ≤ 0.2;
   Σ = R(q)·diag(eˢ)²·R(q)ᵀ; EWA Σ' = J·W·Σ·Wᵀ·Jᵀ + 0.3·I with x/z, y/z clamped
   to ±1.3·tan(fov/2); conic Σ'⁻¹; radius ceil(3·√λmax); SH colour (degree
   0–3) + 0.5 clamped at 0; α₀ = sigmoid(o) (× √(det Σ'₀/det Σ') when
   antialiased). It writes the compositing's per-Gaussian constants
   (:func:`_pack_row`: α ≥ 1/255 footprint level, half height and half width,
   ln α₀, e^(−c), e^(−b), colour, depth) once per Gaussian, not once per
   intersection, in one contiguous row each, and the Gaussian's tiles: those of
   the 3σ square that its α ≥ 1/255 box reaches (:func:`_ellipse_tiles`). For a
   map held fixed over many renders (tracking) Σ and the opacity terms can be
   read from :func:`map_constants` instead (the same bytes).
2. ``depth_order`` (radix sort of the visible Gaussians' depths) and
   ``bin_tiles``: counting sort of the depth-ordered visible Gaussians into
   16 × 16 tiles (each tile's list is then in depth order, ties by index), from
   the tile ranges ``project_forward`` wrote.
3. ``composite_forward`` (parallel over tiles): per Gaussian of the tile's list,
   over the rows and a window of 4, 8, 12 or 16 columns (lanes) covering its
   α ≥ 1/255 ellipse, α = min(0.99, α₀·exp(power)), skip α < 1/255, stop before
   T < 1e-4, blend colour, depth and 1; the tile stops when all its pixels have.
4. ``composite_backward`` (parallel over tiles): back to front per pixel,
   Tᵢ = Tᵢ₊₁/(1 − αᵢ) and the suffix sum Sᵢ = Σⱼ>ᵢ wⱼαⱼTⱼ (wⱼ = cⱼ·∂L/∂C + zⱼ·∂L/∂D),
   ∂L/∂αᵢ = Tᵢwᵢ − (Sᵢ + T_final·(bg·∂L/∂C − ∂L/∂A))/(1 − αᵢ); then through
   power to the 2D mean and conic. One gradient row per (tile, Gaussian)
   intersection, summed per Gaussian in list order (``reduce_intersections``,
   parallel over ranges of Gaussians: the same bytes for any thread count).
5. ``project_backward`` (parallel over Gaussians): conic → Σ' → (J, W, Σ) →
   (p, q, s) → (μ, q, log s, pose), SH → (coefficients, view direction → μ,
   camera centre); with ``params`` False (only the pose needs a gradient, as in
   tracking) the scale, rotation and SH-coefficient stages are skipped. The
   pose's shares are summed per chunk of Gaussians inside the kernel.

All arithmetic is float64 (inputs are converted at the ``torch.autograd.Function``
boundary, outputs converted back), so float32 and float64 maps give the same
discrete decisions (radius, tiles, skips) as the float64 torch reference.

How the compositing is made fast (issue 11, third pass). The lane loops of
stages 3 and 4 are written so that LLVM vectorises them (4 float64 lanes per
AVX2 instruction, no branches: selects): exp(power) on a Gaussian's first row
from a polynomial e^x (:func:`_exp`; math.exp is a libm call per lane, and this
numba has no SVML), then down each column by two products per row (power is
quadratic: e ← e·ry, ry ← ry·e^(−c)) instead of an exp per pixel; the state of a
tile lives in one buffer at constant distances (see ``O_T``…), so the compiler
proves the lanes independent without run-time overlap checks (with separate
arrays it emitted ~100 comparisons per row). A lane is only visited if it lies
in the Gaussian's α ≥ 1/255 bounding box (ellipse dᵀΣ'⁻¹d ≤ 2·ln(255·α₀),
widened by 0.01 px); every pixel outside it has α < 1/255 and would be skipped
anyway, and inside it the α test is the reference's. The table row of the list
entry four ahead is prefetched (``llvm.prefetch``): a tile's list visits random
rows of a table that outgrows the L2 cache (50k Gaussians: 6.4 MB).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, prange
from numba.core import cgutils
from numba.core import types as nb_types
from numba.extending import intrinsic

__all__ = [
    "N_GRAD",
    "N_CONST",
    "map_constants",
    "project_forward",
    "depth_order",
    "bin_tiles",
    "composite_forward",
    "composite_backward",
    "reduce_intersections",
    "project_backward",
]

NEAR_PLANE = 0.2
LOW_PASS = 0.3
FOV_CLAMP = 1.3
TILE = 16
ALPHA_MIN = 1.0 / 255.0
ALPHA_MAX = 0.99
T_MIN = 1e-4
BOX_MARGIN = 0.01  # px
# LLVM may contract a·b + c and reorder the per-Gaussian sums; no inf/nan assumptions
_FAST = {"contract", "reassoc", "nsz", "arcp"}
# e^x as arithmetic (:func:`_exp`): log2(e), ln 2 in two parts (Cody–Waite), 1/k!
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12 = (
    1.0 / math.factorial(k) for k in range(3, 13)
)
_CHUNK = 256  # Gaussians per parallel work item (scratch arrays reused)

# columns of a Gaussian's 2D gradient row: u, v, conic a, b, c, r, g, b, α₀, z
N_GRAD = 10
# columns of a Gaussian's row in the compositing's table (:func:`_pack_row`)
(S_U, S_V, S_A, S_B, S_C, S_OP, S_LOP, S_LEVEL, S_HY, S_HX, S_QY, S_S,
 S_R, S_G, S_BL, S_Z) = range(16)  # fmt: skip
N_SPLAT = 16  # a row is two 64-byte cache lines

SH_C0 = 0.28209479177387814
SH_C1 = 0.4886025119029199
SH_C2_0 = 1.0925484305920792
SH_C2_1 = -1.0925484305920792
SH_C2_2 = 0.31539156525252005
SH_C2_3 = -1.0925484305920792
SH_C2_4 = 0.5462742152960396
SH_C3_0 = -0.5900435899266435
SH_C3_1 = 2.890611442640554
SH_C3_2 = -0.4570457994644658
SH_C3_3 = 0.3731763325901154
SH_C3_4 = -0.4570457994644658
SH_C3_5 = 1.445305721320277
SH_C3_6 = -0.5900435899266435


# -- per-Gaussian pieces --------------------------------------------------------


@njit(cache=True, inline="always", error_model="numpy")
def _rotmat(qw, qx, qy, qz, out):
    """R(q) of a unit quaternion (w, x, y, z) into ``out`` (3, 3)."""
    out[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
    out[0, 1] = 2.0 * (qx * qy - qw * qz)
    out[0, 2] = 2.0 * (qx * qz + qw * qy)
    out[1, 0] = 2.0 * (qx * qy + qw * qz)
    out[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
    out[1, 2] = 2.0 * (qy * qz - qw * qx)
    out[2, 0] = 2.0 * (qx * qz - qw * qy)
    out[2, 1] = 2.0 * (qy * qz + qw * qx)
    out[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)


@njit(cache=True, inline="always", error_model="numpy")
def _sh_basis(x, y, z, n_coeffs, out):
    """Real SH basis (3DGS order and constants) at unit direction (x, y, z)."""
    out[0] = SH_C0
    if n_coeffs > 1:
        out[1] = -SH_C1 * y
        out[2] = SH_C1 * z
        out[3] = -SH_C1 * x
    if n_coeffs > 4:
        xx, yy, zz = x * x, y * y, z * z
        out[4] = SH_C2_0 * x * y
        out[5] = SH_C2_1 * y * z
        out[6] = SH_C2_2 * (2.0 * zz - xx - yy)
        out[7] = SH_C2_3 * x * z
        out[8] = SH_C2_4 * (xx - yy)
    if n_coeffs > 9:
        out[9] = SH_C3_0 * y * (3.0 * xx - yy)
        out[10] = SH_C3_1 * x * y * z
        out[11] = SH_C3_2 * y * (4.0 * zz - xx - yy)
        out[12] = SH_C3_3 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy)
        out[13] = SH_C3_4 * x * (4.0 * zz - xx - yy)
        out[14] = SH_C3_5 * z * (xx - yy)
        out[15] = SH_C3_6 * x * (xx - 3.0 * yy)


@njit(cache=True, inline="always", error_model="numpy")
def _sh_basis_grad(x, y, z, n_coeffs, gb):
    """Σₖ gbₖ·∇Yₖ(x, y, z): the basis gradients weighted by ``gb``, as (gx, gy, gz)."""
    gx = 0.0
    gy = 0.0
    gz = 0.0
    if n_coeffs > 1:
        gy += -SH_C1 * gb[1]
        gz += SH_C1 * gb[2]
        gx += -SH_C1 * gb[3]
    if n_coeffs > 4:
        gx += SH_C2_0 * y * gb[4]
        gy += SH_C2_0 * x * gb[4]
        gy += SH_C2_1 * z * gb[5]
        gz += SH_C2_1 * y * gb[5]
        gx += -2.0 * SH_C2_2 * x * gb[6]
        gy += -2.0 * SH_C2_2 * y * gb[6]
        gz += 4.0 * SH_C2_2 * z * gb[6]
        gx += SH_C2_3 * z * gb[7]
        gz += SH_C2_3 * x * gb[7]
        gx += 2.0 * SH_C2_4 * x * gb[8]
        gy += -2.0 * SH_C2_4 * y * gb[8]
    if n_coeffs > 9:
        xx, yy, zz = x * x, y * y, z * z
        gx += SH_C3_0 * 6.0 * x * y * gb[9]
        gy += SH_C3_0 * (3.0 * xx - 3.0 * yy) * gb[9]
        gx += SH_C3_1 * y * z * gb[10]
        gy += SH_C3_1 * x * z * gb[10]
        gz += SH_C3_1 * x * y * gb[10]
        gx += SH_C3_2 * (-2.0 * x * y) * gb[11]
        gy += SH_C3_2 * (4.0 * zz - xx - 3.0 * yy) * gb[11]
        gz += SH_C3_2 * 8.0 * y * z * gb[11]
        gx += SH_C3_3 * (-6.0 * x * z) * gb[12]
        gy += SH_C3_3 * (-6.0 * y * z) * gb[12]
        gz += SH_C3_3 * (6.0 * zz - 3.0 * xx - 3.0 * yy) * gb[12]
        gx += SH_C3_4 * (4.0 * zz - 3.0 * xx - yy) * gb[13]
        gy += SH_C3_4 * (-2.0 * x * y) * gb[13]
        gz += SH_C3_4 * 8.0 * x * z * gb[13]
        gx += SH_C3_5 * 2.0 * x * z * gb[14]
        gy += SH_C3_5 * (-2.0 * y * z) * gb[14]
        gz += SH_C3_5 * (xx - yy) * gb[14]
        gx += SH_C3_6 * (3.0 * xx - 3.0 * yy) * gb[15]
        gy += SH_C3_6 * (-6.0 * x * y) * gb[15]
    return gx, gy, gz


@njit(cache=True, inline="always", error_model="numpy")
def _camera_point(means, i, view):
    x = view[0, 0] * means[i, 0] + view[0, 1] * means[i, 1] + view[0, 2] * means[i, 2] + view[0, 3]
    y = view[1, 0] * means[i, 0] + view[1, 1] * means[i, 1] + view[1, 2] * means[i, 2] + view[1, 3]
    z = view[2, 0] * means[i, 0] + view[2, 1] * means[i, 1] + view[2, 2] * means[i, 2] + view[2, 3]
    return x, y, z


@njit(cache=True, inline="always", error_model="numpy")
def _sigma3d(quats, log_scales, i, rg, m, sigma):
    """Fill R(q), M = R·diag(s) and Σ = M·Mᵀ of Gaussian ``i``."""
    qw, qx, qy, qz = quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3]
    qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    _rotmat(qw / qn, qx / qn, qy / qn, qz / qn, rg)
    for a in range(3):
        for b in range(3):
            m[a, b] = rg[a, b] * math.exp(log_scales[i, b])
    for a in range(3):
        for b in range(3):
            sigma[a, b] = m[a, 0] * m[b, 0] + m[a, 1] * m[b, 1] + m[a, 2] * m[b, 2]


@njit(cache=True, inline="always", error_model="numpy")
def _cov2d_of(sigma, view, jac, t):
    """Fill T = J·W; return (Σ'₀₀, Σ'₀₁, Σ'₁₁) = T·Σ·Tᵀ before the low-pass."""
    for r in range(2):
        for b in range(3):
            t[r, b] = jac[r, 0] * view[0, b] + jac[r, 1] * view[1, b] + jac[r, 2] * view[2, b]
    c00 = 0.0
    c01 = 0.0
    c11 = 0.0
    for a in range(3):
        for b in range(3):
            c00 += t[0, a] * sigma[a, b] * t[0, b]
            c01 += t[0, a] * sigma[a, b] * t[1, b]
            c11 += t[1, a] * sigma[a, b] * t[1, b]
    return c00, c01, c11


@njit(cache=True, inline="always", error_model="numpy")
def _cov2d(quats, log_scales, i, view, jac, rg, m, t, sigma, consts):
    """Σ of Gaussian ``i`` (from ``consts`` when it holds the map's rows, else computed, filling
    R(q) and M), then :func:`_cov2d_of`."""
    if consts.shape[0] > i:
        for a in range(3):
            for b in range(3):
                sigma[a, b] = consts[i, 3 * a + b]
    else:
        _sigma3d(quats, log_scales, i, rg, m, sigma)
    return _cov2d_of(sigma, view, jac, t)


@njit(cache=True, inline="always", error_model="numpy")
def _jacobian(x, y, z, fx, fy, lim_x, lim_y, jac):
    """EWA Jacobian at the clamped x/z, y/z; returns (tx, ty, x clamped?, y clamped?)."""
    tx = x / z
    ty = y / z
    cl_x = tx < -lim_x or tx > lim_x
    cl_y = ty < -lim_y or ty > lim_y
    tx = min(max(tx, -lim_x), lim_x)
    ty = min(max(ty, -lim_y), lim_y)
    jac[0, 0] = fx / z
    jac[0, 1] = 0.0
    jac[0, 2] = -fx * tx / z
    jac[1, 0] = 0.0
    jac[1, 1] = fy / z
    jac[1, 2] = -fy * ty / z
    return tx, ty, cl_x, cl_y


# -- 1. projection -------------------------------------------------------------


# columns of a fixed map's per-Gaussian constants (:func:`map_constants`): Σ row-major (0–8),
# α₀ = sigmoid(o), ln α₀, the α ≥ 1/255 level 2·ln(255·α₀)
C_OP, C_LOP, C_LEVEL = 9, 10, 11
N_CONST = 12


@njit(cache=True, inline="always", error_model="numpy")
def _alpha0(logits, i, consts):
    """α₀ = sigmoid(o) of Gaussian ``i``: read from ``consts`` when it holds the map's rows."""
    if consts.shape[0] > i:
        return consts[i, C_OP]
    return 1.0 / (1.0 + math.exp(-logits[i]))


@njit(parallel=True, cache=True, error_model="numpy")
def map_constants(quats, log_scales, logits):
    """The pose-independent per-Gaussian constants of a fixed map, (N, ``N_CONST``).

    Σ = R(q)·diag(eˢ)²·R(q)ᵀ, α₀ = sigmoid(o) and its two logarithms the
    compositing's table holds (:func:`_opacity_logs`), computed by the same
    code as in :func:`project_forward` and :func:`project_backward`, so a pass
    given them (``consts``) produces the same bytes as one without. Tracking
    renders one fixed map ~100 times per frame: these are a third of the
    projection's transcendental calls (3 exp, 1 sqrt of Σ; the sigmoid's exp;
    2 logs) and its 3 × 3 products.
    """
    n = quats.shape[0]
    out = np.empty((n, N_CONST))
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for chunk in prange(n_chunks):
        rg = np.empty((3, 3))
        m = np.empty((3, 3))
        sigma = np.empty((3, 3))
        for i in range(chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK)):
            _sigma3d(quats, log_scales, i, rg, m, sigma)
            for a in range(3):
                for b in range(3):
                    out[i, 3 * a + b] = sigma[a, b]
            op = _alpha0(logits, i, out[:0])
            level, lop = _opacity_logs(op)
            out[i, C_OP] = op
            out[i, C_LOP] = lop
            out[i, C_LEVEL] = level
    return out


@njit(parallel=True, cache=True, error_model="numpy")
def project_forward(
    means, quats, log_scales, logits, sh, n_coeffs, view, campos,
    fx, fy, cx, cy, width, height, antialiased, radii, splats, rects, consts,
):  # fmt: skip
    """Project N Gaussians into ``radii`` (N,) (0 = culled), the compositing's table and tiles.

    ``splats`` (N, ``N_SPLAT``): one contiguous row per Gaussian (:func:`_pack_row`;
    only the depth column ``S_Z`` is written for a culled Gaussian); ``rects``
    (N, 4) int: the inclusive tile range (tx0, tx1, ty0, ty1) of :func:`_tile_rect`
    cut to :func:`_ellipse_tiles` (empty for a culled Gaussian), so the serial
    binning reads 32 bytes per Gaussian.
    ``consts``: the map's :func:`map_constants` (N rows), or an empty (0, ``N_CONST``)
    array to compute them here.
    """
    n = means.shape[0]
    lim_x = FOV_CLAMP * width / (2.0 * fx)
    lim_y = FOV_CLAMP * height / (2.0 * fy)
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for chunk in prange(n_chunks):
        jac = np.empty((2, 3))
        rg = np.empty((3, 3))
        m = np.empty((3, 3))
        t = np.empty((2, 3))
        sigma = np.empty((3, 3))
        basis = np.empty(16)
        for i in range(chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK)):
            _project_one(
                i, means, quats, log_scales, logits, sh, n_coeffs, view, campos,
                fx, fy, cx, cy, width, height, antialiased, lim_x, lim_y,
                radii, splats, rects, jac, rg, m, t, sigma, basis, consts,
            )  # fmt: skip


@njit(cache=True, error_model="numpy")
def _project_one(
    i, means, quats, log_scales, logits, sh, n_coeffs, view, campos,
    fx, fy, cx, cy, width, height, antialiased, lim_x, lim_y,
    radii, splats, rects, jac, rg, m, t, sigma, basis, consts,
):  # fmt: skip
    if True:
        radii[i] = 0
        rects[i, 0] = 0
        rects[i, 1] = -1
        rects[i, 2] = 0
        rects[i, 3] = -1
        x, y, z = _camera_point(means, i, view)
        splats[i, S_Z] = z
        if not z > NEAR_PLANE:
            return
        _jacobian(x, y, z, fx, fy, lim_x, lim_y, jac)
        c00, c01, c11 = _cov2d(quats, log_scales, i, view, jac, rg, m, t, sigma, consts)
        a = c00 + LOW_PASS
        b = c01
        c = c11 + LOW_PASS
        det = a * c - b * b
        if not det > 0.0:
            return
        u = fx * x / z + cx
        v = fy * y / z + cy
        mid = 0.5 * (a + c)
        lam = mid + math.sqrt(max(mid * mid - det, 0.1))
        r = math.ceil(3.0 * math.sqrt(lam))
        if not (u + r > -0.5 and u - r < width - 0.5 and v + r > -0.5 and v - r < height - 0.5):
            return
        if r <= 0:
            return
        radii[i] = r
        cached = consts.shape[0] > i
        op = _alpha0(logits, i, consts)
        if antialiased:
            det0 = c00 * c11 - b * b
            op *= math.sqrt(max(det0 / det, 0.0) + 1e-30)
        if cached and not antialiased:
            level, lop = consts[i, C_LEVEL], consts[i, C_LOP]
        else:
            level, lop = _opacity_logs(op)
        dx = means[i, 0] - campos[0]
        dy = means[i, 1] - campos[1]
        dz = means[i, 2] - campos[2]
        norm = max(math.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
        _sh_basis(dx / norm, dy / norm, dz / norm, n_coeffs, basis)
        row = splats[i]
        for ch in range(3):
            acc = 0.5
            for k in range(n_coeffs):
                acc += basis[k] * sh[i, k, ch]
            row[S_R + ch] = max(acc, 0.0)
        _pack_row(row, u, v, c / det, -b / det, a / det, op, level, lop)
        tx0, tx1, ty0, ty1 = _tile_rect(u, v, r, width, height)
        # only the tiles the α ≥ 1/255 box reaches (see _ellipse_tiles)
        ex0, ex1, ey0, ey1 = _ellipse_tiles(u, v, row[S_HX], row[S_HY], width, height)
        rects[i, 0] = max(tx0, ex0)
        rects[i, 1] = min(tx1, ex1)
        rects[i, 2] = max(ty0, ey0)
        rects[i, 3] = min(ty1, ey1)


# -- 2. tile binning and depth order ----------------------------------------------


@njit(cache=True, inline="always", error_model="numpy")
def _tile_rect(u, v, r, width, height):
    """(tx0, tx1, ty0, ty1) inclusive tiles of the square |p − μ'|∞ ≤ r; tx1 < tx0 if empty."""
    first_x = max(math.ceil(u - r), 0.0)
    first_y = max(math.ceil(v - r), 0.0)
    last_x = min(math.floor(u + r), width - 1.0)
    last_y = min(math.floor(v + r), height - 1.0)
    if first_x > width - 1 or first_y > height - 1 or last_x < 0 or last_y < 0 or r <= 0:
        return 0, -1, 0, -1
    # whole non-negative numbers here: integer division (a float // is a call to fmod; the
    # four of them cost ~1 ms per 20k Gaussians)
    return (int(first_x) // TILE, int(last_x) // TILE, int(first_y) // TILE, int(last_y) // TILE)


@njit(cache=True, inline="always", error_model="numpy")
def _ellipse_tiles(u, v, hx, hy, width, height):
    """(tx0, tx1, ty0, ty1) inclusive tiles holding a pixel of the Gaussian's α ≥ 1/255 box.

    The box is the one the compositing visits (:func:`_splat_rows`,
    :func:`_splat_lanes`: columns ⌈u − hx⌉…⌊u + hx⌋, rows ⌈v − hy⌉…⌊v + hy⌋).
    A tile of the 3σ square (:func:`_tile_rect`) outside it would be listed
    and then skipped by the compositing (no row or lane of it is visited, its
    gradient row is 0), so binning only the tiles in both gives the same
    images and gradients with fewer list entries: ~22 % fewer on the
    benchmark's 20k cloud, more for maps of faint, elongated Gaussians (the 3σ
    square is drawn round the largest axis at any opacity). tx1 < tx0 if
    empty (α₀ < 1/255: hx, hy < 0).
    """
    first_x = max(math.ceil(u - hx), 0.0)
    first_y = max(math.ceil(v - hy), 0.0)
    last_x = min(math.floor(u + hx), width - 1.0)
    last_y = min(math.floor(v + hy), height - 1.0)
    if hx < 0.0 or hy < 0.0 or first_x > last_x or first_y > last_y:
        return 0, -1, 0, -1
    return (int(first_x) // TILE, int(last_x) // TILE, int(first_y) // TILE, int(last_y) // TILE)


_RADIX_BITS = 11  # digits of the depth sort: 6 passes over 64-bit keys, 2048 buckets


@njit(cache=True, error_model="numpy")
def depth_order(radii, splats):
    """The visible Gaussians (radius > 0) by increasing depth ``splats[:, S_Z]``, ties by index.

    The same order as ``numpy.argsort(depth[visible], kind="stable")``: an LSD
    radix sort (stable) of the depths' bit patterns, which order as the values do
    for positive floats (a visible Gaussian has z > 0.2). Passes whose digit is
    the same for every key (the exponent's, mostly) are skipped. ~4× faster than
    numpy's stable sort at 20k Gaussians, and no Python between projection and binning.
    """
    n = radii.shape[0]
    n_vis = 0
    for i in range(n):
        if radii[i] > 0:
            n_vis += 1
    depth = np.empty(n_vis)
    order = np.empty(n_vis, dtype=np.int64)
    j = 0
    for i in range(n):
        if radii[i] > 0:
            depth[j] = splats[i, S_Z]
            order[j] = i
            j += 1
    keys = depth.view(np.uint64)
    tmp_keys = np.empty_like(keys)
    tmp_order = np.empty_like(order)
    n_buckets = 1 << _RADIX_BITS
    mask = np.uint64(n_buckets - 1)
    counts = np.empty(n_buckets, dtype=np.int64)
    for shift in range(0, 64, _RADIX_BITS):
        sh = np.uint64(shift)
        counts[:] = 0
        for j in range(n_vis):
            counts[(keys[j] >> sh) & mask] += 1
        if n_vis == 0 or counts[(keys[0] >> sh) & mask] == n_vis:
            continue  # one digit value: this pass would not move anything
        total = 0
        for d in range(n_buckets):
            c = counts[d]
            counts[d] = total
            total += c
        for j in range(n_vis):
            d = (keys[j] >> sh) & mask
            tmp_keys[counts[d]] = keys[j]
            tmp_order[counts[d]] = order[j]
            counts[d] += 1
        keys, tmp_keys = tmp_keys, keys
        order, tmp_order = tmp_order, order
    return order


@njit(cache=True, error_model="numpy")
def bin_tiles(order, rects, tiles_x, tiles_y):
    """Per-tile lists of Gaussians in ``order`` (depth order) by counting sort.

    ``rects`` (N, 4): each Gaussian's inclusive tile range (tx0, tx1, ty0, ty1)
    from :func:`project_forward` (:func:`_tile_rect`). Returns (offsets of shape
    (tiles + 1,), Gaussian ids of shape (M,)).
    """
    n_tiles = tiles_x * tiles_y
    counts = np.zeros(n_tiles + 1, dtype=np.int64)
    for g in order:
        tx0, tx1, ty0, ty1 = rects[g, 0], rects[g, 1], rects[g, 2], rects[g, 3]
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                counts[ty * tiles_x + tx + 1] += 1
    offsets = np.cumsum(counts)
    fill = offsets[:-1].copy()
    gids = np.empty(offsets[-1], dtype=np.int64)
    for g in order:
        tx0, tx1, ty0, ty1 = rects[g, 0], rects[g, 1], rects[g, 2], rects[g, 3]
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                t = ty * tiles_x + tx
                gids[fill[t]] = g
                fill[t] += 1
    return offsets, gids


# -- 3. compositing --------------------------------------------------------------


@njit(cache=True, inline="always", error_model="numpy")
def _opacity_logs(op):
    """(2·ln(255·α₀), ln α₀) of the compositing's table (0 and −1e300 where they do not apply)."""
    level = 2.0 * math.log(op / ALPHA_MIN) if op >= ALPHA_MIN else 0.0
    lop = math.log(op) if op > 0.0 else -1e300
    return level, lop


@njit(cache=True, inline="always", error_model="numpy")
def _pack_row(row, u, v, a, b, c, op, level, lop):
    """Fill a Gaussian's row of the compositing's table (colour and depth are written by the caller).

    The per-Gaussian constants of the compositing, computed once per Gaussian
    instead of once per (tile, Gaussian) intersection, and read from one row (two
    cache lines): 2D mean, conic (a, b, c), α₀ and ln α₀, the level
    2·ln(255·α₀) of the α ≥ 1/255 ellipse dᵀΣ'⁻¹d ≤ level and its half height and
    half width (negative, so no row is visited, when α₀ < 1/255), the row step
    e^(−c) and column factor e^(−b) of :func:`_start_lanes`; ``level`` and ``lop`` are
    :func:`_opacity_logs` of ``op``.
    """
    hy = -1.0
    hx = -1.0
    if op >= ALPHA_MIN:
        det = a * c - b * b
        hy = math.sqrt(max(level * a / det, 0.0)) + BOX_MARGIN
        hx = math.sqrt(max(level * c / det, 0.0)) + BOX_MARGIN
    row[S_U] = u
    row[S_V] = v
    row[S_A] = a
    row[S_B] = b
    row[S_C] = c
    row[S_OP] = op
    row[S_LOP] = lop
    row[S_LEVEL] = level
    row[S_HY] = hy
    row[S_HX] = hx
    row[S_QY] = math.exp(-c)
    row[S_S] = math.exp(-b)


@intrinsic
def _bits_to_f64(typingctx, x):
    """Reinterpret an int64's bits as a float64 (LLVM ``bitcast``; vectorises)."""
    sig = nb_types.float64(nb_types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.DoubleType())

    return sig, codegen


@intrinsic
def _prefetch_row(typingctx, arr, row):
    """Hint the CPU to load ``arr[row]`` (its first two cache lines) ahead of use (``llvm.prefetch``)."""
    sig = nb_types.void(arr, row)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        stride = context.get_constant(nb_types.intp, N_SPLAT)
        row_ptr = builder.gep(ary.data, [builder.mul(args[1], stride)])
        i8p, i32 = llvm_ir.IntType(8).as_pointer(), llvm_ir.IntType(32)
        fnty = llvm_ir.FunctionType(llvm_ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        read, locality, data = (llvm_ir.Constant(i32, v) for v in (0, 3, 1))
        for line in (0, 8):  # a row is two cache lines of 8 float64
            ptr = builder.gep(row_ptr, [context.get_constant(nb_types.intp, line)])
            builder.call(fn, [builder.bitcast(ptr, i8p), read, locality, data])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, inline="always", error_model="numpy")
def _exp(x):
    """e^x for x clamped to [−708, 708], as plain arithmetic so that loops over lanes vectorise.

    Cody–Waite reduction x = n·ln 2 + r (|r| ≤ ln 2 / 2, ln 2 split in two),
    degree-12 Taylor polynomial of e^r (truncation < 3e-16 relative), times
    2ⁿ built from its exponent bits. Relative error ≤ 4.4e-16 called alone; inlined
    into the fastmath lane loops LLVM may merge the two parts of ln 2, ≤ ~1e-14
    for |x| ≤ 700 (math.exp is a libm call per lane; there is no SVML in this numba).
    """
    v = min(max(x, -708.0), 708.0)
    n = np.floor(v * _LOG2E + 0.5)
    r = (v - n * _LN2_HI) - n * _LN2_LO
    p = _E12
    p = p * r + _E11
    p = p * r + _E10
    p = p * r + _E9
    p = p * r + _E8
    p = p * r + _E7
    p = p * r + _E6
    p = p * r + _E5
    p = p * r + _E4
    p = p * r + _E3
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    return p * _bits_to_f64((np.int64(n) + 1023) << 52)


@njit(cache=True, inline="always", error_model="numpy")
def _splat_rows(splats, g, y0, y1):
    """Rows (inclusive, within [y0, y1]) of the Gaussian's α ≥ 1/255 ellipse; ``py1 < py0`` if none."""
    v, hy = splats[g, S_V], splats[g, S_HY]
    return max(y0, int(math.ceil(v - hy))), min(y1, int(math.floor(v + hy)))


@njit(cache=True, inline="always", error_model="numpy")
def _splat_lanes(splats, g, x0):
    """First lane and number of lanes (0, 4, 8, 12 or 16) of the tile's columns that the
    Gaussian's α ≥ 1/255 ellipse reaches, widened to whole groups of four."""
    u, hx = splats[g, S_U], splats[g, S_HX]
    lo = max(0, int(math.ceil(u - hx)) - x0)
    hi = min(TILE, int(math.floor(u + hx)) - x0 + 1)
    if hi <= lo:
        return np.uint64(0), np.uint64(0)
    lo &= ~3
    hi = min(TILE, (hi + 3) & ~3)
    return np.uint64(lo), np.uint64(hi - lo)


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _start_lanes(st, b, lane0, nl, u, dy, ca, cb, cc, lop, s1):
    """α₀·exp(power) on the Gaussian's first row and its ratio to the next row's, per lane.

    power = −½(a·dx² + c·dy²) − b·dx·dy (dx = u − px, dy = v − py) is quadratic,
    so down a column exp(power) follows products: e ← e·ry, ry ← ry·e^(−c). The
    ratio is exp(c·dy − c/2 + b·dx), geometric along the row (factor e^(−b) per
    column: e^(−b·q) from its binary powers). Written to ``st[O_E + b + q]`` and
    ``st[O_Y + b + q]`` (b: the first row's pixel offset of lane 0 of the window).

    A lane whose power on the first row is below −600 is set to 0 for the whole
    walk: the conic's eigenvalues are ≤ 1/0.3 (the low-pass), so a pixel inside
    the ellipse (power ≥ −½·2·ln 255) on any row of the tile has power ≥ −472
    on every other row of its column (≤ 15 rows away) — such a lane never
    shows, and every lane that can show stays inside float64's exponent range.
    """
    dx0 = u - lane0
    r0 = _exp(cc * dy - 0.5 * cc + cb * dx0)
    s2 = s1 * s1
    s4 = s2 * s2
    s8 = s4 * s4
    one = np.uint64(1)
    for q in range(nl):
        dx = dx0 - np.float64(q)
        pw = -0.5 * (ca * dx * dx + cc * dy * dy) - cb * dx * dy
        e = _exp(pw + lop)
        st[O_E + b + q] = e if pw > -600.0 else 0.0
        f1 = s1 if q & one else 1.0
        f2 = s2 if (q >> one) & one else 1.0
        f4 = s4 if (q >> np.uint64(2)) & one else 1.0
        f8 = s8 if (q >> np.uint64(3)) & one else 1.0
        st[O_Y + b + q] = min(r0 * ((f1 * f2) * (f4 * f8)), 1e300)


# Layout of a tile's scratch buffer ``st`` (float64): per-pixel planes of TILE²
# entries, pixel p = row·TILE + column, and the lanes' exp(power) and row ratio
# planes, one row longer (a row's values are written one row down). Every access
# in a lane loop is st[constant + b + q] with one b per row, so LLVM sees
# constant distances between the planes, proves the lanes independent and
# vectorises without run-time overlap checks.
_NP = TILE * TILE
O_T = np.uint64(0)  # transmittance
O_R, O_G, O_B, O_Z = (np.uint64(k * _NP) for k in (1, 2, 3, 4))  # forward: Σ w·colour, Σ w·z
O_L, O_U = np.uint64(5 * _NP), np.uint64(6 * _NP)  # forward: still blending (1/0), list end
O_S, O_F = np.uint64(1 * _NP), np.uint64(2 * _NP)  # backward: suffix sum, T_final·(bg·∂C − ∂A)
O_GR, O_GG, O_GB, O_GD = (np.uint64(k * _NP) for k in (3, 4, 5, 6))  # backward: ∂L/∂(r, g, b, D)
O_UB = np.uint64(7 * _NP)  # backward: list end
O_E = np.uint64(8 * _NP)  # lanes: α₀·exp(power) (TILE² + TILE)
O_Y = np.uint64(9 * _NP + TILE)  # lanes: row ratio (TILE² + TILE)
_ST_SIZE = 10 * _NP + 2 * TILE
_T1 = np.uint64(TILE)
_AHEAD = 4  # list entries to prefetch ahead


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _blend_row(st, b, nl, qy, cr, cg, cbl, z, pos):
    """Front-to-back blending of one row's lanes; returns how many pixels stopped (T < 1e-4)."""
    stops = 0.0
    for q in range(nl):
        p = b + q
        e = st[O_E + p]
        ry = st[O_Y + p]
        st[O_E + _T1 + p] = e * ry
        st[O_Y + _T1 + p] = ry * qy
        al = min(ALPHA_MAX, e)
        t = st[O_T + p]
        t_next = t * (1.0 - al)
        live = st[O_L + p]
        shows = al >= ALPHA_MIN
        stop = live if (shows & (t_next < T_MIN)) else 0.0
        blend = live if (shows & (t_next >= T_MIN)) else 0.0
        w = al * t * blend
        st[O_R + p] += w * cr
        st[O_G + p] += w * cg
        st[O_B + p] += w * cbl
        st[O_Z + p] += w * z
        st[O_T + p] = t_next if blend > 0.0 else t
        st[O_L + p] = live - stop
        st[O_U + p] = pos if blend > 0.0 else st[O_U + p]
        stops += stop
    return stops


@njit(parallel=True, cache=True, error_model="numpy")
def composite_forward(
    offsets, gids, splats, background,
    tiles_x, width, height, rgb, depth, alpha, t_final, n_used,
):  # fmt: skip
    """Front-to-back blending of every tile; fills rgb, depth, alpha, T_final, n_used.

    ``n_used[y, x]`` is one past the last list position blended at the pixel.
    """
    n_tiles = offsets.shape[0] - 1
    for tile in prange(n_tiles):
        _composite_forward_tile(
            tile, offsets, gids, splats, background,
            tiles_x, width, height, rgb, depth, alpha, t_final, n_used,
        )  # fmt: skip


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _composite_forward_tile(
    tile, offsets, gids, splats, background,
    tiles_x, width, height, rgb, depth, alpha, t_final, n_used,
):  # fmt: skip
    """One tile of :func:`composite_forward`: per Gaussian of the list, its rows × lane window."""
    x0 = (tile % tiles_x) * TILE
    y0 = (tile // tiles_x) * TILE
    x1 = min(x0 + TILE, width) - 1
    y1 = min(y0 + TILE, height) - 1
    st = np.zeros(_ST_SIZE)
    n_live = 0.0
    for p in range(_NP):
        st[p] = 1.0  # T = 1
    for py in range(y0, y1 + 1):
        for px in range(x0, x1 + 1):
            st[O_L + np.uint64((py - y0) * TILE + px - x0)] = 1.0  # outside the image: 0
            n_live += 1.0
    start, end = offsets[tile], offsets[tile + 1]
    for k in range(start, end):
        if n_live == 0.0:  # every pixel of the tile has stopped
            break
        g = gids[k]
        if k + _AHEAD < end:
            _prefetch_row(splats, gids[k + _AHEAD])
        py0, py1 = _splat_rows(splats, g, y0, y1)
        off, nl = _splat_lanes(splats, g, x0)
        if py1 < py0 or nl == 0:
            continue
        u, v = splats[g, S_U], splats[g, S_V]
        ca, cb, cc = splats[g, S_A], splats[g, S_B], splats[g, S_C]
        lop, qy, s1 = splats[g, S_LOP], splats[g, S_QY], splats[g, S_S]
        cr, cg, cbl, z = splats[g, S_R], splats[g, S_G], splats[g, S_BL], splats[g, S_Z]
        b = np.uint64((py0 - y0) * TILE) + off
        lane0 = float(x0) + float(off)
        # one copy of the lane loop per window width, so each has a constant trip count
        if nl == 4:
            _start_lanes(st, b, lane0, np.uint64(4), u, v - py0, ca, cb, cc, lop, s1)
        elif nl == 8:
            _start_lanes(st, b, lane0, np.uint64(8), u, v - py0, ca, cb, cc, lop, s1)
        elif nl == 12:
            _start_lanes(st, b, lane0, np.uint64(12), u, v - py0, ca, cb, cc, lop, s1)
        else:
            _start_lanes(st, b, lane0, np.uint64(16), u, v - py0, ca, cb, cc, lop, s1)
        pos = float(k - start + 1)
        for _ in range(py0, py1 + 1):
            if nl == 4:
                n_live -= _blend_row(st, b, np.uint64(4), qy, cr, cg, cbl, z, pos)
            elif nl == 8:
                n_live -= _blend_row(st, b, np.uint64(8), qy, cr, cg, cbl, z, pos)
            elif nl == 12:
                n_live -= _blend_row(st, b, np.uint64(12), qy, cr, cg, cbl, z, pos)
            else:
                n_live -= _blend_row(st, b, np.uint64(16), qy, cr, cg, cbl, z, pos)
            b += _T1
    for py in range(y0, y1 + 1):
        for px in range(x0, x1 + 1):
            p = np.uint64((py - y0) * TILE + px - x0)
            t = st[O_T + p]
            rgb[py, px, 0] = st[O_R + p] + t * background[0]
            rgb[py, px, 1] = st[O_G + p] + t * background[1]
            rgb[py, px, 2] = st[O_B + p] + t * background[2]
            depth[py, px] = st[O_Z + p]
            alpha[py, px] = 1.0 - t
            t_final[py, px] = t
            n_used[py, px] = int(st[O_U + p])


@njit(parallel=True, cache=True, error_model="numpy")
def composite_backward(
    offsets, gids, splats, background,
    tiles_x, width, height, t_final, n_used, g_rgb, g_depth, g_alpha, g_isect, g_bg_tiles,
    opacity=True,
):  # fmt: skip
    """Gradients of the compositing, one row of ``N_GRAD`` per intersection into ``g_isect``.

    With ``opacity`` False the opacity column (8) is written as 0 instead of
    ∂L/∂α₀ (the caller needs it only for the opacity logits or the antialiased
    mode's compensation factor). A tile whose depth gradient is 0 at every pixel
    skips the depth terms (column 9 is then Σ w·0 = 0 exactly, as computed).
    """
    n_tiles = offsets.shape[0] - 1
    for tile in prange(n_tiles):
        _composite_backward_tile(
            tile, offsets, gids, splats, background,
            tiles_x, width, height, t_final, n_used, g_rgb, g_depth, g_alpha, g_isect, g_bg_tiles,
            opacity,
        )  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _unblend_row(st, b, nl, qy, cr, cg, cbl, z, pos, dx0, zd, op):
    """Back-to-front step of one row's lanes for list position ``pos``.

    Returns the row's Σ over lanes of (g, g·dx, g·dx², w·∂C/∂(r, g, b), w·∂D, ∂α·α₀e^power)
    with g = ∂L/∂power, w = α·T (the caller turns them into ∂L/∂(u, v, conic)).
    ``zd`` / ``op`` (constants at each call): with False the depth terms (∂D is 0
    at every pixel of the tile) / the opacity sum are left out (returned as 0).
    """
    g0 = g1 = g2 = 0.0
    s_r = s_g = s_bl = s_z = s_op = 0.0
    for q in range(nl):
        p = b + q
        raw = st[O_E + p]
        ry = st[O_Y + p]
        st[O_E + _T1 + p] = raw * ry
        st[O_Y + _T1 + p] = ry * qy
        al = min(ALPHA_MAX, raw)
        m = 1.0 if (al >= ALPHA_MIN) & (pos < st[O_UB + p]) else 0.0
        inv = 1.0 / (1.0 - al)
        t_old = st[O_T + p]
        t_i = t_old * inv  # Tᵢ = Tᵢ₊₁ / (1 − αᵢ)
        st[O_T + p] = t_i if m > 0.0 else t_old
        gr, gg, gb = st[O_GR + p], st[O_GG + p], st[O_GB + p]
        wt = al * t_i * m
        s_r += wt * gr
        s_g += wt * gg
        s_bl += wt * gb
        if zd:
            gd = st[O_GD + p]
            s_z += wt * gd
            w_i = cr * gr + cg * gg + cbl * gb + z * gd
        else:
            w_i = cr * gr + cg * gg + cbl * gb
        suffix = st[O_S + p]
        g_al = (t_i * w_i - (suffix + st[O_F + p]) * inv) * m
        st[O_S + p] = suffix + w_i * wt
        g_al = g_al if raw <= ALPHA_MAX else 0.0  # α clamped at 0.99: no gradient
        if op:
            s_op += g_al * raw
        g_pow = g_al * al
        dx = dx0 - np.float64(q)
        g0 += g_pow
        g1 += g_pow * dx
        g2 += g_pow * dx * dx
    return g0, g1, g2, s_r, s_g, s_bl, s_z, s_op


@njit(cache=True, inline="always", error_model="numpy", fastmath=_FAST)
def _unblend_width(st, b, nl, qy, cr, cg, cbl, z, pos, dx0, zd, op):
    """:func:`_unblend_row` with the window width as a constant (one loop copy per width)."""
    if nl == 4:
        return _unblend_row(st, b, np.uint64(4), qy, cr, cg, cbl, z, pos, dx0, zd, op)
    elif nl == 8:
        return _unblend_row(st, b, np.uint64(8), qy, cr, cg, cbl, z, pos, dx0, zd, op)
    elif nl == 12:
        return _unblend_row(st, b, np.uint64(12), qy, cr, cg, cbl, z, pos, dx0, zd, op)
    return _unblend_row(st, b, np.uint64(16), qy, cr, cg, cbl, z, pos, dx0, zd, op)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _composite_backward_tile(
    tile, offsets, gids, splats, background,
    tiles_x, width, height, t_final, n_used, g_rgb, g_depth, g_alpha, g_isect, g_bg_tiles,
    opacity,
):  # fmt: skip
    """One tile of :func:`composite_backward`.

    Back to front per pixel, Tᵢ = Tᵢ₊₁/(1 − αᵢ) and the suffix sum
    Sᵢ = Σⱼ>ᵢ wⱼαⱼTⱼ (wⱼ = cⱼ·∂L/∂C + zⱼ·∂L/∂D),
    ∂L/∂αᵢ = Tᵢwᵢ − (Sᵢ + T_final·(bg·∂L/∂C − ∂L/∂A))/(1 − αᵢ); then through
    power to the 2D mean and conic, summed over the tile's pixels.
    """
    x0 = (tile % tiles_x) * TILE
    y0 = (tile // tiles_x) * TILE
    x1 = min(x0 + TILE, width) - 1
    y1 = min(y0 + TILE, height) - 1
    start = offsets[tile]
    st = np.zeros(_ST_SIZE)  # pixels outside the image keep list end 0: never visited
    last = 0
    depth = False  # some pixel of the tile has a depth gradient
    for py in range(y0, y1 + 1):
        for px in range(x0, x1 + 1):
            p = np.uint64((py - y0) * TILE + px - x0)
            tf = t_final[py, px]
            st[O_T + p] = tf
            gbg = 0.0
            for ch in range(3):
                gbg += background[ch] * g_rgb[py, px, ch]
                g_bg_tiles[tile, ch] += tf * g_rgb[py, px, ch]
            st[O_GR + p] = g_rgb[py, px, 0]
            st[O_GG + p] = g_rgb[py, px, 1]
            st[O_GB + p] = g_rgb[py, px, 2]
            st[O_GD + p] = g_depth[py, px]
            depth |= g_depth[py, px] != 0.0
            st[O_F + p] = tf * (gbg - g_alpha[py, px])
            st[O_UB + p] = n_used[py, px]
            if st[O_GR + p] != 0.0 or st[O_GG + p] != 0.0 or st[O_GB + p] != 0.0:
                last = max(last, n_used[py, px])
            elif st[O_GD + p] != 0.0 or st[O_F + p] != 0.0:
                last = max(last, n_used[py, px])
    # a pixel whose loss gradient is 0 (e.g. masked out of tracking's photometric loss)
    # passes no gradient to its Gaussians: only lists up to the last pixel that does are walked
    for k in range(start + last, offsets[tile + 1]):  # never blended here, or no gradient
        for c in range(N_GRAD):
            g_isect[k, c] = 0.0
    for j in range(last - 1, -1, -1):
        k = start + j
        g = gids[k]
        if j >= _AHEAD:
            _prefetch_row(splats, gids[k - _AHEAD])
        py0, py1 = _splat_rows(splats, g, y0, y1)
        off, nl = _splat_lanes(splats, g, x0)
        s_u = s_v = s_a = s_b = s_c = 0.0
        s_r = s_g = s_bl = s_op = s_z = 0.0
        if py1 >= py0 and nl > 0:
            u, v = splats[g, S_U], splats[g, S_V]
            ca, cb, cc = splats[g, S_A], splats[g, S_B], splats[g, S_C]
            lop, qy, s1 = splats[g, S_LOP], splats[g, S_QY], splats[g, S_S]
            cr, cg, cbl, z = splats[g, S_R], splats[g, S_G], splats[g, S_BL], splats[g, S_Z]
            b = np.uint64((py0 - y0) * TILE) + off
            lane0 = float(x0) + float(off)
            if nl == 4:
                _start_lanes(st, b, lane0, np.uint64(4), u, v - py0, ca, cb, cc, lop, s1)
            elif nl == 8:
                _start_lanes(st, b, lane0, np.uint64(8), u, v - py0, ca, cb, cc, lop, s1)
            elif nl == 12:
                _start_lanes(st, b, lane0, np.uint64(12), u, v - py0, ca, cb, cc, lop, s1)
            else:
                _start_lanes(st, b, lane0, np.uint64(16), u, v - py0, ca, cb, cc, lop, s1)
            pos = float(j)
            dx0 = u - lane0
            for py in range(py0, py1 + 1):
                # the flags as constants: one loop copy per case, without the unused terms
                if depth:
                    if opacity:
                        r = _unblend_width(st, b, nl, qy, cr, cg, cbl, z, pos, dx0, True, True)
                    else:
                        r = _unblend_width(st, b, nl, qy, cr, cg, cbl, z, pos, dx0, True, False)
                elif opacity:
                    r = _unblend_width(st, b, nl, qy, cr, cg, cbl, z, pos, dx0, False, True)
                else:
                    r = _unblend_width(st, b, nl, qy, cr, cg, cbl, z, pos, dx0, False, False)
                b += _T1
                g0, g1, g2 = r[0], r[1], r[2]
                dy = v - py
                # ∂power/∂u = −(a·dx + b·dy), ∂/∂v = −(c·dy + b·dx), ∂/∂(a, b, c) = −(dx²/2, dx·dy, dy²/2)
                s_u -= ca * g1 + cb * dy * g0
                s_v -= cc * dy * g0 + cb * g1
                s_a -= 0.5 * g2
                s_b -= dy * g1
                s_c -= 0.5 * dy * dy * g0
                s_r += r[3]
                s_g += r[4]
                s_bl += r[5]
                s_z += r[6]
                s_op += r[7]
            if opacity:
                s_op /= splats[g, S_OP]
        row = g_isect[k]
        row[0] = s_u
        row[1] = s_v
        row[2] = s_a
        row[3] = s_b
        row[4] = s_c
        row[5] = s_r
        row[6] = s_g
        row[7] = s_bl
        row[8] = s_op
        row[9] = s_z


@njit(parallel=True, cache=True, error_model="numpy")
def reduce_intersections(gids, g_isect, n, n_parts=2):
    """Σ of the intersection rows per Gaussian, in list order (deterministic), (n, N_GRAD).

    ``n_parts`` workers each own a contiguous range of Gaussian indices, read the
    whole (sequential) id list and add only their own Gaussians' rows, in list
    order, so every Gaussian's sum is formed in the same order as by one serial
    pass: the same bytes for any ``n_parts``. (Each worker still reads all ids,
    8 bytes per intersection, but only its share of the 80-byte rows.)
    """
    out = np.empty((n, N_GRAD))
    m = gids.shape[0]
    size = (n + n_parts - 1) // n_parts
    for part in prange(n_parts):
        lo, hi = part * size, min(n, (part + 1) * size)
        for g in range(lo, hi):
            for c in range(N_GRAD):
                out[g, c] = 0.0
        for k in range(m):
            g = gids[k]
            if g >= lo and g < hi:
                for c in range(N_GRAD):
                    out[g, c] += g_isect[k, c]
    return out


# -- 5. projection backward -------------------------------------------------------


@njit(parallel=True, cache=True, error_model="numpy")
def project_backward(
    means, quats, log_scales, logits, sh, n_coeffs, view, campos,
    fx, fy, width, height, antialiased, radii, g2d, params,
    g_means, g_quats, g_log_scales, g_logits, g_sh, g_view_rows, g_campos_rows, consts,
):  # fmt: skip
    """Chain the per-Gaussian 2D gradients ``g2d`` (N, N_GRAD) back to the parameters.

    With ``params`` False (tracking: only the pose is optimised) the gradients of
    the Gaussians' own parameters are neither computed nor written (``g_quats``,
    ``g_log_scales``, ``g_logits`` and ``g_sh`` may then be empty arrays) and their
    stages (Σ → scale and rotation, SH coefficients) skipped; the pose's share is
    the same.

    ``g_view_rows`` (``n_pose_chunks(N)``, 12) receives each chunk of ``_CHUNK``
    Gaussians' share of ∂L/∂[R | t] (row-major 3 × 4, summed in index order),
    ``g_campos_rows`` (``n_pose_chunks(N)``, 3) of ∂L/∂(camera centre); the caller sums
    the chunks' rows (a fixed partition: the same bytes for any number of threads;
    summing N rows of 12 in numpy cost ~0.8 ms of a 20k tracking iteration).
    """
    n = means.shape[0]
    lim_x = FOV_CLAMP * width / (2.0 * fx)
    lim_y = FOV_CLAMP * height / (2.0 * fy)
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for chunk in prange(n_chunks):
        scratch = np.empty((8, 3, 3))
        basis = np.empty(16)
        g_basis = np.empty(16)
        for c in range(12):
            g_view_rows[chunk, c] = 0.0
        for c in range(3):
            g_campos_rows[chunk, c] = 0.0
        for i in range(chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK)):
            _project_one_backward(
                i, means, quats, log_scales, logits, sh, n_coeffs, view, campos,
                fx, fy, antialiased, lim_x, lim_y, radii, g2d[i], params,
                g_means, g_quats, g_log_scales, g_logits, g_sh,
                g_view_rows[chunk], g_campos_rows[chunk], scratch, basis, g_basis, consts,
            )  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _quat_backward(quats, i, g_rg, g_quats):
    """∂L/∂q of R(q/|q|) from ∂L/∂R (``g_rg``) into ``g_quats[i]``."""
    qw, qx, qy, qz = quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3]
    qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    w_, x_, y_, z_ = qw / qn, qx / qn, qy / qn, qz / qn
    gw = 2.0 * (
        -z_ * g_rg[0, 1] + y_ * g_rg[0, 2] + z_ * g_rg[1, 0]
        - x_ * g_rg[1, 2] - y_ * g_rg[2, 0] + x_ * g_rg[2, 1]
    )  # fmt: skip
    gqx = 2.0 * (
        y_ * g_rg[0, 1] + z_ * g_rg[0, 2] + y_ * g_rg[1, 0] - 2.0 * x_ * g_rg[1, 1]
        - w_ * g_rg[1, 2] + z_ * g_rg[2, 0] + w_ * g_rg[2, 1] - 2.0 * x_ * g_rg[2, 2]
    )  # fmt: skip
    gqy = 2.0 * (
        -2.0 * y_ * g_rg[0, 0] + x_ * g_rg[0, 1] + w_ * g_rg[0, 2] + x_ * g_rg[1, 0]
        + z_ * g_rg[1, 2] - w_ * g_rg[2, 0] + z_ * g_rg[2, 1] - 2.0 * y_ * g_rg[2, 2]
    )  # fmt: skip
    gqz = 2.0 * (
        -2.0 * z_ * g_rg[0, 0] - w_ * g_rg[0, 1] + x_ * g_rg[0, 2] + w_ * g_rg[1, 0]
        - 2.0 * z_ * g_rg[1, 1] + y_ * g_rg[1, 2] + x_ * g_rg[2, 0] + y_ * g_rg[2, 1]
    )  # fmt: skip
    dot = w_ * gw + x_ * gqx + y_ * gqy + z_ * gqz
    g_quats[i, 0] = (gw - w_ * dot) / qn
    g_quats[i, 1] = (gqx - x_ * dot) / qn
    g_quats[i, 2] = (gqy - y_ * dot) / qn
    g_quats[i, 3] = (gqz - z_ * dot) / qn


@njit(cache=True, error_model="numpy")
def _project_one_backward(
    i, means, quats, log_scales, logits, sh, n_coeffs, view, campos,
    fx, fy, antialiased, lim_x, lim_y, radii, g2d, params,
    g_means, g_quats, g_log_scales, g_logits, g_sh, g_view, g_campos,
    scratch, basis, g_basis, consts,
):  # fmt: skip
    """One Gaussian of :func:`project_backward`; adds its pose shares to ``g_view`` (12,)
    and ``g_campos`` (3,)."""
    if True:
        for c in range(3):
            g_means[i, c] = 0.0
        if params:  # without, these are not read (and may be empty)
            for c in range(3):
                g_log_scales[i, c] = 0.0
            for c in range(4):
                g_quats[i, c] = 0.0
            g_logits[i] = 0.0
            for k in range(sh.shape[1]):
                for c in range(3):
                    g_sh[i, k, c] = 0.0
        if radii[i] <= 0:
            return
        x, y, z = _camera_point(means, i, view)
        jac = scratch[0, :2]
        rg = scratch[1]
        m = scratch[2]
        t = scratch[3, :2]
        sigma = scratch[4]
        tx, ty, cl_x, cl_y = _jacobian(x, y, z, fx, fy, lim_x, lim_y, jac)
        # with ``params`` the stages below need R(q) and M: Σ is computed, not read
        c00, c01, c11 = _cov2d(
            quats, log_scales, i, view, jac, rg, m, t, sigma, consts if not params else consts[:0]
        )
        a = c00 + LOW_PASS
        b = c01
        c = c11 + LOW_PASS
        det = a * c - b * b
        gu, gv, g_ca, g_cb, g_cc = g2d[0], g2d[1], g2d[2], g2d[3], g2d[4]
        g_op, g_z = g2d[8], g2d[9]

        # opacity: α₀ = sigmoid(o) [· comp]
        sig = _alpha0(logits, i, consts)
        g_sig = g_op
        g_comp = 0.0
        det0 = c00 * c11 - b * b
        ratio = det0 / det
        comp = math.sqrt(max(ratio, 0.0) + 1e-30)
        if antialiased:
            g_sig = g_op * comp
            g_comp = g_op * sig
        if params:
            g_logits[i] = g_sig * sig * (1.0 - sig)

        # conic (c/det, −b/det, a/det) → (a, b, c)
        d2 = det * det
        g_a = g_ca * (-c * c / d2) + g_cb * (b * c / d2) + g_cc * (1.0 / det - a * c / d2)
        g_b = (
            g_ca * (2.0 * b * c / d2)
            + g_cb * (-1.0 / det - 2.0 * b * b / d2)
            + g_cc * (2.0 * a * b / d2)
        )
        g_c = g_ca * (1.0 / det - c * a / d2) + g_cb * (b * a / d2) + g_cc * (-a * a / d2)
        if antialiased and ratio >= 0.0:
            g_ratio = g_comp * 0.5 / comp
            g_det0 = g_ratio / det
            g_det = -g_ratio * det0 / d2
            g_a += g_det0 * c11 + g_det * c
            g_c += g_det0 * c00 + g_det * a
            g_b += -2.0 * b * (g_det0 + g_det)

        # Σ'₀ = T·Σ·Tᵀ: G = [[g_a, g_b/2], [g_b/2, g_c]], ∂Σ = TᵀGT, ∂T = 2·G·T·Σ
        g00, g01, g11 = g_a, 0.5 * g_b, g_c
        gt = scratch[5, :2]
        ts = scratch[6, :2]  # T·Σ
        for r in range(2):
            for q in range(3):
                ts[r, q] = t[r, 0] * sigma[0, q] + t[r, 1] * sigma[1, q] + t[r, 2] * sigma[2, q]
        for q in range(3):
            gt[0, q] = 2.0 * (g00 * ts[0, q] + g01 * ts[1, q])
            gt[1, q] = 2.0 * (g01 * ts[0, q] + g11 * ts[1, q])
        g_sigma = scratch[7]
        for p_ in range(3 if params else 0):
            for q in range(3):
                g_sigma[p_, q] = (
                    g00 * t[0, p_] * t[0, q]
                    + g01 * (t[0, p_] * t[1, q] + t[1, p_] * t[0, q])
                    + g11 * t[1, p_] * t[1, q]
                )
        # T = J·W: ∂J = ∂T·Wᵀ, ∂W += Jᵀ·∂T
        gj00 = gt[0, 0] * view[0, 0] + gt[0, 1] * view[0, 1] + gt[0, 2] * view[0, 2]
        gj02 = gt[0, 0] * view[2, 0] + gt[0, 1] * view[2, 1] + gt[0, 2] * view[2, 2]
        gj11 = gt[1, 0] * view[1, 0] + gt[1, 1] * view[1, 1] + gt[1, 2] * view[1, 2]
        gj12 = gt[1, 0] * view[2, 0] + gt[1, 1] * view[2, 1] + gt[1, 2] * view[2, 2]
        for p_ in range(3):
            for q in range(3):
                g_view[4 * p_ + q] += jac[0, p_] * gt[0, q] + jac[1, p_] * gt[1, q]
        # J(x, y, z) with tx, ty = clamp(x/z), clamp(y/z)
        zi = 1.0 / z
        gx = 0.0
        gy = 0.0
        gz = g_z
        gz += -fx * zi * zi * gj00 + fx * tx * zi * zi * gj02
        gz += -fy * zi * zi * gj11 + fy * ty * zi * zi * gj12
        g_tx = -fx * zi * gj02
        g_ty = -fy * zi * gj12
        if not cl_x:
            gx += g_tx * zi
            gz += -g_tx * x * zi * zi
        if not cl_y:
            gy += g_ty * zi
            gz += -g_ty * y * zi * zi
        # (u, v) = (fx·x/z + cx, fy·y/z + cy)
        gx += gu * fx * zi
        gy += gv * fy * zi
        gz += -(gu * fx * x + gv * fy * y) * zi * zi
        # p = W·μ + t
        for q in range(3):
            g_means[i, q] += view[0, q] * gx + view[1, q] * gy + view[2, q] * gz
        for q in range(3):
            g_view[q] += gx * means[i, q]
            g_view[4 + q] += gy * means[i, q]
            g_view[8 + q] += gz * means[i, q]
        g_view[3] += gx
        g_view[7] += gy
        g_view[11] += gz

        # Σ = M·Mᵀ, M = R(q)·diag(s): ∂M = 2·∂Σ·M
        g_rg = scratch[5]  # gt is no longer needed
        for p_ in range(3 if params else 0):
            for q in range(3):
                gm = 2.0 * (
                    g_sigma[p_, 0] * m[0, q] + g_sigma[p_, 1] * m[1, q] + g_sigma[p_, 2] * m[2, q]
                )
                s_q = math.exp(log_scales[i, q])
                g_rg[p_, q] = gm * s_q
                g_log_scales[i, q] += gm * rg[p_, q] * s_q
        if params:
            _quat_backward(quats, i, g_rg, g_quats)

        # colour = max(Σₖ Yₖ(d/|d|)·shₖ + 0.5, 0), d = μ − camera centre
        dx = means[i, 0] - campos[0]
        dy = means[i, 1] - campos[1]
        dz = means[i, 2] - campos[2]
        norm_raw = math.sqrt(dx * dx + dy * dy + dz * dz)
        norm = max(norm_raw, 1e-12)
        ux, uy, uz = dx / norm, dy / norm, dz / norm
        _sh_basis(ux, uy, uz, n_coeffs, basis)
        g_col = scratch[6, 2]
        for ch in range(3):
            acc = 0.5
            for k in range(n_coeffs):
                acc += basis[k] * sh[i, k, ch]
            g_col[ch] = g2d[5 + ch] if acc >= 0.0 else 0.0
        for k in range(n_coeffs):
            g_basis[k] = 0.0
            for ch in range(3):
                if params:
                    g_sh[i, k, ch] = basis[k] * g_col[ch]
                g_basis[k] += sh[i, k, ch] * g_col[ch]
        gux, guy, guz = _sh_basis_grad(ux, uy, uz, n_coeffs, g_basis)
        if norm_raw > 1e-12:
            dotu = ux * gux + uy * guy + uz * guz
            gdx = (gux - ux * dotu) / norm
            gdy = (guy - uy * dotu) / norm
            gdz = (guz - uz * dotu) / norm
        else:
            gdx, gdy, gdz = gux / norm, guy / norm, guz / norm
        g_means[i, 0] += gdx
        g_means[i, 1] += gdy
        g_means[i, 2] += gdz
        g_campos[0] -= gdx
        g_campos[1] -= gdy
        g_campos[2] -= gdz


def n_pose_chunks(n: int) -> int:
    """Rows of :func:`project_backward`'s pose-gradient outputs for ``n`` Gaussians."""
    return (n + _CHUNK - 1) // _CHUNK


def set_threads(n: int) -> None:
    """Use ``n`` numba threads (at most what numba was started with)."""
    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
