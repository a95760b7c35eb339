"""The flooded industrial facility (paper IV-A): build, query, export.

:func:`build_facility` turns a :class:`~sim.world.config.FacilityConfig` and
a seed into a :class:`Facility`: solid primitives (walls, floor, roof,
fills, pipes, beams, tanks, rack posts), the route, and the queries the
operator and the haptic display need at 90 Hz.
"""

from __future__ import annotations

import logging
import os
from functools import cached_property

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from nirsflow.io._atomic import atomic_path

from . import kernels
from .config import FacilityConfig
from .layout import _HEADINGS, obstacles, plan_sections, structure
from .primitives import (
    FacingSet,
    Primitive,
    PrimitiveArrays,
    aabb_distance,
    closest_point,
    facing_distance,
    ray_hits,
    signed_distance,
)
from .route import Route

logger = logging.getLogger(__name__)

_GROUP_CELL = 2.0  # m: queries spread wider than this are split into cells of this size
_CACHE_PAD = 0.15  # m: margin of the cached broad-phase box (temporal coherence at 90 Hz)
_CACHE_SIZE = 4  # broad-phase lists kept
_PRUNE_MARGIN = 1e-6  # m: slack of the per-query AABB cut in distance_facing
_SUBSETS_KEPT = 64  # prepared narrowed lists kept per broad-phase list
_COLOURS = {
    "wall": (120, 124, 128, 255), "floor": (90, 92, 96, 255), "roof": (90, 92, 96, 255),
    "floor_fill": (105, 108, 112, 255), "ceiling_fill": (105, 108, 112, 255),
    "pipe": (176, 112, 54, 255), "beam": (160, 150, 60, 255), "tank": (70, 110, 150, 255),
    "rack_post": (150, 150, 150, 255),
}
# label → (checker grey 1, checker grey 2, share of random white marks, tiles per metre)
_TEXTURES = {
    "wall": (1.0, 0.7, 0.08, 1.0), "floor": (1.0, 0.6, 0.1, 1.5), "roof": (1.0, 0.6, 0.1, 1.5),
    "floor_fill": (1.0, 0.75, 0.08, 1.0), "ceiling_fill": (1.0, 0.75, 0.08, 1.0),
    "pipe": (1.0, 0.8, 0.05, 2.0), "beam": (1.0, 0.75, 0.05, 2.0), "tank": (1.0, 0.8, 0.06, 1.0),
    "rack_post": (1.0, 0.7, 0.05, 2.0),
}


def _material_name(label: str) -> str:
    return f"facility_{label}" if label in _TEXTURES else "facility_wall"


