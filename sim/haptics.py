"""Vibrotactile proximity cues (paper III-D): actuator sectors, clearance queries, intensity law.

The vehicle's bounding volume B (its hull box) is split into N sectors Bᵢ,
one per actuator of a torso-worn suit. For each sector the display computes
the clearance

    dᵢ(t) = min_{p ∈ Bᵢ, q ∈ E} ‖p − q‖₂

to the facility E, and the intensity

    Iᵢ = I_max · Φ(dᵢ) · ((d_thresh − dᵢ) / (d_thresh − d_min))^γ,   γ > 1,
    Φ(d) = H(d_thresh − d) · H(d − d_min).

**Below d_min.** Read literally, the gate Φ silences an actuator once the
clearance drops under the "critical collision threshold" d_min — the suit
would go quiet at the moment of contact. The paper calls I_max the "upper
saturation limit" of a "bounded" activation, so by default
(``below_min="saturate"``) we hold Iᵢ = I_max for dᵢ ≤ d_min; set
``below_min="silence"`` for the literal gate. At the edges H(0) is taken as
1 on the d_min side and 0 on the d_thresh side, so the law is continuous
at d_thresh and, when saturating, at d_min.

**Sectors and torso layout** (default N = 8). Each face of the hull box
(FLU: x forward, y left, z up) is a sector, and for N = 8 the front and
rear faces are split at the centre line:

======  ===========  =========================  ===========================
index   name         hull surface               actuator on the torso
======  ===========  =========================  ===========================
0       front_left   front face, y ≥ 0          left chest
1       left         left face                  left flank (below the arm)
2       rear_left    rear face, y ≥ 0           left upper back
3       rear_right   rear face, y ≤ 0           right upper back
4       right        right face                 right flank
5       front_right  front face, y ≤ 0          right chest
6       top          top face                   shoulders (both straps)
7       bottom       bottom face                lower abdomen / belt
======  ===========  =========================  ===========================

N = 6 keeps one sector per face (front: chest, rear: upper back). The
operator faces along the vehicle's x axis, so an obstacle ahead-left
buzzes the left chest.

**Through the hull, and the outward mode.** The paper's dᵢ is a distance
between two sets, so it does not stop at the hull, nor at the sector's
edges: the top face's left edge is as close to a wall on the left as the
left face is, and the right face is only "gap + 0.575 m" from it. Read
literally (``clearance_mode="set"``) a wall on the left therefore buzzes
the front-left, left, rear-left, top and bottom actuators alike. By default
(``"outward"``) each sample point carries its face's outward normal n, and
only solids whose closest point lies within 60° of n count for it
(:meth:`sim.world.Facility.distance_facing`): a wall on the left buzzes the
left actuator only, a pipe overhead-left buzzes left and top, contact (a
point inside a solid) counts for every sector.

Clearances come from :meth:`sim.world.Facility.distance_facing` (or
:meth:`~sim.world.Facility.distance` in set mode) at points sampled on each sector's part
of the hull surface (grid with ``sample_spacing``, edges and corners
included; the outer surface is where a sector is nearest to anything
outside the hull). Against flat walls the sampled minimum is exact; against
a cylinder or an edge it overestimates by at most ≈ s²/(8d) (s the spacing,
d the clearance), ≈ 2 cm at s = 0.15 m, d = 0.12 m.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from nirsflow.config import StrictModel

__all__ = ["HapticConfig", "HapticDisplay", "haptic_intensity", "sector_layout"]

_TORSO = {
    8: ("left chest", "left flank", "left upper back", "right upper back", "right flank",
        "right chest", "shoulders", "lower abdomen"),
    6: ("chest", "left flank", "upper back", "right flank", "shoulders", "lower abdomen"),
}


class HapticConfig(StrictModel):
    """The haptic display.

    Attributes
    ----------
    n_sectors : {8, 6}, default=8
        Actuators (see the layout table above).
    i_max : float, default=1.0
        Upper saturation limit of the intensity (normalised drive, 0–1).
    d_thresh : float, default=0.5
        Activation radius, m: silent at or beyond it (the paper gives no
        value; 0.5 m makes a narrow passage's 0.3 m margin a clear but not
        saturated cue, and keeps the cross-talk below off for gaps > 0).
    d_min : float, default=0.05
        Critical collision threshold, m.
    gamma : float, default=2.0
        Urgency exponent, > 1.
    below_min : {"saturate", "silence"}, default="saturate"
        Intensity for d ≤ d_min: I_max, or the paper's literal gate (0).
    through_telemetry_delay : bool, default=True
        Whether the cues reach the operator through the telemetry delay (as
        measured at the vehicle and sent up with the telemetry) or at once.
    sample_spacing : float, default=0.15
        Spacing of the clearance sample points on the hull surface, m.
    clearance_mode : {"outward", "set"}, default="outward"
        ``"set"``: the paper's set distance dᵢ = min ‖p − q‖ over the sector
        and the facility. ``"outward"``: the same minimum, but a sample point
        counts only for solids whose closest point lies within
        ``cone_half_angle_deg`` of its face's outward normal.
    cone_half_angle_deg : float, default=60.0
        Half angle of that cone, degrees.
    range_m : float, default=1.0
        Clearances are exact up to this range and read ``range_m`` beyond
        it (nothing in the sector nearer), m.
    """

    n_sectors: Literal[6, 8] = 8
    i_max: float = Field(1.0, gt=0)
    d_thresh: float = Field(0.5, gt=0)
    d_min: float = Field(0.05, ge=0)
    gamma: float = Field(2.0, gt=1)
    below_min: Literal["saturate", "silence"] = "saturate"
    through_telemetry_delay: bool = True
    sample_spacing: float = Field(0.15, gt=0)
    clearance_mode: Literal["outward", "set"] = "outward"
    cone_half_angle_deg: float = Field(60.0, gt=0, le=90)
    range_m: float = Field(1.0, gt=0)

    @model_validator(mode="after")
    def _check_radii(self) -> HapticConfig:
        if self.d_thresh <= self.d_min:
            raise ValueError(f"d_thresh ({self.d_thresh}) must exceed d_min ({self.d_min})")
        return self


def haptic_intensity(clearance, config: HapticConfig) -> np.ndarray:
    """The paper's law Iᵢ = I_max·Φ(dᵢ)·((d_thresh − dᵢ)/(d_thresh − d_min))^γ (III-D).

    Parameters
    ----------
    clearance : array-like
        dᵢ, m (any shape; negative = penetration).
    config : HapticConfig

    Returns
    -------
    ndarray
        Intensity, same shape, in [0, I_max].
    """
    d = np.asarray(clearance, float)
    c = config
    ratio = np.minimum(np.maximum((c.d_thresh - d) / (c.d_thresh - c.d_min), 0.0), 1.0)
    inside = (d < c.d_thresh) & (d >= c.d_min)
    out = np.where(inside, c.i_max * ratio**c.gamma, 0.0)
    if c.below_min == "saturate":
        out = np.where(d < c.d_min, c.i_max, out)
    return out


def _face_grid(u_half: float, v_half: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    # an odd count per side keeps the centre lines (where N = 8 splits a face) on the grid
    nu = 2 * math.ceil(u_half / spacing) + 1
    nv = 2 * math.ceil(v_half / spacing) + 1
    uu, vv = np.meshgrid(np.linspace(-u_half, u_half, nu), np.linspace(-v_half, v_half, nv),
                         indexing="ij")
    return uu.ravel(), vv.ravel()


def sector_layout(half_extents, n_sectors: int, spacing: float):
    """Sample points on the hull surface, grouped by sector.

    Parameters
    ----------
    half_extents : array-like of shape (3,)
        Hull box half length, width, height, m (body FLU).
    n_sectors : {6, 8}
        8: the front and rear faces are split at y = 0 (front-left, left,
        rear-left, rear-right, right, front-right, top, bottom); 6: one
        sector per face (front, left, rear, right, top, bottom).
    spacing : float
        m.

    Returns
    -------
    points : list of ndarray of shape (m_i, 3)
        Body-frame sample points of each sector (edges and corners included;
        a point on an edge belongs to every face, hence sector, it bounds).
    normals : list of ndarray of shape (m_i, 3)
        Outward normal of the face each point lies on.
    directions : ndarray of shape (N, 3)
        Unit vector from the hull centre to each sector's centroid.
    names : tuple of str
    """
    if n_sectors not in (6, 8):
        raise ValueError(f"n_sectors must be 6 or 8, got {n_sectors}")
    half = np.asarray(half_extents, float)
    faces = {}
    for name, axis, sign in (("front", 0, 1), ("rear", 0, -1), ("left", 1, 1), ("right", 1, -1),
                             ("top", 2, 1), ("bottom", 2, -1)):
        others = [i for i in range(3) if i != axis]
        u, v = _face_grid(half[others[0]], half[others[1]], spacing)
        pts = np.empty((len(u), 3))
        pts[:, axis] = sign * half[axis]
        pts[:, others[0]], pts[:, others[1]] = u, v
        normal = np.zeros(3)
        normal[axis] = sign
        faces[name] = (pts, normal)
    if n_sectors == 8:
        def split(face, left):
            pts = faces[face][0]
            return pts[pts[:, 1] >= 0] if left else pts[pts[:, 1] <= 0]
        groups = [("front_left", split("front", True), "front"), ("left", None, "left"),
                  ("rear_left", split("rear", True), "rear"), ("rear_right", split("rear", False), "rear"),
                  ("right", None, "right"), ("front_right", split("front", False), "front")]
    else:
        groups = [(f, None, f) for f in ("front", "left", "rear", "right")]
    groups += [("top", None, "top"), ("bottom", None, "bottom")]
    points, normals, names = [], [], []
    for name, pts, face in groups:
        pts = faces[face][0] if pts is None else pts
        points.append(pts)
        normals.append(np.tile(faces[face][1], (len(pts), 1)))
        names.append(name)
    centroids = np.array([p.mean(axis=0) for p in points])
    directions = centroids / np.linalg.norm(centroids, axis=1, keepdims=True)
    return points, normals, directions, tuple(names)


def _intensity_list(ds: list[float], c: HapticConfig) -> list[float]:
    """:func:`haptic_intensity` for γ = 2 on plain floats: the same values, bit for bit.

    (NumPy evaluates ``ratio**2.0`` as ``ratio * ratio``; other exponents go
    through its own ``pow``, which plain Python does not reproduce.)
    """
    span = c.d_thresh - c.d_min
    below = c.i_max if c.below_min == "saturate" else 0.0
    out = []
    for d in ds:
        if d < c.d_min:
            out.append(below)
        elif d < c.d_thresh:
            r = min(max((c.d_thresh - d) / span, 0.0), 1.0)
            out.append(c.i_max * (r * r))
        else:
            out.append(0.0)
    return out


def _quat_xyzw_to_matrix(q) -> np.ndarray:
    x, y, z, w = np.asarray(q, float).tolist()
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


class HapticDisplay:
    """The torso suit's clearance queries and intensities.

    Parameters
    ----------
    facility : sim.world.Facility
        Needs ``distance_facing`` (outward mode) or ``distance`` (set mode); its
        ``config.envelope`` gives the hull box unless ``half_extents`` does.
    config : HapticConfig, optional
    half_extents : array-like of shape (3,), optional
        Hull half length, width, height, m.

    Attributes
    ----------
    sector_names : tuple of str
    torso_positions : tuple of str
        Where each actuator sits on the torso.
    sector_directions : ndarray of shape (N, 3)
        Body-frame unit vector towards each sector.
    """

    def __init__(self, facility, config: HapticConfig | None = None, *, half_extents=None) -> None:
        self.facility = facility
        self.config = HapticConfig() if config is None else config
        if half_extents is None:
            env = facility.config.envelope
            half_extents = (env.length / 2, env.width / 2, env.height / 2)
        pts, normals, self.sector_directions, self.sector_names = sector_layout(
            half_extents, self.config.n_sectors, self.config.sample_spacing)
        self.torso_positions = _TORSO[self.config.n_sectors]
        self._points = np.concatenate(pts)  # [M, 3] body frame, sorted by sector
        self._normals = np.concatenate(normals)  # [M, 3]
        self._starts = np.cumsum([0] + [len(p) for p in pts[:-1]])
        self._cos = math.cos(math.radians(self.config.cone_half_angle_deg))

    @property
    def n_points(self) -> int:
        """Number of sample points per query."""
        return len(self._points)

    def clearance(self, position, rotation) -> np.ndarray:
        """dᵢ for a pose: position (3,) m, body-to-world rotation (3, 3); shape (N,), m."""
        rot = np.asarray(rotation, float)
        world = np.asarray(position, float) + self._points @ rot.T
        reach = self.config.range_m
        if self.config.clearance_mode == "set":
            d = np.minimum(self.facility.distance(world), reach)
        else:
            d = self.facility.distance_facing(world, self._normals @ rot.T,
                                              cos_half_angle=self._cos, reach=reach)
        return np.minimum.reduceat(d, self._starts)

    def query(self, vehicle_state) -> tuple[np.ndarray, np.ndarray]:
        """Clearance and intensity of every actuator for a vehicle state.

        Parameters
        ----------
        vehicle_state : VehicleState
            Needs ``position`` (3,) and ``orientation`` (x, y, z, w).

        Returns
        -------
        clearance : ndarray of shape (N,)
            dᵢ, m (negative when the sector penetrates a solid).
        intensity : ndarray of shape (N,)
            Iᵢ in [0, I_max].
        """
        rot = _quat_xyzw_to_matrix(vehicle_state.orientation)
        d = self.clearance(vehicle_state.position, rot)
        if self.config.gamma == 2.0:  # the default: plain floats, ~4× faster on 8 values
            return d, np.array(_intensity_list(d.tolist(), self.config))
        return d, haptic_intensity(d, self.config)
