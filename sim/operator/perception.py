"""What the operator perceives, one model per modality (DESIGN.md, "Synthetic participants").

Everything here works on telemetry *as the operator receives it* — late by
the telemetry link and by the operator's reaction time. The facility is
static, so the camera image of a delayed pose is the facility seen from that
pose: perception ray-casts the facility (``Facility.raycast``) from the pose
the telemetry carries.

- **egocentric**: the onboard camera. Rays fill its field of view (default
  80° × 60°, a BlueROV2 low-light camera) from the camera at the vehicle's
  nose; whatever lies outside the field of view or behind the first surface a
  ray meets is not seen. The route ahead is seen only up to the farthest
  preview point a ray reaches unobstructed.
- **haptic**: the egocentric view, plus the actuator intensities, inverted
  through the (trained) intensity law into a clearance per sector
  (:func:`clearance_from_intensity`).
- **exocentric**: the DAVS view (paper III-B; :mod:`sim.operator.davs_view`):
  a third-person camera at c_final looking at the vehicle. Margins are judged
  from rays all around the vehicle's centre, with the exocentric (lower)
  judgement noise where the camera sees the surface that sets a margin and
  with the egocentric noise where it does not (:func:`camera_sees`,
  :func:`hidden_margin_axes`); the route ahead is seen only where it is in
  the camera's view cone and the camera's sight line reaches it.

Judged distances are the true ones scaled by ``distance_scale`` (~0.74 in
video and VR, Renner et al. 2013, ACM CSUR 46:23) and multiplied by
exp(ε), ε an Ornstein–Uhlenbeck error (SUMO ``MSDriverState``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import PerceptionConfig

__all__ = [
    "MARGIN_AXES",
    "Telemetry",
    "camera_sees",
    "clearance_from_intensity",
    "hidden_margin_axes",
    "margins_from_hits",
    "quat_to_matrix",
    "view_rays",
    "yaw_of",
]

MARGIN_AXES = ("front", "back", "left", "right", "up", "down", "front_left", "front_right")
"""Order of the judged margins."""

_PAD_M = 0.10  # a surface within this of the vehicle's swept box blocks that axis
_SIDE_REACH_M = 1.5  # side walls seen this far ahead or behind count as beside the vehicle


@dataclass(frozen=True)
class Telemetry:
    """One telemetry message, as sent by the vehicle.

    Attributes
    ----------
    t_ns : int
        Simulation time it describes, ns.
    position : ndarray of shape (3,)
        World position, m.
    orientation : ndarray of shape (4,)
        Quaternion x, y, z, w (body → world).
    linear_velocity : ndarray of shape (3,)
        World-frame velocity, m/s.
    yaw_rate : float
        rad/s.
    in_collision : bool
    intensity : ndarray of shape (N,) or None
        Actuator intensities measured at the vehicle (None when haptic cues
        travel outside the telemetry link or the modality has none).
    """

    t_ns: int
    position: np.ndarray
    orientation: np.ndarray
    linear_velocity: np.ndarray
    yaw_rate: float
    in_collision: bool
    intensity: np.ndarray | None = None


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    n = x * x + y * y + z * z + w * w
    s = 2.0 / n if n > 0 else 0.0
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def yaw_of(q) -> float:
    """Heading (rotation about world Z) of a quaternion (x, y, z, w), rad."""
    x, y, z, w = (float(v) for v in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def view_rays(cfg: PerceptionConfig) -> np.ndarray:
    """Unit ray directions in the body frame covering the field of view, shape (R, 3).

    A grid of ``rays_h`` azimuths × ``rays_v`` elevations centred on the
    body X axis; a 360° field of view spreads the azimuths all around
    (no duplicate at ±180°) and the poles are cast once.
    """
    if cfg.hfov_deg >= 360.0:
        az = np.linspace(-math.pi, math.pi, cfg.rays_h, endpoint=False)
    elif cfg.rays_h == 1:
        az = np.zeros(1)
    else:
        az = np.radians(np.linspace(-cfg.hfov_deg / 2, cfg.hfov_deg / 2, cfg.rays_h))
    el = (
        np.zeros(1)
        if cfg.rays_v == 1
        else np.radians(np.linspace(-cfg.vfov_deg / 2, cfg.vfov_deg / 2, cfg.rays_v))
    )
    rays = []
    for e in el:
        if abs(abs(e) - math.pi / 2) < 1e-9:
            rays.append([0.0, 0.0, math.copysign(1.0, e)])
            continue
        for a in az:
            rays.append([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    return np.asarray(rays)


def margins_from_hits(hits_body: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """Free margins around the vehicle's box along its six body directions.

    A surface point blocks motion along a body axis when it lies within the
    box's cross-section on the other two axes (plus a 0.1 m pad); the margin
    is then its distance beyond the box face. Side, top and bottom surfaces
    seen ahead (within 1.5 m along X) are read as beside the vehicle: walls
    are taken to continue, as an operator judging a corridor's width from the
    view ahead does.

    Parameters
    ----------
    hits_body : ndarray of shape (R, 3)
        Surface points relative to the vehicle centre, body frame, m (rows of
        NaN for rays that met nothing).
    half_extents : ndarray of shape (3,)
        Half length, width and height of the vehicle's box, m.

    Returns
    -------
    ndarray of shape (8,)
        Margins front, back, left, right, up, down, and the front margin split
        into the halves of the cross-section left (y ≥ 0) and right of the
        centre line (m, ≥ 0; inf when no surface is seen that way).
    """
    h = hits_body[np.all(np.isfinite(hits_body), axis=1)]
    out = np.full(8, np.inf)
    if h.size == 0:
        return out
    for k, (mask, gap) in enumerate(_margin_groups(h, half_extents)):
        if mask.any():
            out[k] = max(float(gap[mask].min()), 0.0)
    return out


def _margin_groups(h: np.ndarray, half_extents) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per margin (front, back, left, right, up, down, front-left, front-right): (mask, gap).

    ``h`` (n, 3): finite surface points, body frame; ``mask`` (n,) says which
    points set that margin, ``gap`` (n,) their distance beyond the box face.
    """
    ex, ey, ez = half_extents
    ax, ay, az = np.abs(h[:, 0]), np.abs(h[:, 1]), np.abs(h[:, 2])
    in_y, in_z = ay < ey + _PAD_M, az < ez + _PAD_M
    along = ax < ex + _SIDE_REACH_M
    gap_x, gap_y, gap_z = ax - ex, ay - ey, az - ez
    front = (h[:, 0] > 0) & in_y & in_z
    return [
        (front, gap_x),
        ((h[:, 0] < 0) & in_y & in_z, gap_x),
        ((h[:, 1] > 0) & ~in_y & in_z & along, gap_y),
        ((h[:, 1] < 0) & ~in_y & in_z & along, gap_y),
        ((h[:, 2] > 0) & ~in_z & in_y & along, gap_z),
        ((h[:, 2] < 0) & ~in_z & in_y & along, gap_z),
        (front & (h[:, 1] >= 0), gap_x),
        (front & (h[:, 1] < 0), gap_x),
    ]


