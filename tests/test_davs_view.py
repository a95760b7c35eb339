"""Tests for sim.operator.davs_view (the DAVS camera of a trial) and the exocentric perception from it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator
from mcap.reader import make_reader
from numpy.testing import assert_allclose

from nirsflow.io.schemas import SCHEMAS
from nirsflow.io.trial_log import read_trial_log
from sim.operator import (
    Centerline,
    OperatorConfig,
    OperatorTraits,
    SyntheticOperator,
    Telemetry,
    quat_to_matrix,
)
from sim.operator.davs_view import (
    DavsCamera,
    ExoCameraConfig,
    MapCloud,
    map_cloud_for,
)
from sim.operator.perception import camera_sees, hidden_margin_axes
from sim.stations import CloudMap, ExocentricStation, StationContext
from sim.trial import TrialConfig, TrialSpec, run_trial
from sim.world import Facility, Route, box, cylinder, preset

HALF = np.array([0.23, 0.29, 0.13])  # BlueROV2 Heavy frame, half extents (m)
W, H, T = 1.5, 1.2, 0.2  # corridor half width, half height, wall thickness (m)
X0, X1 = -4.0, 6.0  # corridor ends (m)


def _corridor(*extra, seed: int = 3) -> Facility:
    """A closed box corridor along +x: free water |y| < W, |z| < H, X0 < x < X1, plus ``extra`` solids."""
    cx, hx = (X0 + X1) / 2, (X1 - X0) / 2 + T
    prims = [
        box([cx, 0, -H - T / 2], [hx, W + T, T / 2], label="floor"),
        box([cx, 0, H + T / 2], [hx, W + T, T / 2], label="roof"),
        box([cx, W + T / 2, 0], [hx, T / 2, H], label="wall"),
        box([cx, -W - T / 2, 0], [hx, T / 2, H], label="wall"),
        box([X0 - T / 2, 0, 0], [T / 2, W, H], label="wall"),
        box([X1 + T / 2, 0, 0], [T / 2, W, H], label="wall"),
        *extra,
    ]
    line = np.array([[X0 + 0.5, 0.0, 0.0], [X1 - 0.5, 0.0, 0.0]])
    route = Route(centerline=line, start_position=line[0].copy(), start_yaw=0.0,
                  target_center=line[-1].copy(), target_radius=0.5)
    return Facility(preset("small"), seed, tuple(prims), route, H)


@pytest.fixture(scope="module")
def corridor():
    return _corridor()


# --- the map cloud ------------------------------------------------------------------------


def test_map_points_are_the_inner_surface_of_the_corridor_at_the_density(corridor):
    cfg = ExoCameraConfig(density_per_m2=20.0)
    cloud = MapCloud.from_facility(corridor, cfg)
    pts = cloud.points
    # on the mesh (trimesh's own closest point), and only on the faces facing the water
    _, dist, _ = trimesh.proximity.closest_point(corridor.mesh, pts)
    assert dist.max() < 1e-9
    inner = (np.abs(pts[:, 1]) <= W + 1e-9) & (np.abs(pts[:, 2]) <= H + 1e-9)
    inner &= (pts[:, 0] >= X0 - 1e-9) & (pts[:, 0] <= X1 + 1e-9)
    assert inner.all()
    # area-uniform: the count is Poisson-close to density × inner area
    area = 2 * (X1 - X0) * (2 * W) + 2 * (X1 - X0) * (2 * H) + 2 * (2 * W) * (2 * H)
    expected = 20.0 * area
    assert abs(len(pts) - expected) < 5 * math.sqrt(expected)
    # same facility seed, same points; another seed, other points
    again = MapCloud.from_facility(corridor, cfg).points
    assert np.array_equal(again, pts)
    assert not np.array_equal(MapCloud.from_facility(_corridor(seed=4), cfg).points[:10], pts[:10])


def test_map_cloud_for_shares_one_facility_and_tells_facilities_apart():
    first = map_cloud_for(_corridor())
    assert map_cloud_for(_corridor()) is first  # rebuilt facility, same solids and seed
    assert np.array_equal(first.points, MapCloud.from_facility(_corridor()).points)
    pillar = map_cloud_for(_corridor(cylinder([1.0, 0.0, 0.0], 0.2, H, "z", label="pillar")))
    assert pillar is not first and not np.array_equal(pillar.points[:10], first.points[:10])
    assert map_cloud_for(_corridor(seed=5)) is not first


def test_local_cloud_is_exactly_the_samples_within_the_radius(corridor):
    camera = DavsCamera(corridor, config=ExoCameraConfig(max_local_points=None))
    pts = camera.cloud.points
    for centre in ([0.0, 0.0, 0.0], [4.5, 1.0, -0.5], [X0, 0.0, H]):
        got = camera.local_cloud(centre)
        brute = pts[np.sum((pts - centre) ** 2, axis=1) <= 3.4**2]  # DavsConfig.local_radius
        assert np.array_equal(got, brute)  # the same points, in the stored order
    capped = DavsCamera(corridor, config=ExoCameraConfig(max_local_points=100), cloud=camera.cloud)
    first = pts[np.sum(pts**2, axis=1) <= 3.4**2][:100]
    assert np.array_equal(capped.local_cloud([0.0, 0.0, 0.0]), first)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(0, 400),
    radius=st.floats(0.05, 3.0),
    cap=st.one_of(st.none(), st.integers(1, 50)),
)
def test_map_cloud_around_matches_brute_force(seed, n, radius, cap):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-2, 2, (n, 3))
    centre = rng.uniform(-2, 2, 3)
    got = MapCloud(pts).around(centre, radius, max_points=cap)
    d2 = np.sum((pts - centre) ** 2, axis=1)
    ref = pts[d2 <= radius**2][:cap]
    assert len(got) == len(ref)
    assert np.array_equal(got, ref)


# --- the camera -------------------------------------------------------------------------


def test_davs_sees_past_a_pillar_that_blocks_the_chase_camera():
    p_rov = np.array([0.0, 0.0, 0.0])
    # the old chase camera: R = 1.7 m behind the vehicle (heading +x) and 30° above
    chase = p_rov + 1.7 * np.array([-math.cos(math.radians(30)), 0.0, math.sin(math.radians(30))])
    mid = 0.5 * (chase + p_rov)
    pillar = cylinder([mid[0], mid[1], 0.0], 0.2, H, "z", label="pillar")
    facility = _corridor(pillar)

    def blocked(eye):
        to = p_rov - np.asarray(eye)
        return bool(facility.raycast(eye[None], to[None], 10.0)[0] < np.linalg.norm(to) - 0.05)

    assert blocked(chase)  # the pillar stands in the chase camera's line of sight
    camera = DavsCamera(facility)
    view = camera.update(p_rov)
    assert view.candidates > 1 and camera.changed
    assert not blocked(view.position)
    assert facility.distance(view.position[None])[0] > 0  # in the water, not inside a solid
    # its J_occ is below that of the candidate nearest the chase position
    from sim.davs import occlusion_cost

    cloud = camera.local_cloud(p_rov)
    cands = p_rov + camera.optimizer.offsets
    near_chase = cands[np.argmin(np.linalg.norm(cands - chase, axis=1))]
    j_occ = occlusion_cost(np.stack([view.target, near_chase]), p_rov, cloud, cylinder_radius=0.3)
    assert j_occ[0] < j_occ[1]
    assert view.cost["occlusion"] == pytest.approx(j_occ[0])
    # the next frames keep a clear view; the chosen candidate is kept (no change tag)
    for _ in range(5):
        view = camera.update(p_rov)
        assert not blocked(view.position)
    assert not camera.changed


# --- exocentric perception from the camera ------------------------------------------------


class _Wall:
    """One infinite plane x = 1 m (rays meet it at t = (1 − o_x)/d_x)."""

    def raycast(self, origins, dirs, max_dist):
        o, d = np.asarray(origins, float), np.asarray(dirs, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (1.0 - o[:, 0]) / d[:, 0]
        t = np.where(t > 0, t, np.inf)
        return np.where(t <= max_dist, t, np.inf)


def test_camera_sees_what_is_in_its_cone_and_in_front_of_the_wall():
    eye, fwd = np.zeros(3), np.array([1.0, 0.0, 0.0])
    targets = np.array([
        [0.5, 0.0, 0.0],  # ahead, before the wall: seen
        [1.0, 0.2, 0.0],  # on the wall: seen
        [2.0, 0.0, 0.0],  # behind the wall: hidden
        [0.5, 1.0, 0.0],  # 63° off the axis: outside a 60° cone
        [0.5, 0.8, 0.0],  # 58° off the axis: inside
        [-1.0, 0.0, 0.0],  # behind the camera
    ])
    got = camera_sees(_Wall(), eye, targets, forward=fwd, cos_half_angle=math.cos(math.radians(60)))
    assert got.tolist() == [True, True, False, False, True, False]


def test_hidden_margin_axes_flags_the_margins_set_by_unseen_surfaces():
    hits = np.array([[0.0, 0.8, 0.0], [0.0, -0.6, 0.0], [0.0, -0.9, 0.0], [1.0, 0.0, 0.0], [np.nan] * 3])
    seen = np.array([True, False, True, True, False])
    # left: its only point is seen; right: the nearest point (0.6) is hidden, a farther one seen;
    # front (and its left half, y ≥ 0): seen; back, up, down, front right: no surface
    assert hidden_margin_axes(hits, seen, HALF).tolist() == [False, False, False, True, False, False,
                                                             False, False]
    assert hidden_margin_axes(hits, ~seen, HALF).tolist() == [True, False, True, False, False, False,
                                                              True, False]


class _Writer:
    """Takes the station's log calls (the station's topics are tested with a real log below)."""

    def __init__(self):
        self.calls = []

    def viewpoint(self, *args, **kwargs):
        self.calls.append("viewpoint")

    def sync(self, *args, **kwargs):
        self.calls.append("sync")

    def image(self, *args, **kwargs):
        self.calls.append("image")


def _station(facility, exo_map=None):
    ctx = StationContext(facility=facility, config=TrialConfig(), half_extents=HALF, telemetry_s=0.0,
                         n_actuators=8)
    return ExocentricStation(ctx, exo_map=exo_map)


def _operator(facility, station, *, round_trip_s=0.0, route=((X0 + 0.5, 0, 0), (X1 - 0.5, 0, 0))):
    return SyntheticOperator(
        "exocentric", facility, Centerline(np.asarray(route, float)), target_center=list(route[-1]),
        config=OperatorConfig(), traits=OperatorTraits(), rng=np.random.default_rng(0),
        round_trip_s=round_trip_s, half_extents=HALF, camera_offset=[0.23, 0, 0], view=station.view,
    )


def _hover(station, op, p, seconds=6.0):
    """The vehicle held at ``p`` (heading +x); the station at 10 Hz, the operator at 30 Hz.

    Returns the commands issued and the margins judged after the first second.
    """
    p = np.asarray(p, float)
    cmds, margins, writer = [], [], _Writer()
    for k in range(int(30 * seconds)):
        t = round(k * 1e9 / 30)
        tel = Telemetry(t, p, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), 0.0, False)
        if k % 3 == 0:
            station.tick(t, t, tel, writer=writer, operator=op)
        cmds.append(op.update(t, tel))
        margins.append(op.last_margins.copy())
    assert "viewpoint" in writer.calls
    return np.array(cmds[30:]), np.array(margins[30:])


def test_exocentric_perception_reads_the_map_render_not_the_facility(corridor):
    station = _station(corridor)
    op = _operator(corridor, station)
    _hover(station, op, [0.0, 0.0, 0.0], seconds=1.5)
    tel = Telemetry(0, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), 0.0, False)
    ahead = np.array([[s, 0.0, 0.0] for s in (3.0, 2.25, 1.5, 0.9, 0.45)])
    look = station.view.look(tel, ahead)
    # the points it reads are the map's Gaussians, on the corridor's surfaces
    pts = station.last_frame.points
    assert len(pts) > 300
    assert np.abs(corridor.distance(pts)).max() < 1e-6
    # the side walls it shows, at their true distance beyond the box (the map's grid: ~6 cm)
    seen_sides = np.isfinite(look.margins[[2, 3]])
    assert seen_sides.any()
    assert_allclose(look.margins[[2, 3]][seen_sides], W - HALF[1], atol=0.07)
    assert look.visible.all()  # the route ahead is open water in the map too
    # a panel across the corridor at x = 1.2 m that only the MAP holds (a floater): the route
    # beyond it is hidden, the route before it seen, and the front margin is the panel's
    yy, zz = np.meshgrid(np.arange(-W, W, 0.1), np.arange(-H, H, 0.1))
    panel = np.c_[np.full(yy.size, 1.2), yy.ravel(), zz.ravel()]
    full = station.map
    floater = CloudMap(np.vstack([full.points, panel]), scale_m=full.scale_m,
                       normals=np.vstack([full.normals, np.tile([-1.0, 0, 0], (len(panel), 1))]),
                       cloud_points=full.cloud_points)
    station2 = _station(corridor, floater)
    op2 = _operator(corridor, station2)
    _hover(station2, op2, [0.0, 0.0, 0.0], seconds=1.5)
    look2 = station2.view.look(tel, ahead)
    assert look2.visible.tolist() == [False, False, False, True, True]
    assert look2.margins[0] == pytest.approx(1.2 - HALF[0], abs=0.07)
    assert look.margins[0] > 3.0  # without the floater the front is the far end wall
    # no frame yet: nothing seen
    fresh = _operator(corridor, _station(corridor))
    blind = fresh.view_model.look(tel, ahead)
    assert not blind.visible.any() and np.isinf(blind.margins).all()


def test_a_hole_in_the_map_over_a_tight_place_changes_the_exocentric_operator():
    """Same facility, same seeds; only the map differs. Perception that read the true mesh
    would judge, and fly, the two alike."""
    pinch = box([1.5, W - 0.475, 0.0], [0.5, 0.475, H], label="pinch")  # its face at y = 0.55
    facility = _corridor(pinch)
    full = CloudMap.from_facility(facility)
    holed = full.without([1.5, 0.55, 0.0], 0.9)
    assert len(holed.points) < len(full.points)
    gap = 0.55 - HALF[1]  # true left margin beside the pinch, 0.26 m
    out = {}
    for name, exo_map in (("full", full), ("holed", holed)):
        station = _station(facility, exo_map)
        op = _operator(facility, station, round_trip_s=1.0)
        cmds, margins = _hover(station, op, [1.5, 0.0, 0.0])
        tel = Telemetry(0, np.array([1.5, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), 0.0, False)
        out[name] = (cmds, margins, station.view.look(tel, np.zeros((0, 3))).margins)
    # the complete map shows the pinch's face at its distance; the holed map shows nothing there
    assert out["full"][2][2] == pytest.approx(gap, abs=0.07)
    assert out["holed"][2][2] > 0.9
    judged_full, judged_holed = np.median(out["full"][1][:, 2]), np.median(out["holed"][1][:, 2])
    assert judged_full < 0.4 < judged_holed  # judged 0.74 × 0.26 m with the complete map
    # and the operator flies differently: the commands differ by far more than motor noise
    diff = np.abs(out["full"][0].mean(axis=0) - out["holed"][0].mean(axis=0))
    assert diff.max() > 0.1


# --- the trial ----------------------------------------------------------------------------


def test_exocentric_trial_logs_davs_viewpoints_at_10_hz(tmp_path):
    out = tmp_path / "exo.mcap"
    cfg = TrialConfig(facility="small", timeout_s=12.0)
    spec = TrialSpec("01", 1, 1, "exocentric", 0.5, 2026)  # split: 0.25 s on telemetry
    run_trial(spec, config=cfg, out=out)
    log = read_trial_log(out)
    vp, state = log.viewpoint, log.state
    assert len(vp.t) >= 110
    assert_allclose(np.diff(vp.t), 0.1, atol=1e-9)  # 10 Hz, every frame
    assert vp.t[0] == pytest.approx(0.3)  # the first 10 Hz tick after telemetry arrives (0.25 s)

    validator = Draft202012Validator(SCHEMAS["nirsflow.Viewpoint"])
    with open(out, "rb") as f:
        msgs = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/davs/viewpoint"])]
    for m in msgs:
        validator.validate(m)
    assert {m["candidates"] for m in msgs} == {192}
    cost = {k: np.array([m["cost"][k] for m in msgs]) for k in msgs[0]["cost"]}
    # J = α·J_occ − β·J_ent + γ·J_smooth + δ·J_dist with the paper's α, β, γ, δ (III-B)
    assert_allclose(cost["total"], 1.0 * cost["occlusion"] - 0.3 * cost["entropy"]
                    + 0.8 * cost["smoothness"] + 0.5 * cost["distance"], atol=1e-12)
    assert np.all((cost["occlusion"] >= 0) & (cost["occlusion"] <= 1))
    assert np.all((cost["entropy"] >= 0) & (cost["entropy"] <= 1 + 1e-12))
    # candidates at 0.8 R, R, 1.2 R: J_dist ∈ {0.04, 0}
    assert np.all(np.isclose(cost["distance"], 0.04) | np.isclose(cost["distance"], 0.0, atol=1e-20))
    # the EMA: c_final(t) − c_final(t−1) = α_s (c* − c_final(t−1)), so |Δc_final|²/R² = α_s²·J_smooth
    assert cost["smoothness"][0] == 0.0
    step2 = np.sum(np.diff(vp.position, axis=0) ** 2, axis=1) / 1.7**2
    assert_allclose(step2, 0.09 * cost["smoothness"][1:], rtol=1e-9, atol=1e-15)
    # the camera looks at the vehicle as the station saw it: one telemetry delay late
    for t, pos, q in zip(vp.t, vp.position, vp.orientation):
        k = np.flatnonzero(state.t <= t - 0.25 + 1e-9)[-1]
        aim = state.position[k] - pos
        assert_allclose(quat_to_matrix(q)[:, 0], aim / np.linalg.norm(aim), atol=1e-9)
    # a viewpoint_change tag at the first frame, and each at a frame
    changes = log.sync[log.sync.event == "viewpoint_change"]
    assert len(changes) >= 1 and changes.t.iloc[0] == pytest.approx(vp.t[0])
    assert all(np.min(np.abs(vp.t - t)) < 1e-9 for t in changes.t)
    assert changes.detail.str.fullmatch(r"candidate=\d+/192").all()


# --- the survey map in the station (TrialConfig.exo_map = "survey") -------------------------


class _SeeingOperator:
    def __init__(self):
        self.frames = []

    def see_frame(self, frame):
        self.frames.append(frame)


def _survey_of(facility):
    """A survey map of the corridor without building one: the mesh stand-in's Gaussians, each
    assigned to the survey keyframe whose station covers its x (keyframes at arc 0, 3.5, 7 m,
    i.e. x = −3.5, 0, 3.5; a Gaussian at x ≥ 2.5 belongs to the last)."""
    from sim.splat.survey import SurveyMap, TimedMap

    g = CloudMap.from_facility(facility).gmap
    x = g.means.detach().numpy()[:, 0]
    keyframe_of = np.where(x < -1.0, 0, np.where(x < 2.5, 1, 2)).astype(np.int64)
    arcs = np.array([0.0, 3.5, 7.0])
    stamps = np.round(arcs[keyframe_of] / 0.3 * 1e9).astype(np.int64)
    return SurveyMap(TimedMap(g, stamps), keyframe_of, arcs)


def test_the_survey_map_shows_only_what_the_delayed_vehicle_had_reached(corridor):
    from sim.stations import TimedMapSource

    src = TimedMapSource(_survey_of(corridor), route=corridor.route)
    station = _station(corridor, src)
    op, writer = _SeeingOperator(), _Writer()
    q = np.array([0.0, 0.0, 0.0, 1.0])
    # at t = 1 s the (delayed) vehicle is at x = 0 (arc 3.5 m): keyframes 0 and 1 are seen
    tel = Telemetry(10**9, np.zeros(3), q, np.zeros(3), 0.0, False)
    station.tick(10**9, 10**9, tel, writer=writer, operator=op)
    shown = op.frames[-1].points
    assert len(shown) > 100 and shown[:, 0].max() < 2.5
    assert station.davs.cloud.points[:, 0].max() < 2.5
    # at t = 2 s it has reached x = 3.6 (arc 7.1 m): the far end (x ≥ 2.5) now shows
    tel2 = Telemetry(2 * 10**9, np.array([3.6, 0.0, 0.0]), q, np.zeros(3), 0.0, False)
    station.tick(2 * 10**9, 2 * 10**9, tel2, writer=writer, operator=op)
    assert op.frames[-1].points[:, 0].max() > 5.0
    assert station.davs.cloud.points[:, 0].max() > 5.0
    # a Gaussian observed after t is not rendered at t: a view of the far end at t = 1.5 s
    far = src.gaussians_near(int(1.5e9), [4.0, 0.0, 0.0], 3.5)
    assert len(far) > 0 and far.means[:, 0].max().item() < 2.5
    assert src.gaussians_near(2 * 10**9, [4.0, 0.0, 0.0], 3.5).means[:, 0].max().item() > 5.0
    # the same frame through the stand-in (every Gaussian observed from the start) shows the far end
    mesh = _station(corridor)
    mesh.tick(10**9, 10**9, tel, writer=writer, operator=op)
    assert op.frames[-1].points[:, 0].max() > 3.0
