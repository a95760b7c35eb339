"""Workload from events (sim.physio.demands, sim.physio.workload) on hand-built trial logs.

Each test builds a log whose demand it knows by construction (a speed, a
clearance, a wall on one side, a number of command reversals) and checks the
channel against that number; the mechanism tests remove one cause and check
that only the statistic it drives changes. A modality label alone must change
nothing.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from nirsflow.io.trial_log import (
    CommandStream,
    HapticsStream,
    MarginsSeenStream,
    StateStream,
    TrialLog,
    ViewpointStream,
)
from sim.physio.config import DemandConfig, WorkloadConfig
from sim.physio.demands import RESOURCES, demands_from_counts, demands_from_log, visible
from sim.physio.workload import draw_participant, recruitment, trial_workload

HZ = 10.0


def make_log(*, speed=0.5, clearance=0.5, delay=0.5, duration=60.0, modality="egocentric",
             sector_clear=None, viewpoint=None, cam_yaw=0.0, reversals=0, suit=False,
             intensity=None, stall=False, closing=None, heading=0.0, seen=None) -> TrialLog:
    n = int(duration * 90)
    t = 30.0 + np.arange(n) / 90.0
    direction = np.array([math.cos(heading), math.sin(heading), 0.0])
    v = 0.0 if stall else speed
    pos = (t - t[0])[:, None] * v * direction[None, :]
    q = np.tile([0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2)], (n, 1))
    clear = np.full(n, clearance)
    if closing is not None:  # approach a wall at `closing` m/s from `clearance`
        clear = np.maximum(clearance - closing * (t - t[0]), 0.05)
    state = StateStream(t, pos, q, np.tile(v * direction, (n, 1)), np.zeros((n, 3)),
                        np.zeros(n, bool), clear)
    issued = np.zeros((n, 4))
    issued[:, 0] = 0.6
    if reversals:
        edges = np.linspace(0, n, reversals + 2).astype(int)
        for k in range(reversals + 1):
            issued[edges[k]:edges[k + 1], 3] = 0.5 * (-1) ** k
    cmd = CommandStream(t, issued, issued)
    sc = np.ones((n, 8)) if sector_clear is None else np.tile(sector_clear, (n, 1))
    inten = np.zeros((n, 8)) if intensity is None else intensity
    hap = HapticsStream(t, sc, inten)
    if viewpoint is None:
        vp = ViewpointStream(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0))
    else:
        cq = np.tile([0.0, 0.0, math.sin(cam_yaw / 2), math.cos(cam_yaw / 2)], (n, 1))
        vp = ViewpointStream(t, pos + np.asarray(viewpoint)[None, :], cq, np.zeros(n))
    centre = np.stack([np.linspace(0, 100, 201) * direction[0],
                       np.linspace(0, 100, 201) * direction[1], np.zeros(201)], axis=1)
    trial = {"modality": modality, "delay": delay, "delay_split": {"control": delay / 2,
             "telemetry": delay / 2}, "traits": {"reaction_time_s": 0.3},
             "station": {"modality": modality, "haptic_suit": suit}}
    sync = pd.DataFrame({"t": [t[0]], "event": ["trial_start"], "detail": [""]})
    ms = (MarginsSeenStream.empty() if seen is None
          else MarginsSeenStream(t, np.tile(np.asarray(seen, bool), (n, 1))))
    return TrialLog(Path("x.mcap"), trial, {"centerline": centre, "target": None}, state, cmd,
                    hap, vp, sync, False, ms)


CFG = DemandConfig()


def mean_of(log, key):
    return demands_from_log(log, CFG, sfreq=HZ).mean()[key]


def test_unseen_travel_is_speed_times_loop_latency():
    for speed, delay in ((0.5, 1.0), (0.3, 0.2), (0.8, 0.0)):
        got = mean_of(make_log(speed=speed, delay=delay), "spatial_wm")
        assert got == pytest.approx(speed * delay / CFG.wm_ref_m, rel=1e-6)


def test_steering_index_rate_is_speed_over_width():
    got = demands_from_log(make_log(speed=0.6, clearance=0.4), CFG, sfreq=HZ)
    assert got.channels["visual_spatial"][5:].mean() == pytest.approx(
        0.6 / (2 * 0.4) / CFG.steer_rate_ref_per_s, rel=1e-6)


def test_hidden_margin_counts_only_when_the_view_does_not_show_it():
    left_wall = np.ones(8)
    left_wall[1] = 0.2  # sector "left": 0.8 near
    near = (CFG.near_m - 0.2) / CFG.near_m
    ego = mean_of(make_log(sector_clear=left_wall), "visual_spatial")
    open_ego = mean_of(make_log(), "visual_spatial")
    assert ego - open_ego == pytest.approx(CFG.hidden_margin_weight * near, rel=1e-6)
    # a DAVS camera on the left of the vehicle, level, looking along the heading: it sees
    # the left margin, no rotation between view and vehicle
    davs = mean_of(make_log(sector_clear=left_wall, viewpoint=(0.0, 2.0, 0.0)), "visual_spatial")
    open_davs = mean_of(make_log(viewpoint=(0.0, 2.0, 0.0)), "visual_spatial")
    assert davs == pytest.approx(open_davs, rel=1e-9)
    # the same camera on the right hides it
    right = mean_of(make_log(sector_clear=left_wall, viewpoint=(0.0, -2.0, 0.0)),
                    "visual_spatial")
    assert right - open_davs == pytest.approx(CFG.hidden_margin_weight * near, rel=1e-6)


def test_hidden_margins_are_read_from_what_the_log_says_the_view_showed():
    # /view/margins_seen, when logged, replaces the geometric stand-in: the same left wall,
    # the same camera, and only the logged flag for the left sector (index 1) differs
    left_wall = np.ones(8)
    left_wall[1] = 0.2
    near = (CFG.near_m - 0.2) / CFG.near_m
    shown, hidden = np.ones(8, bool), np.ones(8, bool)
    hidden[1] = False
    for viewpoint in (None, (0.0, 2.0, 0.0), (0.0, -2.0, 0.0)):  # onboard; DAVS left; DAVS right
        a = demands_from_log(make_log(sector_clear=left_wall, viewpoint=viewpoint, seen=shown), CFG, sfreq=HZ)
        b = demands_from_log(make_log(sector_clear=left_wall, viewpoint=viewpoint, seen=hidden), CFG, sfreq=HZ)
        assert a.info["margins_seen"] == b.info["margins_seen"] == "log"
        assert b.mean()["visual_spatial"] - a.mean()["visual_spatial"] == pytest.approx(
            CFG.hidden_margin_weight * near, rel=1e-6)
    # the open sectors cost nothing whether seen or not; the vertical sectors count like the others
    top_and_bottom = np.ones(8)
    top_and_bottom[6:] = 0.2
    unseen = np.zeros(8, bool)
    assert mean_of(make_log(sector_clear=top_and_bottom, seen=unseen), "visual_spatial") == pytest.approx(
        mean_of(make_log(seen=unseen), "visual_spatial") + CFG.hidden_margin_weight * 2 * near, rel=1e-6)
    # a log without the topic falls back on the view's geometry
    assert demands_from_log(make_log(sector_clear=left_wall), CFG, sfreq=HZ).info["margins_seen"] == "geometry"


def hidden_cost(sector_clear, **kw):
    """Visual-spatial demand of a log with these sector clearances minus that of open water."""
    return (mean_of(make_log(sector_clear=sector_clear, **kw), "visual_spatial")
            - mean_of(make_log(**kw), "visual_spatial"))


def test_a_hidden_floor_below_the_vehicle_counts_when_the_log_says_it_was_not_seen():
    # only the bottom sector (index 7) is near: 0.25 m → (1 − 0.25) / 1 = 0.75 near
    floor = np.ones(8)
    floor[7] = 0.25
    near = (CFG.near_m - 0.25) / CFG.near_m
    not_seen, seen = np.ones(8, bool), np.ones(8, bool)
    not_seen[7] = False
    for viewpoint in (None, (0.0, 2.0, 2.0), (0.0, 2.0, -2.0)):  # onboard; DAVS above; below
        assert hidden_cost(floor, viewpoint=viewpoint, seen=not_seen) == pytest.approx(
            CFG.hidden_margin_weight * near, rel=1e-6)
        assert hidden_cost(floor, viewpoint=viewpoint, seen=seen) == pytest.approx(0.0, abs=1e-12)
    # the top sector (index 6) alike
    ceiling = np.ones(8)
    ceiling[6] = 0.25
    not_seen = np.ones(8, bool)
    not_seen[6] = False
    assert hidden_cost(ceiling, seen=not_seen) == pytest.approx(CFG.hidden_margin_weight * near, rel=1e-6)


def test_geometric_fallback_vertical_rule_against_hand_values():
    # straight up and straight down; a camera pitch (elevation above the vehicle) per row
    yaw = np.array([np.nan, np.nan, math.radians(20.0)])
    elev = np.array([math.pi / 2, -math.pi / 2, 0.0])
    pitch = np.radians([-45.0, 0.0, 30.0, 90.0])
    rel = np.full(4, math.pi / 2)  # the camera on the vehicle's left
    # onboard 80° × 60°: nothing straight above or below is in view; ±20° ahead is
    got = visible(yaw, rel, pitch, onboard=True, cfg=CFG, sector_elevation=elev)
    np.testing.assert_array_equal(got, np.tile([0.0, 0.0, 1.0], (4, 1)))
    # a 180° vertical field reaches the poles (a 100° one still does not)
    wide = DemandConfig(onboard_vfov_deg=180.0)
    np.testing.assert_array_equal(visible(yaw, rel, pitch, onboard=True, cfg=wide,
                                          sector_elevation=elev)[:, :2], np.ones((4, 2)))
    mid = DemandConfig(onboard_vfov_deg=100.0)
    np.testing.assert_array_equal(visible(yaw, rel, pitch, onboard=True, cfg=mid,
                                          sector_elevation=elev)[:, :2], np.zeros((4, 2)))
    # DAVS: the facing rule with c = ±sin pitch, (c − cos 150°)/(1 − cos 150°) clipped to [0, 1]
    got = visible(yaw, rel, pitch, onboard=False, cfg=CFG, sector_elevation=elev)
    cos_max = math.cos(math.radians(CFG.davs_hidden_angle_deg))
    s = math.sqrt(0.5)
    share = [max(0.0, (c - cos_max) / (1.0 - cos_max)) for c in (-s, 0.0, 0.5, 1.0)]
    np.testing.assert_allclose(got[:, 0], share, atol=1e-12)
    np.testing.assert_allclose(got[:, 0], [0.08516, 0.46410, 0.73205, 1.0], atol=1e-5)  # by hand
    np.testing.assert_allclose(got[:, 1], [0.84304, 0.46410, 0.19615, 0.0], atol=1e-5)
    # the sector around the hull keeps its rule: facing (yaw 70° off the camera) or looking down
    facing = (math.cos(math.radians(70.0)) - cos_max) / (1.0 - cos_max)
    np.testing.assert_allclose(got[:, 2], [facing, facing, max(facing, 0.5), 1.0], atol=1e-12)


def test_geometric_fallback_counts_top_and_bottom_in_a_log_without_margins_seen():
    near = (CFG.near_m - 0.25) / CFG.near_m
    w = CFG.hidden_margin_weight
    floor, ceiling = np.ones(8), np.ones(8)
    floor[7] = ceiling[6] = 0.25
    # onboard camera: neither is ever in view
    assert hidden_cost(floor) == pytest.approx(w * near, rel=1e-6)
    assert hidden_cost(ceiling) == pytest.approx(w * near, rel=1e-6)
    # DAVS camera 2 m left and 2 m above (pitch 45°): the ceiling gap faces it (c = sin 45°),
    # the floor lies mostly behind the hull (c = −sin 45°); shares 0.843 and 0.085 by hand
    above = (0.0, 2.0, 2.0)
    assert hidden_cost(ceiling, viewpoint=above) == pytest.approx(w * near * (1 - 0.843039), rel=1e-5)
    assert hidden_cost(floor, viewpoint=above) == pytest.approx(w * near * (1 - 0.085164), rel=1e-5)
    # from 2 m below, the other way round; from level, both seen in profile (share 0.464)
    below = (0.0, 2.0, -2.0)
    assert hidden_cost(floor, viewpoint=below) == pytest.approx(w * near * (1 - 0.843039), rel=1e-5)
    assert hidden_cost(ceiling, viewpoint=below) == pytest.approx(w * near * (1 - 0.085164), rel=1e-5)
    assert hidden_cost(floor, viewpoint=(0.0, 2.0, 0.0)) == pytest.approx(
        w * near * (1 - 0.464102), rel=1e-5)
    assert demands_from_log(make_log(sector_clear=floor, viewpoint=above), CFG,
                            sfreq=HZ).info["margins_seen"] == "geometry"


def test_mental_rotation_costs_the_davs_view():
    base = mean_of(make_log(viewpoint=(-2.0, 0.0, 1.0), cam_yaw=0.0), "visual_spatial")
    turned = mean_of(make_log(viewpoint=(-2.0, 0.0, 1.0), cam_yaw=math.pi / 2), "visual_spatial")
    assert turned - base == pytest.approx(CFG.rotation_weight * 0.5, rel=1e-6)


def test_decisions_count_reversals_and_transitions():
    k = 6
    d = demands_from_log(make_log(reversals=k, duration=120.0), CFG, sfreq=HZ)
    # the smoothed rate integrates to the number of events (k reversals, the smoother's
    # tail after the last one lost): ∫ rate dt ≈ k
    events = d.channels["decision"].sum() / HZ * CFG.decision_ref_per_s
    assert events == pytest.approx(k, abs=0.6)
    none = demands_from_log(make_log(reversals=0), CFG, sfreq=HZ).channels["decision"]
    assert none.max() == 0.0


def test_tactile_only_when_the_suit_is_on():
    n = 60 * 90
    inten = np.zeros((n, 8))
    inten[1000:1500, 1] = 0.8
    inten[3000:3300, 4] = 0.8
    off = mean_of(make_log(intensity=inten, suit=False), "tactile")
    on = demands_from_log(make_log(intensity=inten, suit=True), CFG, sfreq=HZ)
    assert off == 0.0
    onsets = (on.channels["tactile"] - CFG.tactile_intensity_weight
              * np.interp(on.t, 30.0 + np.arange(n) / 90.0, inten.max(axis=1)))
    assert onsets.sum() / HZ * CFG.cue_ref_per_s == pytest.approx(2.0, abs=0.3)


def test_time_pressure_when_contact_comes_before_the_loop_can_answer():
    # closing at 0.5 m/s from 1.5 m: time to contact drops below loop + RT = 1.3 s at 0.65 m
    d = demands_from_log(make_log(clearance=1.5, closing=0.5, delay=1.0, duration=10.0), CFG,
                         sfreq=HZ)
    p = d.channels["time_pressure"]
    t0 = d.t - d.t[0]
    assert p[(t0 > 0.5) & (t0 < 1.0)].max() < 0.05  # TTC ≈ 2.5 s
    # TTC = (1.5 − 0.5 t) / 0.5; pressure = σ((loop 1.0 + RT 0.3 − TTC) / width)
    sel = (t0 > 0.6) & (t0 < 2.6)
    ttc = (1.5 - 0.5 * t0[sel]) / 0.5
    ref = 1.0 / (1.0 + np.exp(-(1.3 - ttc) / CFG.pressure_width_s))
    np.testing.assert_allclose(p[sel], ref, atol=0.02)
    assert p[(t0 > 2.3) & (t0 < 2.6)].min() > 0.9  # TTC ≤ 0.7 s
    assert mean_of(make_log(), "time_pressure") < 1e-3  # no approach


def test_a_modality_label_alone_changes_nothing():
    wall = np.ones(8)
    wall[[1, 4]] = 0.3
    a = demands_from_log(make_log(modality="egocentric", sector_clear=wall), CFG, sfreq=HZ)
    for label in ("haptic", "exocentric"):
        b = demands_from_log(make_log(modality=label, sector_clear=wall), CFG, sfreq=HZ)
        for r in RESOURCES:
            np.testing.assert_array_equal(a.channels[r], b.channels[r])
    wl = WorkloadConfig()
    person = draw_participant(np.random.default_rng(0), wl)
    wa = trial_workload(a, person, wl, modality="egocentric", delay_s=0.5)
    wb = trial_workload(a, person, wl, modality="exocentric", delay_s=0.5)
    np.testing.assert_array_equal(wa.roi_recruitment["APFC"], wb.roi_recruitment["APFC"])


def test_counts_fallback_has_no_modality_term():
    kw = dict(delay_s=0.5, n_corrections=20, n_near_misses=2, collision_rate_pct=0.1, cfg=CFG,
              sfreq=HZ)
    a = demands_from_counts(10.0, 60.0, **kw)
    assert a.mean()["spatial_wm"] == pytest.approx(CFG.nominal_speed_m_s * 0.5 / CFG.wm_ref_m)
    assert a.mean()["decision"] == pytest.approx(20 / 60.0 / CFG.decision_ref_per_s)


def test_conflict_term_follows_wickens_matrix():
    wl = WorkloadConfig(trial_demand_sd=0.0, roi_resource_sd=0.0)
    person = draw_participant(np.random.default_rng(0), wl)
    d = demands_from_log(make_log(speed=0.5, delay=1.0), CFG, sfreq=HZ)
    w = trial_workload(d, person, wl)
    x = d.mean()
    m = wl.roi_resources["APFC"]
    expected = (wl.base_demand + sum(m[r] * wl.resource_weight[r] * x[r] for r in RESOURCES)
                + wl.conflict_scale * sum(c * x[a] * x[b] for a, b, c in
                                          ((*k.split("|"), v) for k, v in wl.conflict.items())))
    assert w.roi_demand["APFC"][5:].mean() == pytest.approx(expected, rel=1e-3)


def test_effort_is_withdrawn_when_success_looks_impossible():
    wl = WorkloadConfig(capacity_mean=10.0, capacity_sd=0.0)
    person = draw_participant(np.random.default_rng(0), wl)
    moving = trial_workload(demands_from_log(make_log(), CFG, sfreq=HZ), person, wl)
    stuck = trial_workload(demands_from_log(make_log(stall=True), CFG, sfreq=HZ), person, wl)
    late = moving.t - moving.t[0] > 30.0
    assert moving.success[late].min() > 0.9
    assert stuck.success[late].max() < 0.1
    np.testing.assert_allclose(stuck.roi_recruitment["APFC"][late], wl.collapse_floor, atol=0.05)
    # while it is possible, recruitment follows demand (motivational intensity)
    np.testing.assert_allclose(moving.roi_recruitment["APFC"][late],
                               moving.roi_demand["APFC"][late], rtol=0.05)


def test_recruitment_rises_then_falls_with_demand():
    wl = WorkloadConfig()
    d = np.linspace(0.5, 4.0, 200)
    r, _ = recruitment(d, 1.8, wl)
    assert d[np.argmax(r)] == pytest.approx(1.8, abs=0.2)
    r_low, _ = recruitment(d, 1.8, wl, success=0.0)
    np.testing.assert_allclose(r_low, wl.collapse_floor)
