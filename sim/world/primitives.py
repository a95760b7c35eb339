"""Solid primitives of the facility (boxes and cylinders) and their exact geometry.

The facility is the union of convex primitives, so that MuJoCo collides it
with primitive geoms (it collides meshes only by their convex hull) and so
that distances and ray hits have closed forms:

* signed distance of a box with half extents ``h`` (local frame):
  ``q = |p| - h``; ``d = ||max(q, 0)|| + min(max(q_x, q_y, q_z), 0)``;
* signed distance of a cylinder of radius ``r`` and half length ``l`` along
  its local z: ``q = (sqrt(p_x² + p_y²) - r, |p_z| - l)``, same formula in 2D;
* rays against a box: the slab method (Kay & Kajiya 1986); against a
  cylinder: the quadratic of the infinite cylinder intersected with the slab
  of the caps.

These are the standard closed forms (e.g. I. Quilez, "distance functions",
iquilezles.org/articles/distfunctions). The union's distance is the minimum
over the primitives: exact for points in the water (outside every solid),
negative inside a solid with a magnitude that is a lower bound of the
penetration depth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from . import kernels

Kind = Literal["box", "cylinder"]


@dataclass(frozen=True)
class Primitive:
    """One solid of the facility.

    Attributes
    ----------
    kind : {"box", "cylinder"}
    center : ndarray of shape (3,)
        Centre in the world frame, m.
    rotation : ndarray of shape (3, 3)
        Local-to-world rotation. A cylinder's axis is its local z.
    size : ndarray of shape (3,)
        Box: half extents (hx, hy, hz), m. Cylinder: (radius, radius, half length), m.
    label : str
        What it is in the facility ("wall", "floor", "pipe", "tank", "beam", ...).
    """

    kind: Kind
    center: np.ndarray
    rotation: np.ndarray
    size: np.ndarray
    label: str = "solid"

    def aabb(self) -> np.ndarray:
        """Axis-aligned bounds, shape (2, 3): min and max corner, m."""
        if self.kind == "box":
            half = np.abs(self.rotation) @ self.size
        else:
            axis = self.rotation[:, 2]
            r, length = self.size[0], self.size[2]
            half = np.abs(axis) * length + r * np.sqrt(np.clip(1.0 - axis**2, 0.0, None))
        return np.stack([self.center - half, self.center + half])


def box(center, half_extents, *, label: str = "box", rotation=None) -> Primitive:
    """An axis-aligned (or rotated) box from its centre and half extents, m."""
    rot = np.eye(3) if rotation is None else np.asarray(rotation, float)
    return Primitive("box", np.asarray(center, float), rot, np.asarray(half_extents, float), label)


_AXIS_ROT = {
    "x": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "z": np.eye(3),
}


def cylinder(center, radius: float, half_length: float, axis: Literal["x", "y", "z"], *,
             label: str = "cylinder") -> Primitive:
    """A cylinder whose axis is the world ``axis``; radius and half length in m."""
    return Primitive("cylinder", np.asarray(center, float), _AXIS_ROT[axis].copy(),
                     np.array([radius, radius, half_length], float), label)


@dataclass(frozen=True)
class PrimitiveArrays:
    """The primitives stacked into arrays for vectorised queries (P primitives)."""

    is_box: np.ndarray  # [P] bool
    center: np.ndarray  # [P, 3]
    rotation: np.ndarray  # [P, 3, 3] local-to-world
    size: np.ndarray  # [P, 3]
    aabb_min: np.ndarray  # [P, 3]
    aabb_max: np.ndarray  # [P, 3]
    axis_aligned_box: np.ndarray = field(repr=False)  # [P] bool: box with identity rotation
    axis: np.ndarray = field(repr=False)  # [P] int: world axis of a cylinder (0, 1, 2), else -1
    fast_kind: np.ndarray = field(repr=False)  # [P] 0 aligned box, 1 axis cylinder, 2 rotated
    packed: np.ndarray = field(repr=False)  # [P, 25] all of it for sim.world.kernels

    @classmethod
    def from_primitives(cls, prims: tuple[Primitive, ...]) -> PrimitiveArrays:
        if not prims:
            raise ValueError("a facility needs at least one primitive")
        rot = np.stack([p.rotation for p in prims])
        is_box = np.array([p.kind == "box" for p in prims])
        bounds = np.stack([p.aabb() for p in prims])
        aligned = is_box & np.all(np.abs(rot - np.eye(3)) < 1e-12, axis=(1, 2))
        local_z = np.abs(rot[:, :, 2])  # world components of each local z axis
        axis = np.where(~is_box & (local_z.max(axis=1) > 1 - 1e-12), local_z.argmax(axis=1), -1)
        fast = np.where(aligned, 0, np.where(axis >= 0, 1, 2))
        center, size = np.stack([p.center for p in prims]), np.stack([p.size for p in prims])
        packed = kernels.pack(fast, is_box, axis, center, size, rot, bounds[:, 0], bounds[:, 1],
                              aligned)
        return cls(is_box, center, rot, size, bounds[:, 0], bounds[:, 1], aligned, axis, fast,
                   packed)

    def __len__(self) -> int:
        return len(self.is_box)


def signed_distance(points: np.ndarray, arr: PrimitiveArrays, idx: np.ndarray) -> np.ndarray:
    """Signed distance of each point to each selected primitive.

    Axis-aligned boxes and cylinders along a world axis (all that
    :mod:`sim.world.layout` makes) take a fast path without rotations.

    Parameters
    ----------
    points : ndarray of shape (M, 3)
        Query points, world frame, m.
    arr : PrimitiveArrays
    idx : ndarray of shape (K,) int
        Which primitives.

    Returns
    -------
    ndarray of shape (M, K)
        Signed distance, m (negative inside the solid).
    """
    out = np.empty((len(points), len(idx)))
    kind = arr.fast_kind[idx]
    for code, kernel in ((0, _aligned_boxes), (1, _axis_cylinders), (2, _rotated)):
        cols = np.nonzero(kind == code)[0]
        if cols.size:
            out[:, cols] = kernel(points, arr, idx[cols])
    return out


def signed_distance_facing(points: np.ndarray, normals: np.ndarray, cos_lim: float,
                           arr: PrimitiveArrays, idx: np.ndarray) -> np.ndarray:
    """As :func:`signed_distance`, but ``inf`` where the primitive is not in front of the point.

    Primitive j is in front of point p (unit normal n) when the direction
    from p to j's closest point makes an angle ≤ arccos(cos_lim) with n, or
    when p is inside j. Rotated primitives (not axis-aligned) always count.

    Parameters
    ----------
    points, normals : ndarray of shape (M, 3)
    cos_lim : float
    arr : PrimitiveArrays
    idx : ndarray of shape (K,) int

    Returns
    -------
    ndarray of shape (M, K)
        m.
    """
    return facing_distance(points, normals, cos_lim, FacingSet.of(arr, idx))


@dataclass(frozen=True)
class FacingSet:
    """Per-candidate-list constants of :func:`facing_distance`, gathered once.

    A broad-phase list serves many 90 Hz queries (:mod:`sim.world.facility`
    caches it), so the gathers by index and the kind masks are done once per
    list instead of once per query. Shapes: K candidates, Kb boxes, Kc
    cylinders, Kr rotated; row vectors are (1, K·).
    """

    n: int
    boxes: np.ndarray  # (Kb,) columns of the boxes
    box_c: tuple  # 3 × (1, Kb) centre components
    box_h: tuple  # 3 × (1, Kb) half sizes
    cyls: np.ndarray  # (Kc,)
    cyl_c: tuple  # 3 × (1, Kc)
    cyl_axis: tuple  # (axis == 0, axis == 1), each (1, Kc) bool
    cyl_r: np.ndarray  # (Kc,) radius
    cyl_h: np.ndarray  # (Kc,) half length
    rest: np.ndarray  # (Kr,) columns of the rotated solids
    rest_idx: np.ndarray  # (Kr,) their primitive indices
    arr: PrimitiveArrays

    @classmethod
    def of(cls, arr: PrimitiveArrays, idx: np.ndarray) -> FacingSet:
        kind = arr.fast_kind[idx]
        boxes = np.nonzero(kind == 0)[0]
        cyls = np.nonzero(kind == 1)[0]
        rest = np.nonzero(kind == 2)[0]
        bsub, csub = idx[boxes], idx[cyls]
        bc, bh, cc = arr.center[bsub], arr.size[bsub], arr.center[csub]
        axis = arr.axis[csub][None]
        return cls(len(idx), boxes, tuple(bc[None, :, i] for i in range(3)),
                   tuple(bh[None, :, i] for i in range(3)), cyls,
                   tuple(cc[None, :, i] for i in range(3)), (axis == 0, axis == 1),
                   arr.size[csub, 0], arr.size[csub, 2], rest, idx[rest], arr)


def facing_distance(points: np.ndarray, normals: np.ndarray, cos_lim: float,
                    fs: FacingSet) -> np.ndarray:
    """:func:`signed_distance_facing` on a prepared :class:`FacingSet`; shape (M, K), m."""
    out = np.empty((len(points), fs.n))
    nx, ny, nz = (normals[:, i : i + 1] for i in range(3))
    px, py, pz = (points[:, i : i + 1] for i in range(3))
    if fs.boxes.size:
        cx, cy, cz = fs.box_c
        comps = (px - cx, py - cy, pz - cz)
        q = [np.abs(d) - h for d, h in zip(comps, fs.box_h, strict=True)]
        # o: vector from the box's closest point to p
        o = [np.copysign(np.maximum(qi, 0.0), d) for qi, d in zip(q, comps, strict=True)]
        outside = np.sqrt(o[0] ** 2 + o[1] ** 2 + o[2] ** 2)
        sdf = outside + np.minimum(np.maximum(np.maximum(q[0], q[1]), q[2]), 0.0)
        facing = -(nx * o[0] + ny * o[1] + nz * o[2]) >= cos_lim * outside
        out[:, fs.boxes] = np.where(facing | (sdf <= 0.0), sdf, np.inf)
    if fs.cyls.size:
        cx, cy, cz = fs.cyl_c
        dx, dy, dz = px - cx, py - cy, pz - cz
        a0, a1 = fs.cyl_axis
        along = np.where(a0, dx, np.where(a1, dy, dz))
        n_along = np.where(a0, nx, np.where(a1, ny, nz))
        radial = np.sqrt(np.maximum(dx * dx + dy * dy + dz * dz - along * along, 0.0))
        qr = radial - fs.cyl_r
        qz = np.abs(along) - fs.cyl_h
        out_r, out_z = np.maximum(qr, 0.0), np.maximum(qz, 0.0)
        outside = np.hypot(out_r, out_z)
        sdf = outside + np.minimum(np.maximum(qr, qz), 0.0)
        n_radial = (nx * dx + ny * dy + nz * dz - n_along * along) / np.maximum(radial, 1e-300)
        facing = -(out_r * n_radial + out_z * np.sign(along) * n_along) >= cos_lim * outside
        out[:, fs.cyls] = np.where(facing | (sdf <= 0.0), sdf, np.inf)
    if fs.rest.size:
        out[:, fs.rest] = _rotated(points, fs.arr, fs.rest_idx)
    return out


def _components(points, arr, idx):
    c = arr.center[idx]
    return [points[:, i : i + 1] - c[None, :, i] for i in range(3)]  # 3 × [M, K]


def _aligned_boxes(points, arr, idx):
    # per-component (M, K) arrays: reductions over a trailing axis of 3 are slow in NumPy
    h = arr.size[idx]
    qx, qy, qz = (np.abs(d) - h[None, :, i] for i, d in enumerate(_components(points, arr, idx)))
    outside = np.sqrt(np.maximum(qx, 0.0) ** 2 + np.maximum(qy, 0.0) ** 2 + np.maximum(qz, 0.0) ** 2)
    return outside + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0)


def _axis_cylinders(points, arr, idx):
    dx, dy, dz = _components(points, arr, idx)
    axis = arr.axis[idx][None]
    along = np.where(axis == 0, dx, np.where(axis == 1, dy, dz))
    qr = np.sqrt(np.maximum(dx * dx + dy * dy + dz * dz - along * along, 0.0)) - arr.size[idx, 0]
    qz = np.abs(along) - arr.size[idx, 2]
    outside = np.sqrt(np.maximum(qr, 0.0) ** 2 + np.maximum(qz, 0.0) ** 2)
    return outside + np.minimum(np.maximum(qr, qz), 0.0)


def _rotated(points, arr, idx):
    diff = points[:, None, :] - arr.center[idx][None]  # [M, K, 3]
    rot = arr.rotation[idx]  # [K, 3, 3]
    local = (diff[..., 0:1] * rot[None, :, 0] + diff[..., 1:2] * rot[None, :, 1]
             + diff[..., 2:3] * rot[None, :, 2])  # [M, K, 3] = R^T (p - c)
    size = arr.size[idx]  # [K, 3]
    is_box = arr.is_box[idx]  # [K]
    q = np.abs(local) - size[None]
    d_box = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    qr = np.hypot(local[..., 0], local[..., 1]) - size[None, :, 0]
    qz = np.abs(local[..., 2]) - size[None, :, 2]
    d_cyl = np.hypot(np.maximum(qr, 0.0), np.maximum(qz, 0.0)) + np.minimum(np.maximum(qr, qz), 0.0)
    return np.where(is_box[None], d_box, d_cyl)


def closest_point(points: np.ndarray, arr: PrimitiveArrays, idx: np.ndarray) -> np.ndarray:
    """Closest point of primitive ``idx[i]`` to ``points[i]`` (the point itself if inside).

    Parameters
    ----------
    points : ndarray of shape (M, 3)
    arr : PrimitiveArrays
    idx : ndarray of shape (M,) int

    Returns
    -------
    ndarray of shape (M, 3)
        World frame, m.
    """
    rot = arr.rotation[idx]  # [M, 3, 3]
    local = np.einsum("mi,mij->mj", points - arr.center[idx], rot)
    size = arr.size[idx]
    box_q = np.clip(local, -size, size)
    radial = np.linalg.norm(local[:, :2], axis=1)
    scale = np.minimum(1.0, size[:, 0] / np.maximum(radial, 1e-300))
    cyl_q = np.column_stack([local[:, 0] * scale, local[:, 1] * scale,
                             np.clip(local[:, 2], -size[:, 2], size[:, 2])])
    q = np.where(arr.is_box[idx][:, None], box_q, cyl_q)
    return arr.center[idx] + np.einsum("mij,mj->mi", rot, q)


def aabb_distance(lo: np.ndarray, hi: np.ndarray, arr: PrimitiveArrays) -> np.ndarray:
    """Distance between the box [lo, hi] and every primitive's AABB, shape (P,), m."""
    gap = np.maximum(np.maximum(arr.aabb_min - hi, lo - arr.aabb_max), 0.0)
    return np.linalg.norm(gap, axis=1)