def clearance_from_intensity(
    intensity: np.ndarray, *, i_max: float, d_thresh: float, d_min: float, gamma: float
) -> np.ndarray:
    """Invert the paper's intensity law into the clearance each actuator signals.

    I = I_max·((d_thresh − d)/(d_thresh − d_min))^γ for d_min ≤ d ≤ d_thresh
    (paper III-D), so d = d_thresh − (d_thresh − d_min)·(I/I_max)^(1/γ). A
    silent actuator says only "farther than d_thresh": returned as inf.

    Parameters
    ----------
    intensity : ndarray of shape (N,)
        Felt intensities, in the units of ``i_max``.

    Returns
    -------
    ndarray of shape (N,)
        Clearance per actuator, m (inf where silent).
    """
    rel = np.minimum(np.maximum(np.asarray(intensity, dtype=float) / i_max, 0.0), 1.0)
    d = d_thresh - (d_thresh - d_min) * rel ** (1.0 / gamma)
    return np.where(rel > 0.0, d, np.inf)


def camera_sees(
    raycaster, eye, targets, *, forward, cos_half_angle: float, tol_m: float = 0.05
) -> np.ndarray:
    """Which points a camera at ``eye`` sees: inside its view cone, nothing in between.

    A target is seen when the angle between ``forward`` and the sight line
    eye → target is at most the cone's half-angle, and a ray cast from the
    eye along the sight line meets no surface more than ``tol_m`` before the
    target (a target on a surface is seen; the camera inside a solid, where
    the ray cast gives 0, sees nothing). This is what the DAVS camera's
    picture shows of the scene: the paper's J_occ penalises sight lines to
    the ROV that the map occludes, and the picture is rendered from the same
    map (paper III-B, III-C).

    Parameters
    ----------
    raycaster : object with ``raycast(origins, directions, max_dist)``
        The facility (:class:`sim.operator.synthetic.Raycaster`).
    eye : array-like of shape (3,)
        Camera position in the world, m.
    targets : array-like of shape (n, 3)
        Points in the world, m.
    forward : array-like of shape (3,)
        Unit viewing direction of the camera (its optical axis).
    cos_half_angle : float
        Cosine of the half-angle of the camera's view cone.
    tol_m : float, default=0.05
        Slack of the occlusion test, m.

    Returns
    -------
    ndarray of shape (n,), bool
    """
    eye = np.asarray(eye, dtype=float).reshape(3)
    pts = np.asarray(targets, dtype=float).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    fwd = np.asarray(forward, dtype=float).reshape(3)
    to = pts - eye
    dist = np.sqrt(np.einsum("ij,ij->i", to, to))
    at_eye = dist < 1e-9
    dirs = np.where(at_eye[:, None], fwd, to / np.where(at_eye, 1.0, dist)[:, None])
    in_cone = at_eye | (dirs @ fwd >= cos_half_angle)
    # Only the targets in the cone need a ray (a target at the eye is seen: the ray
    # cast gives ≥ 0 > −tol). A ray's first hit does not depend on the other rays, and
    # a shorter max_dist, still past each cast target by tol_m, leaves every answer as is.
    cast = np.flatnonzero(in_cone & ~at_eye)
    seen = in_cone.copy()
    if len(cast):
        hit = np.asarray(
            raycaster.raycast(np.broadcast_to(eye, (len(cast), 3)), dirs[cast], float(dist[cast].max()) + tol_m),
            dtype=float,
        )
        seen[cast] = hit >= dist[cast] - tol_m
    return seen


