"""Tests of sim.world: layout, route, distance and ray queries, exports.

References are independent of our closed forms: trimesh's closest_point,
signed_distance and ray_triangle on the triangulated solids, and MuJoCo's
own parser for the MJCF.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from nirsflow.errors import UserError
from sim.world import FacilityConfig, box, build_facility, cylinder, load_facility_config, preset
from sim.world.primitives import PrimitiveArrays, ray_hits, signed_distance

CYL_SECTIONS = 32  # the mesh's cylinder tessellation: error ≤ r·(1 − cos(π/32))


@pytest.fixture(scope="module")
def small():
    return build_facility(preset("small"), seed=3)


def _water_points(fac, n, rng, spread=0.35):
    s = rng.uniform(0, fac.route.length, n)
    pts = fac.route.point_at(s) + rng.normal(0, spread, (n, 3))
    return pts


def test_presets_route_lengths():
    default = build_facility(preset("default"), seed=0)
    small = build_facility(preset("small"), seed=0)
    # the route is the chain of section lengths
    assert default.route.length == pytest.approx(sum(s.length for s in preset("default").sections))
    assert 95 <= default.route.length <= 110
    assert 30 <= small.route.length <= 40
    labels = {p.label for p in default.primitives}
    assert {"wall", "pipe", "tank", "beam", "rack_post"} <= labels


def test_distance_matches_trimesh_closest_point(small):
    rng = np.random.default_rng(0)
    pts = _water_points(small, 300, rng)
    d = small.distance(pts)
    water = d > 0
    assert water.sum() > 200
    _, ref, _ = trimesh.proximity.closest_point(small.mesh, pts[water])
    r_max = max(p.size[0] for p in small.primitives if p.kind == "cylinder")
    tol = r_max * (1 - np.cos(np.pi / CYL_SECTIONS)) + 1e-9
    # the mesh's polygonal cylinders lie inside the true ones: ref ≥ d, by at most tol
    np.testing.assert_array_less(d[water] - 1e-9, ref)
    np.testing.assert_allclose(d[water], ref, atol=tol)


def test_distance_spread_queries_equal_clustered(small):
    rng = np.random.default_rng(1)
    pts = _water_points(small, 120, rng)
    together = small.distance(pts)
    alone = np.concatenate([small.distance(p[None]) for p in pts])
    np.testing.assert_allclose(together, alone, atol=1e-12)


def test_distance_inside_a_wall_is_negative(small):
    wall = next(p for p in small.primitives if p.label == "wall")
    d = small.distance(wall.center[None])
    assert d[0] < 0
    assert d[0] >= -wall.size.min() - 1e-12


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_primitive_sdf_against_trimesh(seed):
    rng = np.random.default_rng(seed)
    rot = Rotation.random(random_state=seed).as_matrix()
    half = rng.uniform(0.05, 1.0, 3)
    b = box(rng.normal(0, 1, 3), half, rotation=rot)
    tf = np.eye(4)
    tf[:3, :3], tf[:3, 3] = rot, b.center
    mesh = trimesh.creation.box(extents=2 * half, transform=tf)
    pts = b.center + rng.normal(0, 1.5, (20, 3))
    ours = signed_distance(pts, PrimitiveArrays.from_primitives((b,)), np.array([0]))[:, 0]
    ref = -trimesh.proximity.signed_distance(mesh, pts)  # trimesh: positive inside
    np.testing.assert_allclose(ours, ref, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["x", "y", "z"]))
def test_cylinder_sdf_against_trimesh(seed, axis):
    rng = np.random.default_rng(seed)
    r, hl = rng.uniform(0.05, 0.8), rng.uniform(0.1, 1.5)
    c = cylinder(rng.normal(0, 1, 3), r, hl, axis)
    tf = np.eye(4)
    tf[:3, :3], tf[:3, 3] = c.rotation, c.center
    mesh = trimesh.creation.cylinder(radius=r, height=2 * hl, sections=256, transform=tf)
    pts = c.center + rng.normal(0, 1.5, (20, 3))
    ours = signed_distance(pts, PrimitiveArrays.from_primitives((c,)), np.array([0]))[:, 0]
    ref = -trimesh.proximity.signed_distance(mesh, pts)
    np.testing.assert_allclose(ours, ref, atol=r * (1 - np.cos(np.pi / 256)) + 1e-9)


def test_raycast_matches_trimesh(small):
    rng = np.random.default_rng(2)
    origins = _water_points(small, 60, rng, spread=0.1)
    origins = origins[small.distance(origins) > 0.05]
    dirs = rng.normal(size=origins.shape)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ours = small.raycast(origins, dirs, max_dist=30.0)
    locs, ray_idx, _ = trimesh.ray.ray_triangle.RayMeshIntersector(small.mesh).intersects_location(
        origins, dirs, multiple_hits=True)
    ref = np.full(len(origins), np.inf)
    np.minimum.at(ref, ray_idx, np.linalg.norm(locs - origins[ray_idx], axis=1))
    ref[ref > 30.0] = np.inf
    assert np.isfinite(ours).all()  # the facility is closed
    r_max = max(p.size[0] for p in small.primitives if p.kind == "cylinder")
    # a grazing ray can meet a true cylinder and miss its polygon, so compare most rays tightly
    close = np.abs(ours - ref) < 1e-6 + 0.05 * r_max
    assert close.mean() > 0.95
    short = small.raycast(origins, dirs, max_dist=1e-3)
    assert np.isinf(short).all()


def test_ray_primitive_exact():
    # an axis-aligned box, a rotated box and a cylinder, hit distances by hand
    rot45 = Rotation.from_euler("z", 45, degrees=True).as_matrix()
    arr = PrimitiveArrays.from_primitives((
        box([5, 0, 0], [1, 1, 1]),
        box([0, 5, 0], [1, 1, 1], rotation=rot45),
        cylinder([0, 0, 5], 0.5, 2.0, "x"),
    ))
    o = np.zeros((4, 3))
    d = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1]], float)
    np.testing.assert_allclose(ray_hits(o, d, arr, 100.0), [4.0, 5 - np.sqrt(2), 4.5, np.inf])


def test_centerline_keeps_clearance(small):
    cfg = preset("small")
    s = np.linspace(0, small.route.length, 800)
    d = small.distance(small.route.point_at(s))
    min_margin = cfg.envelope.height / 2 + min(sec.clearance for sec in cfg.sections)
    assert d.min() >= min_margin - 1e-9


def test_narrow_passage_width(small):
    cfg = preset("small")
    # the narrow section (third) starts after 8 + 9 m of route
    s = 8.0 + 9.0 + 1.5
    p = small.route.point_at([s])[0]
    t = small.route.tangent_at([s])[0]
    left = np.cross([0, 0, 1], t)
    hits = small.raycast(np.array([p, p, p, p]), np.array([left, -left, [0, 0, 1], [0, 0, -1]]))
    np.testing.assert_allclose(hits[:2], cfg.envelope.width / 2 + 0.3, atol=1e-9)
    np.testing.assert_allclose(hits[2:], cfg.envelope.height / 2 + 0.3, atol=1e-9)


def test_route_queries(small):
    r = small.route
    np.testing.assert_allclose(r.point_at([0.0])[0], r.start_position)
    np.testing.assert_allclose(r.point_at([r.length])[0], r.target_center)
    assert r.in_target(r.target_center) and not r.in_target(r.start_position)
    s = np.array([3.0, 12.0, 30.0])
    p = r.point_at(s) + np.array([0, 0, 0.2])
    dist, arc = r.closest(p)
    np.testing.assert_allclose(dist, 0.2, atol=1e-9)
    np.testing.assert_allclose(arc, s, atol=1e-9)
    assert r.start_yaw == pytest.approx(0.0)


def test_same_seed_same_facility_other_seed_differs():
    cfg = preset("default")
    a, b, c = (build_facility(cfg, s).mjcf_geoms() for s in (5, 5, 6))
    assert a == b and a != c


def test_mjcf_loads_in_mujoco(small):
    model = mujoco.MjModel.from_xml_string(small.to_mjcf_xml())
    assert model.ngeom == len(small.primitives)
    assert set(model.geom_type.tolist()) <= {int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_CYLINDER)}
    # MuJoCo's own ray cast agrees with ours along the route
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    p = small.route.point_at([5.0])[0]
    geomid = np.zeros(1, np.int32)
    for v in ([1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]):
        theirs = mujoco.mj_ray(model, data, p, np.array(v), None, 1, -1, geomid)
        ours = small.raycast(p[None], np.array([v]))[0]
        assert ours == pytest.approx(theirs, abs=1e-9)


def test_export_glb(small, tmp_path):
    out = tmp_path / "facility.glb"
    small.export_glb(out)
    loaded = trimesh.load(out, force="mesh")
    np.testing.assert_allclose(loaded.bounds, small.mesh.bounds, atol=1e-5)


def test_config_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\ncolour = 3\n[[sections]]\nlength = 5.0\n')
    with pytest.raises(UserError, match="colour"):
        load_facility_config(bad)
    with pytest.raises(UserError, match="not found"):
        load_facility_config(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="too small"):
        FacilityConfig(sections=[{"width": 0.8}])
    with pytest.raises(UserError, match="preset"):
        preset("huge")


def test_overlapping_layout_is_a_user_error():
    spiral = FacilityConfig(sections=[{"length": 6.0, "turn": "left"}] * 4 + [{"length": 8.0}])
    with pytest.raises(UserError, match="overlap"):
        build_facility(spiral, 0)


def test_nearest_points_lie_on_the_surface(small):
    rng = np.random.default_rng(5)
    pts = _water_points(small, 100, rng)
    d, q = small.nearest(pts)
    water = d > 0
    np.testing.assert_allclose(np.linalg.norm(q - pts, axis=1)[water], d[water], atol=1e-12)
    np.testing.assert_allclose(small.distance(q[water]), 0.0, atol=1e-9)


def test_distance_facing_sees_only_what_is_in_front():
    # a bare corridor along +x: walls at y = ±1, floor z = 0, roof z = 2
    fac = build_facility(FacilityConfig(sections=[{"length": 10.0}]), 0)
    p = fac.route.point_at([5.0])[0] + [0.0, 0.6, 0.0]  # 0.4 m from the left wall
    pts = np.repeat(p[None], 4, axis=0)
    normals = np.array([[0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [1.0, 0, 0]])
    cos60 = 0.5
    d = fac.distance_facing(pts, normals, cos_half_angle=cos60, reach=3.0)
    np.testing.assert_allclose(d, [0.4, 1.6, 1.0, 3.0], atol=1e-12)
    # a cone wide enough to take in the left wall from the up-facing point
    d90 = fac.distance_facing(pts[2:3], normals[2:3], cos_half_angle=0.0, reach=3.0)
    assert d90[0] == pytest.approx(0.4)
    assert fac.distance(pts[:1])[0] == pytest.approx(0.4)


@pytest.mark.parametrize("seed", range(8))
def test_default_facility_any_seed_keeps_the_centerline_clear(seed):
    cfg = preset("default")
    fac = build_facility(cfg, seed)
    assert fac.route.length == pytest.approx(sum(s.length for s in cfg.sections))
    d = fac.distance(fac.route.point_at(np.linspace(0, fac.route.length, 1500)))
    assert d.min() >= cfg.envelope.height / 2 + min(s.clearance for s in cfg.sections) - 1e-9
    # the target zone and the water behind the start are free
    assert fac.distance(fac.route.target_center[None])[0] >= cfg.target_radius - 1e-9