def ray_hits(origins: np.ndarray, directions: np.ndarray, arr: PrimitiveArrays,
             max_dist: float, *, compiled: bool = True) -> np.ndarray:
    """Distance along each ray to the first solid it meets (``inf`` if none within ``max_dist``).

    Parameters
    ----------
    origins, directions : ndarray of shape (M, 3)
        Ray origins (m) and unit directions, world frame.
    arr : PrimitiveArrays
    max_dist : float
        Longest distance that counts, m.
    compiled : bool, default=True
        Use the compiled broad phase of :mod:`sim.world.kernels` when numba is
        installed (the same results, bit for bit).

    Returns
    -------
    ndarray of shape (M,)
        Hit distance, m; 0 for a ray that starts inside a solid.
    """
    if kernels.AVAILABLE and compiled:
        result, ray_i, prim_j = kernels.ray_broad_phase(
            np.ascontiguousarray(origins, float), np.ascontiguousarray(directions, float), arr,
            max_dist)
        if ray_i.size:
            t_hit = _narrow_phase(origins[ray_i], directions[ray_i], arr, prim_j)
            t_hit[t_hit > max_dist] = np.inf
            np.minimum.at(result, ray_i, t_hit)
        return result
    # broad phase: slab test against every AABB, one axis at a time on [M, P] arrays
    t_near = np.zeros((len(origins), len(arr)))
    t_far = np.full((len(origins), len(arr)), float(max_dist))
    for i in range(3):
        o = origins[:, i : i + 1]
        dirn = directions[:, i : i + 1]
        lo, hi = arr.aabb_min[None, :, i], arr.aabb_max[None, :, i]
        parallel = dirn == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(parallel, 0.0, 1.0 / np.where(parallel, 1.0, dirn))
        t1, t2 = (lo - o) * inv, (hi - o) * inv
        outside = parallel & ((o < lo) | (o > hi))  # parallel ray outside the slab: never enters
        t_near = np.maximum(t_near, np.where(parallel, -np.inf, np.minimum(t1, t2)))
        t_far = np.minimum(t_far, np.where(outside, -np.inf, np.where(parallel, np.inf, np.maximum(t1, t2))))
    cand = t_near <= t_far
    result = np.full(len(origins), np.inf)
    ray_i, prim_j = np.nonzero(cand)
    if ray_i.size == 0:
        return result
    t_hit = t_near[ray_i, prim_j]  # ≥ 0: the slab interval was clipped to [0, max_dist]
    exact = ~arr.axis_aligned_box[prim_j]
    if exact.any():
        t_hit[exact] = _narrow_phase(origins[ray_i[exact]], directions[ray_i[exact]], arr,
                                     prim_j[exact])
    t_hit[t_hit > max_dist] = np.inf
    np.minimum.at(result, ray_i, t_hit)
    return result