def hidden_margin_axes(hits_body: np.ndarray, seen: np.ndarray, half_extents: np.ndarray) -> np.ndarray:
    """Margins set by a surface the camera does not see.

    The margin along an axis is set by the nearest surface point on that
    axis (:func:`margins_from_hits`); it is *hidden* when that point is not
    seen, i.e. when the margins from the seen points alone are larger than
    the margins from all points.

    Parameters
    ----------
    hits_body : ndarray of shape (R, 3)
        Surface points relative to the vehicle centre, body frame, m (NaN rows: no hit).
    seen : ndarray of shape (R,), bool
        Whether the camera sees each point (:func:`camera_sees`).
    half_extents : ndarray of shape (3,)
        Half length, width and height of the vehicle's box, m.

    Returns
    -------
    ndarray of shape (8,), bool
        One flag per margin, in the order of :data:`MARGIN_AXES`.
    """
    # margins_from_hits of all the points and of the seen ones, in one pass over the
    # groups (the same expressions, so the same numbers; a min is exact)
    hits = np.asarray(hits_body, dtype=float)
    finite = np.all(np.isfinite(hits), axis=1)
    h = hits[finite]
    seen_h = np.asarray(seen, dtype=bool)[finite]
    out = np.zeros(8, dtype=bool)
    if h.size == 0:
        return out
    for k, (mask, gap) in enumerate(_margin_groups(h, half_extents)):
        if not mask.any():
            continue                                  # inf from both: not hidden
        mask_seen = mask & seen_h
        if not mask_seen.any():
            out[k] = True                             # a finite margin against inf
            continue
        out[k] = max(float(gap[mask].min()), 0.0) < max(float(gap[mask_seen].min()), 0.0)
    return out