class Facility:
    """A built facility. Create it with :func:`build_facility`.

    Attributes
    ----------
    config : FacilityConfig
    seed : int
    primitives : tuple of Primitive
        The solids; their union is the facility.
    route : Route
    route_height : float
        Height of the route plane above the floor, m.
    """

    def __init__(self, config: FacilityConfig, seed: int, primitives: tuple[Primitive, ...],
                 route: Route, route_height: float) -> None:
        self.config = config
        self.seed = seed
        self.primitives = primitives
        self.route = route
        self.route_height = route_height
        self._arrays = PrimitiveArrays.from_primitives(primitives)
        self._all = np.arange(len(primitives))
        self._cache: list[tuple[np.ndarray, np.ndarray, np.ndarray, float]] = []
        self._facing: dict[int, tuple] = {}  # id(candidate list) → prepared
        #: Whether queries use the compiled kernels of :mod:`sim.world.kernels`
        #: (when numba is installed); False forces the NumPy path (same results).
        self.compiled_queries = True

    @property
    def bounds(self) -> np.ndarray:
        """World bounds of all solids, shape (2, 3), m."""
        return np.stack([self._arrays.aabb_min.min(0), self._arrays.aabb_max.max(0)])

    # ------------------------------------------------------------------ queries
    def distance(self, points) -> np.ndarray:
        """Signed distance from points to the facility.

        Exact for points in the water (the Euclidean distance to the nearest
        solid surface); negative inside a solid. A broad phase keeps only the
        primitives that can be nearest: with ``c`` the centre and ``r`` the
        half diagonal of the query points' bounding box, ``U = sdf(c) + r``
        bounds the answer for every point (the SDF is 1-Lipschitz), so a
        primitive whose AABB is farther than ``U`` from the box is skipped.
        Widely spread queries are split into cells of 2 m first. The candidate
        list of the last box, grown by 0.15 m, is reused while queries stay
        inside it (a vehicle moves ~1 cm per 90 Hz tick).

        Parameters
        ----------
        points : array-like of shape (m, 3)
            World frame, m.

        Returns
        -------
        ndarray of shape (m,)
            Signed distance, m.
        """
        return self._nearest(points)[0]

    def nearest(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance and the nearest point on the nearest solid.

        Parameters
        ----------
        points : array-like of shape (m, 3)
            World frame, m.

        Returns
        -------
        distance : ndarray of shape (m,)
            As :meth:`distance`, m.
        closest : ndarray of shape (m, 3)
            The nearest surface point of the nearest solid (for a point in
            the water, the closest point of the facility); a point inside a
            solid is returned as it is.
        """
        d, j = self._nearest(points)
        pts = np.asarray(points, float)
        return d, closest_point(pts, self._arrays, j)

    def _nearest(self, points) -> tuple[np.ndarray, np.ndarray]:
        pts = np.asarray(points, float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must have shape (m, 3), got {pts.shape}")
        if len(pts) == 0:
            return np.zeros(0), np.zeros(0, int)
        lo, hi = pts.min(0), pts.max(0)
        if np.all(hi - lo <= _GROUP_CELL):
            return self._nearest_cluster(pts, lo, hi)
        keys = np.floor(pts / _GROUP_CELL).astype(np.int64)
        _, inverse = np.unique(keys, axis=0, return_inverse=True)
        inverse = inverse.ravel()
        dist, which = np.empty(len(pts)), np.empty(len(pts), int)
        for g in range(inverse.max() + 1):
            sel = inverse == g
            sub = pts[sel]
            dist[sel], which[sel] = self._nearest_cluster(sub, sub.min(0), sub.max(0))
        return dist, which

    def _candidates(self, lo: np.ndarray, hi: np.ndarray, reach: float = 0.0) -> np.ndarray:
        """Primitives that can be nearest to a point in [lo, hi], or within ``reach`` of one.

        The list for a box grown by ``_CACHE_PAD`` serves every later query
        inside it; a few recent lists are kept (haptics and perception query
        different places in turn).
        """
        for entry in self._cache:
            if entry[3] >= reach and np.all(lo >= entry[0]) and np.all(hi <= entry[1]):
                return entry[2]
        lo_c, hi_c = lo - _CACHE_PAD, hi + _CACHE_PAD
        arr = self._arrays
        mid = (lo_c + hi_c)[None] / 2
        upper = signed_distance(mid, arr, self._all).min() + np.linalg.norm(hi_c - lo_c) / 2
        cand = np.nonzero(aabb_distance(lo_c, hi_c, arr) <= max(upper, reach, 0.0) + 1e-9)[0]
        self._cache = [(lo_c, hi_c, cand, reach)] + self._cache[: _CACHE_SIZE - 1]
        return cand

    def _nearest_cluster(self, pts: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        cand = self._candidates(lo, hi)
        sdf = signed_distance(pts, self._arrays, cand)
        k = sdf.argmin(axis=1)
        return sdf[np.arange(len(pts)), k], cand[k]

    def distance_facing(self, points, normals, *, cos_half_angle: float, reach: float) -> np.ndarray:
        """Distance to the nearest solid in front of each point, up to ``reach``.

        A solid counts for point p with unit normal n when the direction from
        p to the solid's closest point lies within the cone cos⁻¹(cos_half_angle)
        around n (or p is inside it). This is what a face of the hull "sees"
        (:mod:`sim.haptics`); solids with a general rotation always count.
        With numba installed (and ``compiled_queries``) one compiled pass
        over all solids does it (:func:`sim.world.kernels.facing_min`, the
        same bits as the NumPy path on the cached candidate lists).

        Parameters
        ----------
        points, normals : array-like of shape (m, 3)
            World frame; normals of unit length.
        cos_half_angle : float
            Cosine of the cone's half angle.
        reach : float
            m: exact below it, ``reach`` at or beyond it.

        Returns
        -------
        ndarray of shape (m,)
            m (negative inside a solid).
        """
        pts = np.asarray(points, float)
        nrm = np.asarray(normals, float)
        if pts.shape != nrm.shape or pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points and normals must both be (m, 3), got {pts.shape}, {nrm.shape}")
        if kernels.AVAILABLE and self.compiled_queries:
            # one compiled pass over all solids, the same bits as the NumPy path below
            return kernels.facing_min(np.ascontiguousarray(pts), np.ascontiguousarray(nrm),
                                            cos_half_angle, reach, _PRUNE_MARGIN, _GROUP_CELL,
                                            self._arrays)
        lo, hi = pts.min(0), pts.max(0)
        if np.any(hi - lo > _GROUP_CELL):
            raise ValueError("distance_facing takes a cluster of points (a vehicle's hull)")
        cand = self._candidates(lo, hi, reach)
        prepared = self._facing.get(id(cand))
        if prepared is None or prepared[0] is not cand:  # a list is prepared once, while cached
            arr = self._arrays
            prepared = (cand, arr.aabb_min[cand], arr.aabb_max[cand], {})
            live = {id(e[2]) for e in self._cache}
            self._facing = {k: v for k, v in self._facing.items() if k in live}
            self._facing[id(cand)] = prepared
        # narrow the list to the solids whose AABB lies within reach of these points: the
        # others are farther than reach from every point (a solid lies inside its AABB), so
        # they cannot change min(d, reach); the margin covers rounding
        _, amin, amax, subsets = prepared
        gap = np.maximum(np.maximum(amin - hi, lo - amax), 0.0)
        keep = (gap * gap).sum(axis=1) <= (reach + _PRUNE_MARGIN) ** 2
        key = keep.tobytes()
        fs = subsets.get(key)
        if fs is None:
            if len(subsets) >= _SUBSETS_KEPT:
                subsets.clear()
            fs = subsets[key] = FacingSet.of(self._arrays, cand[keep])
        if fs.n == 0:
            return np.full(len(pts), float(reach))
        d = facing_distance(pts, nrm, float(cos_half_angle), fs)
        return np.minimum(d.min(axis=1), reach)

    def raycast(self, origins, directions, max_dist: float = 20.0) -> np.ndarray:
        """Distance along rays to the first solid (``inf`` if none within ``max_dist``).

        Parameters
        ----------
        origins : array-like of shape (m, 3)
            World frame, m.
        directions : array-like of shape (m, 3)
            Need not be unit length; they are normalised.
        max_dist : float, default=20.0
            m.

        Returns
        -------
        ndarray of shape (m,)
            Hit distance, m (0 for a ray that starts inside a solid).
        """
        o = np.asarray(origins, float)
        d = np.asarray(directions, float)
        if o.shape != d.shape or o.ndim != 2 or o.shape[1] != 3:
            raise ValueError(f"origins and directions must both be (m, 3), got {o.shape}, {d.shape}")
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        if np.any(norm == 0):
            raise ValueError("ray directions must be non-zero")
        return ray_hits(o, d / norm, self._arrays, float(max_dist), compiled=self.compiled_queries)

    # ------------------------------------------------------------------ exports
    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """All solids as one triangle mesh (concatenated, not boolean-merged).

        For points in the water, the closest point on this mesh is the closest
        point of the union, so it serves as the reference for :meth:`distance`;
        surfaces hidden inside overlapping solids are kept (harmless for
        display).
        """
        parts = []
        for p in self.primitives:
            tf = np.eye(4)
            tf[:3, :3] = p.rotation
            tf[:3, 3] = p.center
            if p.kind == "box":
                m = trimesh.creation.box(extents=2 * p.size, transform=tf)
            else:
                m = trimesh.creation.cylinder(radius=p.size[0], height=2 * p.size[2],
                                              sections=32, transform=tf)
            m.visual.face_colors = _COLOURS.get(p.label, (128, 128, 128, 255))
            parts.append(m)
        return trimesh.util.concatenate(parts)

    def mjcf_geoms(self) -> str:
        """The solids as MJCF ``<geom>`` elements (primitive geoms) for a ``<worldbody>``.

        Facility geoms have ``contype="2" conaffinity="1" group="1"``: they
        collide with a body whose geoms have ``contype="1" conaffinity="2"``
        (the vehicle hull) and never with each other.
        """
        lines = []
        for i, p in enumerate(self.primitives):
            x, y, z, w = Rotation.from_matrix(p.rotation).as_quat()
            pos = " ".join(f"{v:.6g}" for v in p.center)
            quat = f"{w:.9g} {x:.9g} {y:.9g} {z:.9g}"
            size = (" ".join(f"{v:.6g}" for v in p.size) if p.kind == "box"
                    else f"{p.size[0]:.6g} {p.size[2]:.6g}")
            rgba = " ".join(f"{c / 255:.3g}" for c in _COLOURS.get(p.label, (128,) * 4))
            lines.append(f'<geom name="facility_{i}_{p.label}" type="{p.kind}" size="{size}" '
                         f'pos="{pos}" quat="{quat}" rgba="{rgba}" contype="2" conaffinity="1" '
                         f'group="1" material="{_material_name(p.label)}"/>')
        return "\n".join(lines)

    def mjcf_assets(self) -> str:
        """``<texture>`` and ``<material>`` elements (for an ``<asset>``) the geoms refer to.

        Procedural textures (MuJoCo's built-in ``checker`` with random marks),
        one per label, so the camera frames have the image gradients that
        photometric tracking needs (a flat-shaded facility has a few hundred
        distinct colours per frame). The geom's ``rgba`` multiplies the
        texture, so each label keeps its colour. ``texuniform`` tiles the
        texture ``texrepeat`` times per metre whatever the solid's size.
        """
        lines = []
        for label in sorted({p.label if p.label in _TEXTURES else "wall" for p in self.primitives}):
            r1, r2, marks, repeat = _TEXTURES[label]
            name = _material_name(label)
            lines.append(f'<texture name="{name}" type="2d" builtin="checker" '
                         f'rgb1="{r1} {r1} {r1}" rgb2="{r2} {r2} {r2}" width="64" height="64" '
                         f'mark="random" random="{marks}" markrgb="1 1 1"/>')
            lines.append(f'<material name="{name}" texture="{name}" texuniform="true" '
                         f'texrepeat="{repeat} {repeat}"/>')
        return "\n".join(lines)

    def to_mjcf_xml(self) -> str:
        """A complete MJCF model of the facility alone (static geoms in ``<worldbody>``)."""
        return (f'<mujoco model="facility_{self.config.name}_{self.seed}">\n'
                f'<option gravity="0 0 0"/>\n<asset>\n{self.mjcf_assets()}\n</asset>\n'
                f'<worldbody>\n{self.mjcf_geoms()}\n</worldbody>\n</mujoco>\n')

    def export_glb(self, path: str | os.PathLike) -> None:
        """Write the facility mesh as binary glTF (GLB), atomically."""
        with atomic_path(path, suffix=".glb") as tmp:
            self.mesh.export(tmp, file_type="glb")


def build_facility(config: FacilityConfig, seed: int) -> Facility:
    """Build the facility described by ``config``; the seed draws turns and obstacles.

    Parameters
    ----------
    config : FacilityConfig
    seed : int
        Same seed and config, same facility (bytes of its MJCF and GLB).

    Returns
    -------
    Facility
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x57_0A_1D]))
    frames = plan_sections(config, rng)
    z_c = max(f.height for f in frames) / 2
    prims = structure(config, frames, z_c)
    for s, f in zip(config.sections, frames, strict=True):
        prims.extend(obstacles(config, s, f, z_c, rng))
    plan = [frames[0].start] + [f.start + f.length * f.e for f in frames]
    centerline = np.array([[p[0], p[1], z_c] for p in plan])
    e0 = _HEADINGS[frames[0].heading]
    route = Route(centerline=centerline, start_position=centerline[0].copy(),
                  start_yaw=float(np.arctan2(e0[1], e0[0])),
                  target_center=centerline[-1].copy(), target_radius=config.target_radius)
    logger.debug("facility %s seed %d: %d primitives, route %.1f m", config.name, seed,
                 len(prims), route.length)
    return Facility(config, int(seed), tuple(prims), route, z_c)