def _narrow_phase(o: np.ndarray, d: np.ndarray, arr: PrimitiveArrays, j: np.ndarray) -> np.ndarray:
    """Exact ray–primitive hit distance for pairs (o[k], d[k]) vs primitive j[k]; inf if none."""
    rot = arr.rotation[j]
    lo = np.einsum("ki,kij->kj", o - arr.center[j], rot)
    ld = np.einsum("ki,kij->kj", d, rot)
    size = arr.size[j]
    with np.errstate(divide="ignore", invalid="ignore"):
        # slab intervals on local x, y, z (box) or z only (cylinder)
        ta = (-size - lo) / ld
        tb = (size - lo) / ld
        inside = np.abs(lo) <= size
        t_lo = np.where(ld == 0.0, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
        t_hi = np.where(ld == 0.0, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
        # infinite cylinder: |lo_xy + t ld_xy|² = r²
        a = ld[:, 0] ** 2 + ld[:, 1] ** 2
        b = 2.0 * (lo[:, 0] * ld[:, 0] + lo[:, 1] * ld[:, 1])
        c = lo[:, 0] ** 2 + lo[:, 1] ** 2 - size[:, 0] ** 2
        disc = b * b - 4.0 * a * c
        sq = np.sqrt(np.maximum(disc, 0.0))
        c_lo = np.where(a > 0.0, (-b - sq) / (2.0 * a), np.where(c <= 0.0, -np.inf, np.inf))
        c_hi = np.where(a > 0.0, (-b + sq) / (2.0 * a), np.where(c <= 0.0, np.inf, -np.inf))
        miss_cyl = (a > 0.0) & (disc < 0.0)
    is_box = arr.is_box[j]
    enter = np.where(is_box, t_lo.max(axis=1), np.maximum(t_lo[:, 2], c_lo))
    leave = np.where(is_box, t_hi.min(axis=1), np.minimum(t_hi[:, 2], c_hi))
    hit = (enter <= leave) & (leave >= 0.0) & ~(~is_box & miss_cyl)
    return np.where(hit, np.maximum(enter, 0.0), np.inf)
