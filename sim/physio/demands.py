"""Task demands over time, read from what a trial log holds (MCAP, ``nirsflow.io.trial_log``).

Five demand channels, each dimensionless (1 = a reference level stated in
:class:`~sim.physio.config.DemandConfig`), sampled on a regular grid of the
session clock, and the trial outcomes the engagement model judges success from:

``visual_spatial``
    (a) clearance-estimation difficulty: the steering-law index rate
    v / W of the corridor the vehicle moves through (Accot & Zhai 1997:
    steering time ∝ path length / width, so the index accrues at v/W per
    second), with W = 2 · the smallest logged clearance; (b) hidden margins:
    near surfaces (sector clearances of ``/haptics/intensity``, logged for
    every modality; all eight sectors, the top and bottom ones included) in
    directions the watched view did not show — read from the log's
    ``/view/margins_seen`` (what the synthetic operator's view showed of
    each sector at each log tick), or, in a log without it (a person flew,
    an older log), from the view's geometry (:func:`visible`); (c) mental
    rotation between the view's heading and the vehicle's (Shepard & Metzler
    1971: time ∝ angle; ÷ the person's ``rotation_skill`` from the log's
    traits), zero for the onboard camera, and the yaw between the
    DAVS viewpoint (``/davs/viewpoint``) and the vehicle for the exocentric
    view — so DAVS has a cost as well as a benefit.
``spatial_wm``
    unseen travel under delay: the distance the vehicle covers within one
    loop latency (control + telemetry delay), which the operator must hold
    and update in spatial working memory (Baddeley 2003; Ferrell 1965 on
    open-loop moves under delay).
``decision``
    command reversals (sign changes of an issued axis) and move-and-wait
    transitions (the command leaving or returning to rest), as an
    exponentially smoothed rate (``/operator/command``).
``tactile``
    vibrotactile cue onsets and the strongest actuator's intensity, when the
    station drives the suit.
``time_pressure``
    time to contact with the nearest surface (clearance / closing speed)
    below the loop latency plus the reaction time (logistic).

Which view was watched comes from the log: a ``/davs/viewpoint`` stream
means the DAVS view, none the onboard camera; the suit is on when the
trial metadata's ``station.haptic_suit`` says so (or, in logs before that
field, ``station.modality == "haptic"``). Nothing else of the condition is
used. Which margins the view showed is read from ``/view/margins_seen``
when the log has it; where the operator looked within the view is not
logged (docs/simulator-physio.md, "What the log does not hold").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import DemandConfig

__all__ = ["RESOURCES", "DemandSeries", "demands_from_counts", "demands_from_log", "visible"]

#: The demand channels, in a fixed order.
RESOURCES = ("visual_spatial", "spatial_wm", "decision", "tactile", "time_pressure")

#: Body-frame yaw (rad) of the eight haptic sectors (``sim.haptics`` layout, N = 8:
#: front_left, left, rear_left, rear_right, right, front_right, top, bottom); NaN: vertical.
_SECTOR_YAW = np.radians([20.0, 90.0, 160.0, -160.0, -90.0, -20.0, np.nan, np.nan])
#: Body-frame elevation (rad) of the same sectors: 0 for the six around the hull, ±90° top/bottom.
_SECTOR_ELEVATION = np.radians([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 90.0, -90.0])


@dataclass(frozen=True)
class DemandSeries:
    """Demands of one trial on a regular grid.

    Attributes
    ----------
    t : ndarray (n,)
        Session-clock times (s).
    channels : dict of str to ndarray (n,)
        One series per :data:`RESOURCES` entry.
    stalled, colliding : ndarray of bool (n,)
        Vehicle nearly still before the target; in contact.
    progress_m : ndarray (n,)
        Distance made good along the route (m).
    from_log : bool
        Computed from a log (False: from the trial's event counts).
    """

    t: np.ndarray
    channels: dict[str, np.ndarray]
    stalled: np.ndarray
    colliding: np.ndarray
    progress_m: np.ndarray
    from_log: bool = True
    info: dict = field(default_factory=dict)

    def mean(self) -> dict[str, float]:
        """Mean of each channel over the trial."""
        return {k: float(np.mean(v)) if v.size else 0.0 for k, v in self.channels.items()}


def _yaw(q: np.ndarray) -> np.ndarray:
    """Yaw (rad) of xyzw quaternions (n, 4)."""
    x, y, z, w = q.T
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _smooth_rate(events: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """Exponentially smoothed event rate (events/s) of a 0/1 (or count) series."""
    a = dt / max(tau, dt)
    out = np.empty(events.size)
    acc = 0.0
    for i, e in enumerate(events):
        acc += a * (e / dt - acc)
        out[i] = acc
    return out


def _resample(t_src: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    if t_src.size == 0:
        return np.zeros((t.size,) + x.shape[1:])
    if x.ndim == 1:
        return np.interp(t, t_src, x)
    return np.stack([np.interp(t, t_src, x[:, j]) for j in range(x.shape[1])], axis=1)


def _route_progress(pos: np.ndarray, centerline: np.ndarray) -> np.ndarray:
    """Arc length (m) of the centerline vertex nearest each position."""
    if centerline.shape[0] < 2:
        return np.zeros(len(pos))
    seg = np.linalg.norm(np.diff(centerline, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    d = np.linalg.norm(pos[:, None, :] - centerline[None, :, :], axis=2)
    return arc[np.argmin(d, axis=1)]


def visible(sector_yaw: np.ndarray, view_yaw_rel: np.ndarray, view_pitch: np.ndarray,
            *, onboard: bool, cfg: DemandConfig,
            sector_elevation: np.ndarray | None = None) -> np.ndarray:
    """Share (0-1) of each sector's margin the watched view shows, (n, n_sectors).

    The geometric stand-in for logs without ``/view/margins_seen`` (a person
    flew the trial, or the log predates the topic); a synthetic trial's log
    says what the view showed and is read instead.

    Parameters
    ----------
    sector_yaw : ndarray (n_sectors,)
        Body-frame yaw of each sector's direction, rad (NaN: a vertical sector).
    view_yaw_rel, view_pitch : ndarray (n,)
        Direction from the vehicle to the DAVS camera: yaw relative to the
        vehicle's heading and elevation above its horizontal plane, rad
        (ignored for the onboard camera).
    onboard : bool
        The onboard camera (else the DAVS camera).
    cfg : DemandConfig
    sector_elevation : ndarray (n_sectors,), optional
        Body-frame elevation of each sector's direction, rad: 0 around the
        hull, +π/2 the top sector, −π/2 the bottom one (default: all 0, and
        a NaN yaw counts as the rear).

    Notes
    -----
    Onboard camera (fixed to the vehicle, looking forward, no tilt): a
    sector is seen when its direction lies inside the camera's field of
    view, |yaw| ≤ ``onboard_hfov_deg``/2 and |elevation| ≤
    ``onboard_vfov_deg``/2. The surface straight above or below the vehicle
    (elevation ±90°) is outside any field of view narrower than 180°
    vertically, so with the 80° × 60° camera the top and bottom margins are
    never seen.

    DAVS camera: every sector is seen in proportion to how far its direction
    faces the camera — the cos c of the angle between the sector's direction
    and the vehicle→camera direction, mapped linearly from
    c = cos(``davs_hidden_angle_deg``) (0: the hull hides the margin) to
    c = 1 (1: the camera looks straight at it). Around the hull c is the cos
    of the yaw between the sector and the camera, and a sector is also seen
    wholly when the camera looks down from above (sin of its pitch: the
    gaps beside the hull are then in plain view). For the top and bottom
    sectors (±z) c = ±sin of the camera's pitch: a level camera sees both
    gaps in profile, as it sees a side gap at 90° (share
    −cos 150°/(1 − cos 150°) = 0.46 with the default angle); from above the
    top gap faces it and the floor below the hull is hidden as the far side
    of the hull is; from below the other way round. One rule, one angle, for
    all eight sectors.
    """
    yaw = np.asarray(sector_yaw, float)
    elev = (np.zeros(yaw.shape) if sector_elevation is None
            else np.asarray(sector_elevation, float))
    vertical = np.isclose(np.abs(elev), np.pi / 2)
    yaw = np.nan_to_num(yaw, nan=np.pi)[None, :]
    n = len(view_yaw_rel)
    if onboard:
        half_h = np.radians(cfg.onboard_hfov_deg) / 2.0
        half_v = np.radians(cfg.onboard_vfov_deg) / 2.0
        # a vertical direction has no yaw: it is in view when the vertical field reaches it
        in_fov = (((np.abs(_wrap(yaw[0])) <= half_h) | vertical)
                  & (np.abs(elev) <= half_v + 1e-12))
        return in_fov.astype(float)[None, :] * np.ones((n, 1))
    cos_max = np.cos(np.radians(cfg.davs_hidden_angle_deg))
    c = np.cos(_wrap(yaw - view_yaw_rel[:, None]))
    facing = np.clip((c - cos_max) / (1.0 - cos_max), 0.0, 1.0)
    sin_pitch = np.sin(np.asarray(view_pitch, float))[:, None]
    down = np.clip(sin_pitch, 0.0, 1.0)
    around = np.maximum(facing, down)
    # top (+z) / bottom (−z): the same facing rule, c = ±sin pitch
    c_vert = np.sign(elev)[None, :] * sin_pitch
    overhead = np.clip((c_vert - cos_max) / (1.0 - cos_max), 0.0, 1.0)
    return np.where(vertical[None, :], overhead, around)


def _held(t_src: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The last sample of ``x`` at or before each ``t`` (the first one before ``t_src[0]``)."""
    i = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, len(t_src) - 1)
    return x[i]


