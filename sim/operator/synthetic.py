"""The synthetic operator: perception of delayed telemetry → human-like commands.

One update per operator tick (``OperatorConfig.rate_hz``):

1. *Reaction time.* The telemetry that arrives (already late by the
   telemetry link) enters a reaction-time delay line (visual RT); actuator
   intensities enter their own, shorter one (tactile RT).
2. *Perception* (:mod:`sim.operator.perception`): margins around the vehicle
   from rays cast in the modality's view, the farthest visible point of the
   route ahead, judged with scaling and Ornstein–Uhlenbeck errors; haptic
   adds the clearance per actuator.
3. *Prediction.* The delayed pose is extrapolated over a share of the loop
   latency (more for skilled operators).
4. *Control* (:mod:`sim.operator.control`): heading towards the preview
   point and back onto the route with the crossover gain ωc = (π/2 − PM)/τ;
   push away from walls judged closer than the wanted margin (and from
   actuators that buzz); yaw-rate feedback on the seen yaw rate; speed from perceived risk (v·τ ≤ visible margin,
   slower in turns and where the route ahead is hidden); move-and-wait in
   tight places under large delay, unless the tight surface and the route
   beyond it are in view (previewed); neuromuscular lag and signal-dependent
   motor noise.

Commands are normalised (surge, sway, heave, yaw) ∈ [−1, 1], body frame
(X forward, Y left, Z up; yaw positive counter-clockwise). Nothing here
draws an outcome: completion time, collisions and path error come out of
the closed loop with the vehicle.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from ..link import DelayLine
from .centerline import Centerline
from .config import OperatorConfig
from .control import FirstOrderLag, MoveAndWait, crossover_frequency, risk_limited_speed
from .noise import OUProcess
from .perception import (
    Telemetry,
    camera_sees,
    clearance_from_intensity,
    hidden_margin_axes,
    margins_from_hits,
    quat_to_matrix,
    view_rays,
    yaw_of,
)
from .stick import StickMap
from .traits import OperatorTraits

__all__ = ["HapticLaw", "Modality", "Raycaster", "SyntheticOperator"]

Modality = Literal["egocentric", "haptic", "exocentric"]

_VIEW_RANGE_M = 6.0
_PREVIEW_FRACTIONS = np.array([1.0, 0.75, 0.5, 0.3, 0.15])
_VIEWPOINTS_KEPT = 64  # exocentric camera frames remembered (6.4 s at 10 Hz)


class Raycaster(Protocol):
    """What perception needs from the facility."""

    def raycast(self, origins: np.ndarray, directions: np.ndarray, max_dist: float) -> np.ndarray:
        """Distance to the first surface along each ray (inf or > max_dist: none)."""
        ...


@dataclass(frozen=True)
class HapticLaw:
    """The actuator layout and intensity law the operator learnt in training.

    Attributes
    ----------
    directions : ndarray of shape (N, 3)
        Unit vector from the vehicle centre to each actuator's sector, body frame.
    i_max, d_thresh, d_min, gamma : float
        Parameters of Iᵢ = I_max·Φ(dᵢ)·((d_thresh − dᵢ)/(d_thresh − d_min))^γ.
    """

    directions: np.ndarray
    i_max: float
    d_thresh: float
    d_min: float
    gamma: float


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class SyntheticOperator:
    """A synthetic participant flying one trial.

    Parameters
    ----------
    modality : {"egocentric", "haptic", "exocentric"}
    facility : Raycaster
        The facility, for ray casts of the view.
    centerline : Centerline
        The route the operator follows.
    target_center : array-like of shape (3,)
        Centre of the target zone, m.
    config : OperatorConfig
    traits : OperatorTraits
        This participant's random effects.
    rng : numpy.random.Generator
        Trial noise (seeded from (study seed, participant, run)).
    round_trip_s : float
        Control + telemetry delay, s (the operator knows the condition).
    half_extents : array-like of shape (3,)
        Half length, width, height of the vehicle's box, m.
    camera_offset : array-like of shape (3,)
        Onboard camera position in the body frame, m.
    haptic : HapticLaw, optional
        Required for the haptic modality.
    stick : StickMap, optional
        Steady speed per command learnt in training
        (:func:`sim.operator.stick.learn_stick_map`); default: linear up to
        the ``full_*`` speeds of the config.
    """

    def __init__(
        self,
        modality: Modality,
        facility: Raycaster,
        centerline: Centerline,
        *,
        target_center,
        config: OperatorConfig,
        traits: OperatorTraits,
        rng: np.random.Generator,
        round_trip_s: float,
        half_extents,
        camera_offset,
        haptic: HapticLaw | None = None,
        stick: StickMap | None = None,
    ) -> None:
        if modality not in ("egocentric", "haptic", "exocentric"):
            raise ValueError(f"unknown modality {modality!r}")
        if modality == "haptic" and haptic is None:
            raise ValueError("the haptic modality needs the actuators' HapticLaw")
        self.modality = modality
        self.facility = facility
        self.route = centerline
        self.target = np.asarray(target_center, dtype=float)
        self.cfg = config
        self.traits = traits
        self.haptic = haptic if modality == "haptic" else None
        self.view = config.exocentric if modality == "exocentric" else config.egocentric
        self.half = np.asarray(half_extents, dtype=float)
        self.cam = (
            np.zeros(3) if modality == "exocentric" else np.asarray(camera_offset, dtype=float)
        )
        self.rays_body = view_rays(self.view)  # (R, 3)
        # exocentric: the DAVS camera frames received (see_viewpoint), and the extra error
        # on margins set by a surface the camera does not see, which tops the exocentric
        # judgement error up to the egocentric one (variances of independent OU errors
        # add); drawn from its own stream, so the other errors draw what they drew before
        self._viewpoints: deque[tuple[int, np.ndarray, np.ndarray, float]] = deque(maxlen=_VIEWPOINTS_KEPT)
        self._hidden_err: OUProcess | None = None
        if modality == "exocentric":
            ego = config.egocentric
            top_up = math.sqrt(max(ego.margin_error_rel**2 - self.view.margin_error_rel**2, 0.0))
            self._hidden_err = OUProcess(rng.spawn(1)[0], top_up / traits.skill, tau_s=ego.error_tau_s, size=8)
        self.last_preview_m = 0.0
        self.last_hidden = np.zeros(8, dtype=bool)
        if stick is None:
            full = [
                config.full_surge_speed_m_s,
                config.full_sway_speed_m_s,
                config.full_heave_speed_m_s,
                config.full_yaw_rate_rad_s,
            ]
            stick = StickMap(commands=np.array([0.0, 1.0]), speeds=np.c_[np.zeros(4), full])
        self.stick = stick
        self.round_trip_s = float(round_trip_s)
        self.latency_s = round_trip_s + traits.reaction_time_s
        self.dt_s = 1.0 / config.rate_hz

        skill = traits.skill
        self._predict = min(config.prediction * skill, 1.0)
        # effective loop delay at crossover: round trip, reaction, hand, vehicle, frame interval
        self._wc = crossover_frequency(
            self.latency_s
            + config.neuromuscular_tau_s
            + config.vehicle_lag_s
            + 0.5 / config.perception_hz,
            phase_margin_deg=config.phase_margin_deg,
            min_rad_s=config.crossover_min_rad_s,
            max_rad_s=config.crossover_max_rad_s * skill,
        )
        self._margin = config.margin_m * traits.caution
        # open-water speed: the preferred speed, at most the full-stick speed
        self._cruise = config.cruise_speed_m_s * skill
        v = self.view
        self._margin_err = OUProcess(rng, v.margin_error_rel / skill, tau_s=v.error_tau_s, size=8)
        self._pos_err = OUProcess(rng, v.position_error_m / skill, tau_s=v.error_tau_s, size=2)
        self._yaw_err = OUProcess(rng, v.heading_error_rad / skill, tau_s=v.error_tau_s, size=1)
        self._motor = OUProcess(rng, 1.0 / skill, tau_s=0.5, size=4)  # scaled per command
        self._hand = FirstOrderLag(config.neuromuscular_tau_s, 4)
        # Ferrell (1965): the strategy answers the transmission delay (the reaction
        # time is there at 0 s too); a wait lasts until the move's result is seen
        self._mw = MoveAndWait(
            self.round_trip_s,
            min_latency_s=config.move_and_wait_delay_s,
            settle_s=config.settle_s,
            move_s=2.0 * self.latency_s,
        )
        self._vis_rt: DelayLine[Telemetry] = DelayLine(traits.reaction_time_s)
        self._hap_rt: DelayLine[np.ndarray] = DelayLine(traits.haptic_reaction_time_s)
        self._s_hint = 0.0
        self._tangent = centerline.tangent_at(0.0)
        self._frame_every = max(1, round(config.rate_hz / config.perception_hz))
        self._frames = 0
        self._view: tuple[np.ndarray, float] = (np.full(8, np.inf), 0.0)
        self.last_phase = "continuous"
        self.last_limit = "cruise"
        self.last_margins = np.full(8, np.inf)
        self.last_speed = 0.0
        self.last_heading_err = 0.0

    # --- perception ------------------------------------------------------------------

    def see_viewpoint(self, t_ns: int, *, position, rotation, half_angle_deg: float) -> None:
        """Receive one frame of the exocentric (DAVS) camera.

        The operator judges the telemetry of time t from the picture that
        showed it: the latest frame computed from telemetry no newer than t.

        Parameters
        ----------
        t_ns : int
            Time of the telemetry the frame was computed from, ns.
        position : array-like of shape (3,)
            Camera position c_final in the world, m.
        rotation : array-like of shape (3, 3)
            R_wv: columns are the camera's forward (its optical axis, towards
            the ROV), left and up axes in the world.
        half_angle_deg : float
            Half-angle of the camera's view cone, degrees.
        """
        self._viewpoints.append(
            (
                int(t_ns),
                np.array(position, dtype=float).reshape(3),
                np.array(rotation, dtype=float).reshape(3, 3),
                math.cos(math.radians(half_angle_deg)),
            )
        )

    def _look(self, tel: Telemetry) -> tuple[np.ndarray, float]:
        """One view frame: cast the rays; return true margins (8,) and the visible preview, m.

        The preview is the arc length ahead of the vehicle's route position up
        to the farthest candidate point that is in the field of view and not
        hidden behind a surface (all of ``preview_m`` for an unoccluded view).

        Exocentric: the margins come from the rays around the vehicle's
        centre, and those set by a surface the DAVS camera does not see
        (outside its view cone or behind another surface, from c_final) carry
        the egocentric judgement error instead of the exocentric one; the
        route ahead counts as visible where the camera sees it. The paper's
        DAVS chooses the camera to keep the ROV unoccluded and the visible
        free space rich (III-B); a surface it leaves hidden is judged no better
        than from the onboard camera. Before the first frame nothing is seen.
        """
        R = quat_to_matrix(tel.orientation)
        cam_w = tel.position + R @ self.cam
        dirs_body = self.rays_body
        n_rays = len(dirs_body)
        s_prev = self._s_hint + self.view.preview_m * _PREVIEW_FRACTIONS
        prev_pts = self.route.points_at(s_prev)  # (P, 3)
        to_prev = prev_pts - cam_w
        prev_dist = np.linalg.norm(to_prev, axis=1)
        prev_dirs = to_prev / np.maximum(prev_dist, 1e-9)[:, None]

        origins = np.broadcast_to(cam_w, (n_rays + len(prev_pts), 3))
        dirs = np.vstack([dirs_body @ R.T, prev_dirs])
        dist = np.asarray(self.facility.raycast(origins, dirs, _VIEW_RANGE_M), dtype=float)
        ray_d = dist[:n_rays]
        ray_d = np.where(ray_d <= _VIEW_RANGE_M, ray_d, np.nan)
        hits_body = self.cam + ray_d[:, None] * dirs_body
        margins = margins_from_hits(hits_body, self.half)

        if self.modality == "exocentric":
            frame = next((f for f in reversed(self._viewpoints) if f[0] <= tel.t_ns), None)
            hit = np.isfinite(ray_d)
            n_hit = int(hit.sum())
            targets = np.vstack([cam_w + ray_d[hit, None] * dirs[:n_rays][hit], prev_pts])
            if frame is None:
                seen = np.zeros(len(targets), dtype=bool)
            else:
                _, eye, rot, cos_half = frame
                seen = camera_sees(self.facility, eye, targets, forward=rot[:, 0], cos_half_angle=cos_half)
            seen_hits = np.zeros(n_rays, dtype=bool)
            seen_hits[hit] = seen[:n_hit]
            hidden = hidden_margin_axes(hits_body, seen_hits, self.half)
            err = self._hidden_err.step(self._frame_every * self.dt_s)
            margins = np.where(hidden, margins * np.exp(err), margins)
            visible = seen[n_hit:]
            self.last_hidden = hidden
        elif self.view.occluded:
            prev_body = prev_dirs @ R  # world → body
            az = np.degrees(np.arctan2(prev_body[:, 1], prev_body[:, 0]))
            el = np.degrees(np.arcsin(np.clip(prev_body[:, 2], -1, 1)))
            visible = (
                (np.abs(az) <= self.view.hfov_deg / 2)
                & (np.abs(el) <= self.view.vfov_deg / 2)
                & (dist[n_rays:] >= prev_dist - 0.05)
            )
        else:
            visible = np.ones(len(prev_pts), dtype=bool)
        preview = 0.0
        if visible.any():
            k = int(np.argmax(visible))  # candidates run far → near
            preview = float(s_prev[k] - self._s_hint)
        self.last_preview_m = preview
        return margins, preview

    def _axis_seen(self, axis: int) -> bool:
        """Whether the surface setting margin ``axis`` (front 0, left 2, right 3) is in view.

        In the view's field of view (the onboard camera's 80° sees ahead, not
        beside) and, for the exocentric view, not hidden from the DAVS camera
        in the last frame judged.
        """
        if self.modality == "exocentric":
            return not bool(self.last_hidden[axis])
        az = 0.0 if axis == 0 else 90.0
        return az <= self.view.hfov_deg / 2

    # --- the update ------------------------------------------------------------------

    def update(
        self, t_ns: int, telemetry: Telemetry | None, intensity: np.ndarray | None = None
    ) -> np.ndarray:
        """One operator tick.

        Parameters
        ----------
        t_ns : int
            Simulation time now, ns.
        telemetry : Telemetry or None
            What the telemetry link delivers now (None before the first message).
        intensity : ndarray of shape (N,), optional
            Actuator intensities the operator feels now.

        Returns
        -------
        ndarray of shape (4,)
            Normalised command (surge, sway, heave, yaw) issued now.
        """
        dt = self.dt_s
        margin_err = self._margin_err.step(dt)
        pos_err = self._pos_err.step(dt)
        yaw_err = float(self._yaw_err.step(dt)[0])
        motor = self._motor.step(dt)
        if telemetry is not None:
            self._vis_rt.send(t_ns, telemetry)
        if intensity is not None:
            self._hap_rt.send(t_ns, np.asarray(intensity, dtype=float))
        tel = self._vis_rt.receive(t_ns)
        felt = self._hap_rt.receive(t_ns)
        if tel is None:  # nothing seen yet: hands still
            return np.clip(self._hand.step(np.zeros(4), dt), -1, 1)

        if self._frames % self._frame_every == 0:
            self._view = self._look(tel)
        self._frames += 1
        raw_margins, preview_visible_m = self._view
        margins = self.view.distance_scale * raw_margins * np.exp(margin_err)
        self.last_margins = margins

        # judged pose, extrapolated over part of the loop latency
        t_prev = self._tangent
        lateral = np.array([-t_prev[1], t_prev[0], 0.0])
        nl = np.linalg.norm(lateral)
        lateral = lateral / nl if nl > 1e-6 else np.array([0.0, 1.0, 0.0])
        ahead = self._predict * self.latency_s
        pos = tel.position + ahead * tel.linear_velocity
        pos = pos + pos_err[0] * lateral + np.array([0.0, 0.0, pos_err[1]])
        yaw = yaw_of(tel.orientation) + yaw_err + ahead * tel.yaw_rate
        cy, sy = math.cos(yaw), math.sin(yaw)
        proj = self.route.project(pos, s_hint=self._s_hint)
        self._s_hint, self._tangent = proj.s, proj.tangent

        # heading towards the preview point, back onto the route
        target_dist = float(np.linalg.norm(self.target - pos))
        if target_dist < self.view.preview_m:
            to_prev = self.target - pos
        else:
            # steer on the farthest visible route point, but never nearer than the
            # remembered minimum (the route just ahead is known from a moment ago)
            look = max(preview_visible_m, self.cfg.steer_preview_min_m)
            to_prev = self.route.point_at(proj.s + look) - pos
        heading_err = _wrap(math.atan2(to_prev[1], to_prev[0]) - yaw)
        wc = self._wc
        off = proj.offset - np.dot(proj.offset, proj.tangent) * proj.tangent
        v_world = -0.5 * wc * off
        v_body = np.array(
            [cy * v_world[0] + sy * v_world[1], -sy * v_world[0] + cy * v_world[1], v_world[2]]
        )

        # in a passage seen on both sides, centre between its walls (what the eye
        # judges directly; the route itself is known only through the noisy offset)
        for a, b, axis in ((2, 3, 1), (4, 5, 2)):
            m_a, m_b = margins[a], margins[b]
            if math.isfinite(m_a) and math.isfinite(m_b) and m_a + m_b < 4.0 * self._margin:
                v_body[axis] += 0.5 * wc * 0.5 * (m_a - m_b)

        # walls judged too close push the vehicle away
        short = np.maximum(self._margin - margins, 0.0)  # front, back, left, right, up, down
        # gains of these proportional corrections obey the same crossover limit as steering
        k_avoid = min(self.cfg.avoid_gain, wc)
        v_body[1] += k_avoid * (short[3] - short[2])
        v_body[2] += k_avoid * (short[5] - short[4])
        # a surface ahead in one half of the path: slide towards the free half
        f_left, f_right = (min(max(1.0 - m / self.cfg.align_range_m, 0.0), 1.0) for m in margins[6:8])
        v_body[1] += self.cfg.align_speed_m_s * (wc / self.cfg.crossover_max_rad_s) * (f_right - f_left)
        tight_m = float(np.min(margins[2:6]))
        front_m = float(margins[0])
        if self.haptic is not None and felt is not None:
            h = self.haptic
            clearance = clearance_from_intensity(
                felt, i_max=h.i_max, d_thresh=h.d_thresh, d_min=h.d_min, gamma=h.gamma
            )
            urgency = np.minimum(np.maximum(felt / h.i_max, 0.0), 1.0)  # (N,); = np.clip
            gain = self.cfg.haptic_gain * wc / self.cfg.crossover_max_rad_s
            push = -(urgency[:, None] * h.directions).sum(axis=0) * gain
            v_body[1:] += push[1:]
            front = h.directions[:, 0] > 0.5
            if front.any():
                front_m = min(front_m, float(clearance[front].min()))
            tight_m = min(tight_m, float(clearance.min()))

        # speed from perceived risk; the binding limit is kept for diagnostics
        limits = {
            "cruise": self._cruise * max(math.cos(heading_err), 0.0),
            "front": risk_limited_speed(
                front_m, latency_s=self.latency_s, stop_margin_m=self.cfg.stop_margin_m
            ),
            "preview": max(preview_visible_m, 0.3) / max(self.latency_s, 0.5),
            # sideways drift over one loop latency (v·τ·sin ψ_drift) must stay within the margins
            "drift": max(tight_m, 0.02)
            / max(self.latency_s * math.sin(self.cfg.drift_angle_rad), 1e-3),
            "contact": 0.1 if tel.in_collision else math.inf,
            "target": target_dist,
        }
        self.last_limit = min(limits, key=limits.__getitem__)
        speed = limits[self.last_limit]
        self.last_speed, self.last_heading_err = speed, heading_err
        surge_fb = 0.5 * (speed - float(tel.linear_velocity @ np.array([cy, sy, 0.0])))
        yaw_rate = wc * heading_err
        # rate feedback on the yaw rate seen, as for surge: the rate the vehicle's yaw-rate
        # mode reaches lags and differs from the stick map's steady value; watching the image
        # turn, the operator closes that gap (measured to help at 1.0 s: OperatorConfig)
        yaw_rate = yaw_rate + self.cfg.yaw_rate_feedback * (yaw_rate - tel.yaw_rate)

        # tight: a wall beside or ahead closer than the move-and-wait margin (depth is held).
        # Move-and-wait answers a move whose result cannot be foreseen (Ferrell 1965); a
        # tight surface that the view shows (in its field of view and, for the DAVS camera,
        # not hidden from it), with the route beyond it in view over the distance covered in
        # one loop latency, is previewed: the operator plans through it at the risk-limited
        # speeds instead of stopping to look. A felt actuator shows no geometry.
        tight_lim = self.cfg.move_and_wait_margin_m * self.traits.caution
        route_seen = preview_visible_m >= max(self.last_speed, 0.0) * self.latency_s
        tight = False
        for axis, m_axis in ((0, front_m - self.cfg.stop_margin_m), (2, margins[2]), (3, margins[3])):
            if m_axis < tight_lim and not (route_seen and self._axis_seen(axis)):
                tight = True
        if self.haptic is not None and felt is not None and float(clearance.min()) < tight_lim:
            tight = True
        phase = self._mw.update(t_ns * 1e-9, tight=tight)
        self.last_phase = phase
        cmd = self.stick.command_for(np.array([speed + surge_fb, v_body[1], v_body[2], yaw_rate]))
        if phase == "wait":  # hands off surge and sway; heading and depth are still held
            cmd[[0, 1]] = 0.0
        cmd = np.minimum(np.maximum(cmd, -1.0), 1.0)  # = np.clip, faster
        hand = self._hand.step(cmd, dt)
        # signal-dependent motor noise (Harris & Wolpert 1998): SD grows with the deflection
        sd = self.cfg.motor_noise_floor + self.cfg.motor_noise_cv * np.abs(hand)
        return np.minimum(np.maximum(hand + sd * motor, -1.0), 1.0)
