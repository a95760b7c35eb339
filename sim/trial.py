"""One trial: clocks and rates, the closed loop, logging (paper III-A, III-D, IV-B).

The loop, on one integer clock of physics ticks (``physics_hz``, default 360):

- **physics** every tick: the vehicle integrates the command the control link
  delivers (held between deliveries; a delivery that falls between two log
  ticks splits the integration there, so every link delay is exact);
- **log and haptics** at ``log_hz`` (90 Hz): the vehicle's state, the haptic
  query at the vehicle (clearance and intensity per actuator), telemetry sent
  into the telemetry link; ``/rov/state``, ``/operator/command``,
  ``/haptics/intensity`` written; collision and haptic onsets tagged on
  ``/sync``; arrival in the target zone checked;
- **operator** at ``operator.rate_hz`` (30 Hz): reads what the telemetry link
  delivers (and the haptic cues: through the telemetry delay or not, as
  ``haptics.through_telemetry_delay`` says), issues a command into the
  control link;
- **viewpoint** at ``davs_hz`` (10 Hz), exocentric only: the DAVS camera
  (:mod:`sim.operator.davs_view`) on the telemetry the operator station has,
  written to ``/davs/viewpoint`` (a ``viewpoint_change`` sync when it picks
  another candidate) and shown to the operator.

The trial ends in the target zone or at the timeout (flagged, ``timeout``
sync). ``log_time`` = session onset + simulation time, in ns. Seeds:
participant traits from ``SeedSequence([study_seed, participant_index])``,
trial noise from ``SeedSequence([study_seed, participant_index, run])`` —
any trial re-runs alone with the same bytes.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from nirsflow import __version__
from nirsflow.config import config_hash
from nirsflow.errors import UserError
from nirsflow.io.trial_log import TrialLogWriter

from .haptics import HapticDisplay
from .link import DelayLine, link_delays, seconds_to_ns
from .operator import (
    Centerline,
    HapticLaw,
    OperatorTraits,
    SyntheticOperator,
    Telemetry,
    learn_stick_map,
)
from .operator.davs_view import DavsCamera
from .trial_config import TrialConfig, resolve_facility
from .trial_metrics import TrialSummary, summarise
from .vehicle import Vehicle
from .world import build_facility

__all__ = ["MODALITIES", "TrialConfig", "TrialSpec", "TrialSummary", "run_trial"]

logger = logging.getLogger(__name__)

MODALITIES = ("egocentric", "haptic", "exocentric")
AXES = ("surge", "sway", "heave", "yaw")


@dataclass(frozen=True)
class TrialSpec:
    """Which trial to run.

    Attributes
    ----------
    participant : str
        Participant label (e.g. ``"01"``).
    participant_index : int
        Index used in the seeds (≥ 0).
    run : int
        Run number within the session (≥ 1), used in the trial seed.
    modality : {"egocentric", "haptic", "exocentric"}
    delay_s : float
        The condition's delay D, s.
    study_seed : int
    session_onset_s : float, default=0.0
        Session-clock time of the trial's start, s (log times are offset by it).
    """

    participant: str
    participant_index: int
    run: int
    modality: Literal["egocentric", "haptic", "exocentric"]
    delay_s: float
    study_seed: int
    session_onset_s: float = 0.0

    def check(self) -> None:
        """Raise :class:`UserError` on values no trial can have."""
        if self.modality not in MODALITIES:
            raise UserError(f"unknown modality '{self.modality}'", hint=f"use one of {', '.join(MODALITIES)}")
        if not (math.isfinite(self.delay_s) and 0.0 <= self.delay_s <= 10.0):
            raise UserError(f"delay must be between 0 and 10 s, got {self.delay_s}")
        if self.participant_index < 0 or self.run < 0 or self.study_seed < 0:
            raise UserError("participant index, run and seed must be >= 0")
        if not (math.isfinite(self.session_onset_s) and self.session_onset_s >= 0.0):
            raise UserError(f"session onset must be >= 0 s, got {self.session_onset_s}")


def _as_axes(cmd: np.ndarray) -> dict[str, float]:
    return dict(zip(AXES, np.asarray(cmd, float).reshape(-1).tolist(), strict=True))


def _yaw_rate(state) -> float:
    return float(np.asarray(state.angular_velocity, float)[2])


def run_trial(
    spec: TrialSpec, *, config: TrialConfig | None = None, out: str | Path, progress: bool = False
) -> TrialSummary:
    """Fly one trial in closed loop and write its MCAP log.

    Parameters
    ----------
    spec : TrialSpec
    config : TrialConfig, optional
        Defaults if omitted.
    out : str or Path
        Destination ``.mcap`` (written as the trial runs: a killed run leaves
        a readable log of everything up to the last flushed second).
    progress : bool, default=False
        Show a tqdm bar over simulated seconds.

    Returns
    -------
    TrialSummary
    """
    spec.check()
    cfg = TrialConfig() if config is None else config
    facility_cfg = resolve_facility(cfg.facility)
    facility_seed = spec.study_seed if cfg.facility_seed is None else cfg.facility_seed
    facility = build_facility(facility_cfg, facility_seed)
    route = facility.route
    centerline = Centerline(route.centerline)

    traits = OperatorTraits.draw(
        np.random.default_rng(np.random.SeedSequence([spec.study_seed, spec.participant_index])),
        cfg.operator.population,
    )
    rng = np.random.default_rng(
        np.random.SeedSequence([spec.study_seed, spec.participant_index, spec.run])
    )

    control_s, telemetry_s = link_delays(spec.delay_s, cfg.link)
    vehicle = Vehicle(facility, cfg.vehicle, physics_hz=cfg.physics_hz)
    vehicle.reset(route.start_position, route.start_yaw)
    display = HapticDisplay(facility, cfg.haptics, half_extents=0.5 * np.asarray(cfg.vehicle.hull_size, float))
    half = 0.5 * np.asarray(cfg.vehicle.hull_size, float)  # the vehicle's box, m
    law = HapticLaw(
        directions=np.asarray(display.sector_directions, float),
        i_max=cfg.haptics.i_max,
        d_thresh=cfg.haptics.d_thresh,
        d_min=cfg.haptics.d_min,
        gamma=cfg.haptics.gamma,
    )
    operator = SyntheticOperator(
        spec.modality,
        facility,
        centerline,
        target_center=route.target_center,
        config=cfg.operator,
        traits=traits,
        rng=rng,
        round_trip_s=control_s + telemetry_s,
        half_extents=half,
        camera_offset=[half[0], 0.0, 0.0],
        haptic=law,
        stick=learn_stick_map(vehicle),
    )
    haptic_suit = spec.modality == "haptic"
    through = cfg.haptics.through_telemetry_delay
    camera = (DavsCamera(facility, config=cfg.exocentric_camera)
              if spec.modality == "exocentric" else None)

    control: DelayLine[np.ndarray] = DelayLine(control_s, initial=np.zeros(4))
    telemetry: DelayLine[Telemetry] = DelayLine(telemetry_s)
    n_act = len(law.directions)
    cues: DelayLine[np.ndarray] = DelayLine(telemetry_s if through else 0.0, initial=np.zeros(n_act))

    P = cfg.physics_hz
    log_every = P // cfg.log_hz
    op_every = int(round(P / cfg.operator.rate_hz))
    davs_every = P // cfg.davs_hz
    n_max = int(math.ceil(cfg.timeout_s * P))
    onset_ns = seconds_to_ns(spec.session_onset_s)

    def t_of(k: int) -> int:
        return (k * 1_000_000_000) // P  # exact integer ns of physics tick k

    trial_meta = {
        "participant": spec.participant,
        "participant_index": spec.participant_index,
        "modality": spec.modality,
        "delay": spec.delay_s,
        "run": spec.run,
        "seeds": {
            "study": spec.study_seed,
            "traits": [spec.study_seed, spec.participant_index],
            "trial": [spec.study_seed, spec.participant_index, spec.run],
            "facility": facility_seed,
        },
        "software_version": __version__,
        "config_hash": config_hash(cfg),
        "delay_split": {"mode": cfg.link.split, "control": control_s, "telemetry": telemetry_s},
        "haptics_through_telemetry_delay": through,
        "visual_to_haptic_latency_s": 0.0 if through else -telemetry_s,
        "session_onset_s": spec.session_onset_s,
        "rates_hz": {"physics": P, "log": cfg.log_hz, "operator": cfg.operator.rate_hz, "davs": cfg.davs_hz},
        "traits": traits.as_dict(),
        "facility": facility_cfg.name,
        "config": cfg.model_dump(mode="json"),
    }
    route_meta = {
        "centerline": np.asarray(route.centerline).tolist(),
        "target": {"center": np.asarray(route.target_center).tolist(), "radius": float(route.target_radius)},
        "start": {"position": np.asarray(route.start_position).tolist(), "yaw": float(route.start_yaw)},
    }

    positions, contacts, clearances, issued_log = [], [], [], []
    issued = np.zeros(4)
    applied = np.zeros(4)
    was_contact = False
    was_buzzing = False
    complete = timed_out = False
    completion_s: float | None = None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(cfg.timeout_s), unit="sim s", desc=f"{spec.modality} {spec.delay_s:g} s")

    v2h = f"visual_to_haptic_latency_ms={1e3 * trial_meta['visual_to_haptic_latency_s']:.1f}"
    writer = TrialLogWriter(out, trial=trial_meta, route=route_meta, flush_interval_s=cfg.flush_interval_s)
    try:
        mesh = facility.mesh
        writer.scene(onset_ns, vertices=mesh.vertices, faces=mesh.faces, centerline=route.centerline)
        writer.sync(onset_ns, "trial_start", f"{spec.modality} delay={spec.delay_s:g}s run={spec.run}")
        k = 0
        while True:
            t_ns = t_of(k)
            log_ns = onset_ns + t_ns
            is_log = k % log_every == 0
            # --- 90 Hz: state and haptic query at the vehicle, telemetry out
            if is_log:
                state = vehicle.state()
                clearance, intensity = display.query(state)
                clearance = np.maximum(np.asarray(clearance, float), 0.0)  # contact: 0
                intensity = np.asarray(intensity, float)
                position = np.asarray(state.position, float)
                orientation = np.asarray(state.orientation, float)
                contact = bool(state.in_collision)
                telemetry.send(
                    t_ns,
                    Telemetry(
                        t_ns, position, orientation, np.asarray(state.linear_velocity, float),
                        _yaw_rate(state), contact, intensity,
                    ),
                )
                cues.send(t_ns, intensity)
            # --- operator: what the links deliver now → a command into the control link
            if k % op_every == 0:
                tel = telemetry.receive(t_ns)
                felt_now = cues.receive(t_ns) if haptic_suit else None
                issued = operator.update(t_ns, tel, felt_now)
                issued_log.append(issued)
                control.send(t_ns, issued)
            applied = control.receive(t_ns)
            # --- 90 Hz: log, events, end of trial
            if is_log:
                felt = cues.receive(t_ns) if haptic_suit else np.zeros(n_act)
                min_clear = float(clearance.min()) if clearance.size else math.inf
                writer.state(
                    log_ns, position=position, orientation=orientation,
                    linear_velocity=state.linear_velocity, angular_velocity=state.angular_velocity,
                    in_collision=contact, min_clearance=min_clear,
                )
                writer.command(log_ns, issued=_as_axes(issued), applied=_as_axes(applied))
                writer.haptics(log_ns, clearance=clearance, intensity=felt)
                if contact and not was_contact:
                    writer.sync(log_ns, "collision_onset", f"min_clearance={min_clear:.3f}m")
                buzzing = bool((felt > 0).any())
                if buzzing and not was_buzzing:
                    active = ",".join(str(i) for i in np.flatnonzero(felt > 0))
                    writer.sync(log_ns, "haptic_onset", f"actuators={active} {v2h}")
                was_contact, was_buzzing = contact, buzzing
                positions.append(position)
                contacts.append(contact)
                clearances.append(min_clear)
                if route.in_target(position):
                    complete, completion_s = True, t_ns / 1e9
                    writer.sync(log_ns, "target_reached", f"t={completion_s:.3f}s")
                    break
                if k >= n_max:
                    timed_out = True
                    writer.sync(log_ns, "timeout", f"after {cfg.timeout_s:g}s")
                    break
                if bar is not None and k % P == 0 and k > 0:
                    bar.update(1)
            # --- 10 Hz: DAVS viewpoint on the telemetry the station has; the operator watches it
            if camera is not None and k % davs_every == 0:
                tel = telemetry.receive(t_ns)
                if tel is not None:
                    view = camera.update(tel.position)
                    writer.viewpoint(log_ns, position=view.position, orientation=view.orientation,
                                     cost=view.cost, candidates=view.candidates)
                    if camera.changed:
                        writer.sync(log_ns, "viewpoint_change", f"candidate={view.index}/{view.candidates}")
                    operator.see_viewpoint(tel.t_ns, position=view.position, rotation=view.rotation,
                                           half_angle_deg=camera.fov_half_angle_deg)
            # --- physics up to the next tick that has work, split where the control link delivers
            k_next = min(
                (k // log_every + 1) * log_every,
                (k // op_every + 1) * op_every,
                (k // davs_every + 1) * davs_every if camera is not None else n_max + log_every,
            )
            while k < k_next:
                applied = control.receive(t_of(k))
                due = control.next_delivery_ns()
                k_stop = k_next
                if due is not None and due < t_of(k_next):
                    k_stop = min(max(k + 1, -(-due * P // 1_000_000_000)), k_next)
                vehicle.step(applied, k_stop - k)
                k = k_stop
    finally:
        writer.close()
        if bar is not None:
            bar.close()

    duration_s = t_of(k) / 1e9
    summary = summarise(
        positions=np.array(positions),
        in_collision=np.array(contacts),
        min_clearance=np.array(clearances),
        issued=np.array(issued_log),
        centerline=centerline,
        complete=complete,
        timed_out=timed_out,
        completion_time_s=completion_s,
        duration_s=duration_s,
        near_miss_m=cfg.near_miss_m,
        sample_hz=cfg.log_hz,
    )
    logger.info("trial %s/%s %s %.1fs: %s", spec.participant, spec.run, spec.modality, spec.delay_s, summary.one_line())
    return summary