def demands_from_log(log, cfg: DemandConfig, *, sfreq: float,
                     reaction_time_s: float | None = None) -> DemandSeries:
    """Demand channels of one trial log on a grid of ``sfreq`` Hz (session clock).

    Parameters
    ----------
    log : nirsflow.io.trial_log.TrialLog
    cfg : DemandConfig
    sfreq : float
        Output rate (Hz), e.g. the fNIRS sampling rate.
    reaction_time_s : float, optional
        The operator's visual reaction time (default: the log's ``traits``, else
        ``cfg.reaction_time_s``).
    """
    st = log.state
    if st.t.size < 2:
        raise ValueError(f"{log.path}: the trial log has no /rov/state samples")
    t = np.arange(st.t[0], st.t[-1], 1.0 / sfreq)
    dt = 1.0 / sfreq
    trial = log.trial or {}
    split = trial.get("delay_split") or {}
    delay = float(trial.get("delay", 0.0))
    loop_s = float(split.get("control", delay / 2)) + float(split.get("telemetry", delay / 2))
    traits = trial.get("traits") or {}
    rt = float(reaction_time_s if reaction_time_s is not None
               else traits.get("reaction_time_s", cfg.reaction_time_s))

    pos = _resample(st.t, st.position, t)
    vel = _resample(st.t, st.linear_velocity, t)
    speed = np.linalg.norm(vel, axis=1)
    clear = _resample(st.t, np.minimum(np.where(np.isfinite(st.min_clearance), st.min_clearance,
                                                cfg.far_m), cfg.far_m), t)
    colliding = _resample(st.t, st.in_collision.astype(float), t) > 0.5
    yaw_v = np.unwrap(_yaw(st.orientation))
    yaw_v = _resample(st.t, yaw_v, t)

    # (a) steering-law index rate through the corridor
    width = np.maximum(2.0 * clear, cfg.min_width_m)
    steer = (speed / width) / cfg.steer_rate_ref_per_s
    # (b) hidden margins and (c) mental rotation: the watched view
    vp = log.viewpoint
    onboard = vp.t.size == 0
    if onboard:
        rel_yaw = np.zeros(t.size)
        pitch = np.zeros(t.size)
    else:
        cam = _resample(vp.t, vp.position, t)
        to_cam = cam - pos
        rel_yaw = _wrap(np.arctan2(to_cam[:, 1], to_cam[:, 0]) - yaw_v)
        pitch = np.arctan2(to_cam[:, 2], np.linalg.norm(to_cam[:, :2], axis=1) + 1e-9)
        cam_yaw = _resample(vp.t, np.unwrap(_yaw(vp.orientation)), t)
    hp = log.haptics
    n_sec = hp.clearance.shape[1] if hp.clearance.ndim == 2 else 0
    if hp.t.size and n_sec == len(_SECTOR_YAW):
        sec_clear = _resample(hp.t, np.minimum(np.nan_to_num(hp.clearance, posinf=cfg.far_m),
                                               cfg.far_m), t)
        near = np.clip((cfg.near_m - sec_clear) / cfg.near_m, 0.0, 1.0)
        ms = getattr(log, "margins_seen", None)
        if ms is not None and ms.t.size and ms.seen.shape[1] == n_sec:
            # what the operator's view showed of each sector, held between log ticks
            seen = _held(ms.t, ms.seen.astype(float), t)
            seen_from = "log"
        else:  # no /view/margins_seen (a person flew, an older log): the view's geometry
            seen = visible(_SECTOR_YAW, rel_yaw, pitch, onboard=onboard, cfg=cfg,
                           sector_elevation=_SECTOR_ELEVATION)
            seen_from = "geometry"
        # every sector, the top and bottom ones included
        hidden = (near * (1.0 - seen)).sum(axis=1)
    else:
        hidden = np.zeros(t.size)
        seen_from = "none"

    if onboard:
        rotation = np.zeros(t.size)
    else:  # ÷ the person's rotation skill (OperatorTraits.rotation_skill, in the log's traits)
        rot_skill = float(traits.get("rotation_skill", 1.0))
        rotation = np.abs(_wrap(cam_yaw - yaw_v)) / np.pi / max(rot_skill, 1e-6)
    visual = steer + cfg.hidden_margin_weight * hidden + cfg.rotation_weight * rotation

    # spatial working memory: travel within one loop latency
    wm = speed * loop_s / cfg.wm_ref_m

    # decisions: reversals and move-and-wait transitions of the issued command
    cmd = log.command
    activity = 0.0
    if cmd.t.size >= 2:
        u = _resample(cmd.t, cmd.issued, t)
        activity = float(np.mean(np.abs(u).sum(axis=1)))
        active = np.abs(u) > cfg.command_deadband
        sgn = np.sign(u) * active
        prev = np.vstack([sgn[:1], sgn[:-1]])
        reversals = ((sgn * prev) < 0).sum(axis=1)
        moving = np.any(active, axis=1)
        transitions = np.concatenate([[0], np.abs(np.diff(moving.astype(int)))])
        events = reversals + transitions
    else:
        events = np.zeros(t.size)
    decision = _smooth_rate(events.astype(float), dt, cfg.decision_tau_s) / cfg.decision_ref_per_s

    # tactile: cue onsets and intensity, when the suit is worn
    station = trial.get("station") or {}
    suit = bool(station.get("haptic_suit", station.get("modality", trial.get("modality")) == "haptic"))
    if suit and hp.t.size:
        inten = _resample(hp.t, np.nan_to_num(hp.intensity), t)
        strongest = inten.max(axis=1) if inten.size else np.zeros(t.size)
        on = (inten > cfg.cue_threshold).astype(int)
        onsets = np.concatenate([np.zeros((1, on.shape[1]), int), np.diff(on, axis=0) > 0]).sum(axis=1)
        tactile = (cfg.tactile_intensity_weight * strongest
                   + _smooth_rate(onsets.astype(float), dt, cfg.decision_tau_s)
                   / cfg.cue_ref_per_s)
    else:
        tactile = np.zeros(t.size)

    # time pressure: time to contact under the loop latency + reaction time
    closing = np.maximum(-np.gradient(clear, dt), 0.0)
    k = max(1, int(round(cfg.closing_smooth_s * sfreq)))
    closing = np.convolve(closing, np.ones(k) / k, mode="same")
    with np.errstate(divide="ignore"):
        ttc = np.where(closing > 1e-3, clear / np.maximum(closing, 1e-3), np.inf)
    pressure = 1.0 / (1.0 + np.exp(-np.clip((loop_s + rt - ttc) / cfg.pressure_width_s, -50, 50)))

    centerline = np.asarray(log.route.get("centerline", np.zeros((0, 3))), float)
    progress = _route_progress(pos, centerline)
    reached = log.sync["t"][log.sync["event"] == "target_reached"] if len(log.sync) else []
    t_reach = float(np.min(reached)) if len(reached) else np.inf
    stalled = (speed < cfg.stall_speed_m_s) & (t < t_reach)
    chans = {"visual_spatial": visual, "spatial_wm": wm, "decision": decision,
             "tactile": tactile, "time_pressure": pressure}
    return DemandSeries(t=t, channels=chans, stalled=stalled, colliding=colliding,
                        progress_m=progress, from_log=True,
                        info={"loop_s": loop_s, "reaction_time_s": rt, "view":
                              "onboard" if onboard else "davs", "haptic_suit": suit,
                              "margins_seen": seen_from,
                              "activity": activity, "reached": bool(np.isfinite(t_reach))})


def demands_from_counts(onset_s: float, duration_s: float, *, delay_s: float,
                        n_corrections: int, n_near_misses: int, collision_rate_pct: float,
                        cfg: DemandConfig, sfreq: float) -> DemandSeries:
    """Constant demands from a trial's event counts, for trials without a log.

    ``decision`` from the corrections per minute, ``time_pressure`` from the
    near misses per minute, ``spatial_wm`` from a nominal speed
    (``cfg.nominal_speed_m_s``) over the delay, ``visual_spatial`` from the
    steering index at that speed through a nominal corridor; collisions as a
    share of the trial. No channel depends on the modality.
    """
    t = np.arange(onset_s, onset_s + duration_s, 1.0 / sfreq)
    n = t.size
    minutes = max(duration_s, 1e-9) / 60.0
    ones = np.ones(n)
    chans = {
        "visual_spatial": ones * cfg.nominal_speed_m_s / cfg.nominal_width_m
        / cfg.steer_rate_ref_per_s,
        "spatial_wm": ones * cfg.nominal_speed_m_s * delay_s / cfg.wm_ref_m,
        "decision": ones * (n_corrections / minutes / 60.0) / cfg.decision_ref_per_s,
        "tactile": np.zeros(n),
        "time_pressure": ones * np.clip(cfg.near_miss_pressure * n_near_misses / minutes, 0, 1),
    }
    colliding = np.zeros(n, bool)
    k = int(round(n * collision_rate_pct / 100.0))
    if k:
        colliding[np.linspace(0, n - 1, k).astype(int)] = True
    progress = np.linspace(0.0, cfg.nominal_speed_m_s * duration_s, n)
    return DemandSeries(t=t, channels=chans, stalled=np.zeros(n, bool), colliding=colliding,
                        progress_m=progress, from_log=False,
                        info={"loop_s": delay_s, "activity": 0.5, "reached": True})
