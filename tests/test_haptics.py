"""Tests of sim.haptics: the paper's intensity law (III-D) and the sector clearances."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from sim.haptics import HapticConfig, HapticDisplay, haptic_intensity, sector_layout
from sim.vehicle import VehicleState
from sim.world import FacilityConfig, build_facility, preset

HALF = np.array([0.457, 0.575, 0.254]) / 2


def _state(position, yaw: float) -> VehicleState:
    q = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    z = np.zeros(3)
    return VehicleState(0.0, np.asarray(position, float), q, z, z, np.zeros(6), False)


@pytest.mark.parametrize(
    ("d", "expected"),
    [(0.425, 0.25), (0.2, 0.64), (0.8, 0.0), (0.95, 0.0), (0.05, 1.0), (0.02, 1.0), (-0.1, 1.0)],
)
def test_law_hand_values(d, expected):
    cfg = HapticConfig(i_max=1.0, d_thresh=0.8, d_min=0.05, gamma=2.0)
    assert haptic_intensity(d, cfg) == pytest.approx(expected, abs=1e-12)


def test_law_literal_gate_silences_below_d_min():
    cfg = HapticConfig(d_thresh=0.8, d_min=0.05, gamma=3.0, i_max=0.5, below_min="silence")
    np.testing.assert_allclose(haptic_intensity([0.425, 0.05, 0.049, -0.2], cfg),
                               [0.5 * 0.125, 0.5, 0.0, 0.0], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.0, 0.5), st.floats(0.05, 2.0), st.floats(1.01, 5.0),
       st.lists(st.floats(-1.0, 3.0), min_size=2, max_size=20))
def test_law_bounded_and_monotone(d_min, span, gamma, ds):
    cfg = HapticConfig(d_min=d_min, d_thresh=d_min + span, gamma=gamma, i_max=0.7)
    d = np.sort(np.array(ds))
    i = haptic_intensity(d, cfg)
    assert np.all((i >= 0) & (i <= 0.7 + 1e-12))
    assert np.all(np.diff(i) <= 1e-12)  # closer never buzzes less
    assert np.all(i[d >= cfg.d_thresh] == 0)


def test_config_checks():
    with pytest.raises(ValidationError):
        HapticConfig(d_thresh=0.1, d_min=0.2)
    with pytest.raises(ValidationError):
        HapticConfig(gamma=1.0)


def test_layout_covers_the_hull():
    pts, normals, dirs, names = sector_layout(HALF, 8, 0.15)
    assert names == ("front_left", "left", "rear_left", "rear_right", "right", "front_right",
                     "top", "bottom")
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    for p, n, d in zip(pts, normals, dirs, strict=True):
        assert len(p) > 0 and p.shape == n.shape
        np.testing.assert_allclose(np.abs(p * n).sum(1), (np.abs(n) * HALF).sum(1))  # on its face
        assert np.all(p @ d > 0)  # on the sector's side
    # the 8 hull corners all appear
    every = np.concatenate(pts)
    for corner in np.array(np.meshgrid(*[[-h, h] for h in HALF])).reshape(3, -1).T:
        assert np.min(np.linalg.norm(every - corner, axis=1)) < 1e-12
    six = sector_layout(HALF, 6, 0.15)
    assert len(six[0]) == 6 and six[3] == ("front", "left", "rear", "right", "top", "bottom")
    with pytest.raises(ValueError):
        sector_layout(HALF, 5, 0.15)


def _corridor() -> FacilityConfig:
    return FacilityConfig(sections=[{"kind": "corridor", "length": 10.0, "width": 2.0,
                                     "height": 2.0, "clearance": 0.5}])


def test_wall_activates_the_facing_sector_only():
    fac = build_facility(_corridor(), 0)  # a bare corridor along +x, walls at y = ±1
    disp = HapticDisplay(fac)
    cfg = disp.config
    names = disp.sector_names
    left, right = names.index("left"), names.index("right")
    gap = 0.2
    p = fac.route.point_at([5.0])[0] + [0, 1.0 - HALF[1] - gap, 0]  # left face 0.2 m off the wall
    clearance, intensity = disp.query(_state(p, 0.0))
    assert clearance[left] == pytest.approx(gap, abs=1e-12)
    assert intensity[left] == pytest.approx(((cfg.d_thresh - gap) / (cfg.d_thresh - cfg.d_min)) ** 2)
    assert np.count_nonzero(intensity) == 1  # only the left flank
    # the right face sees the far wall (1.225 m), beyond the 1 m range, not the near one
    assert clearance[right] == disp.config.range_m
    # turned round, the right side faces the wall
    clearance2, intensity2 = disp.query(_state(p, math.pi))
    assert intensity2[right] == pytest.approx(intensity[left])
    assert np.count_nonzero(intensity2) == 1
    # a wall ahead buzzes both front sectors alike; the corridor ends 1.75 m past the target
    end = fac.route.target_center + [1.75 - HALF[0] - 0.3, 0, 0]
    c3, i3 = disp.query(_state(end, 0.0))
    fl, fr = names.index("front_left"), names.index("front_right")
    assert c3[fl] == pytest.approx(0.3, abs=1e-12) and c3[fr] == pytest.approx(0.3, abs=1e-12)
    assert i3[fl] == i3[fr] > 0 and np.count_nonzero(i3) == 2


def test_set_mode_is_the_papers_set_distance():
    fac = build_facility(_corridor(), 0)
    disp = HapticDisplay(fac, HapticConfig(clearance_mode="set", range_m=5.0))
    names = disp.sector_names
    gap = 0.2
    p = fac.route.point_at([5.0])[0] + [0, 1.0 - HALF[1] - gap, 0]
    clearance, intensity = disp.query(_state(p, 0.0))
    # every sector touching the left edges is 0.2 m from the wall; the right face sees
    # through the hull: gap + hull width
    for n in ("front_left", "left", "rear_left", "top", "bottom"):
        assert clearance[names.index(n)] == pytest.approx(gap, abs=1e-12)
    assert clearance[names.index("right")] == pytest.approx(gap + 2 * HALF[1], abs=1e-12)


def test_clearance_is_capped_at_range():
    fac = build_facility(_corridor(), 0)
    disp = HapticDisplay(fac, HapticConfig(range_m=0.6))
    clearance, intensity = disp.query(_state(fac.route.point_at([5.0])[0], 0.0))
    np.testing.assert_array_equal(clearance, 0.6)  # walls 0.71 m, floor and roof 0.87 m away
    assert np.all(intensity == 0)


def test_sector_clearance_against_dense_trimesh_reference():
    fac = build_facility(preset("small"), 3)
    disp = HapticDisplay(fac, HapticConfig(clearance_mode="set", range_m=50.0))
    fine_pts, _, _, _ = sector_layout(HALF, 8, 0.04)
    starts = np.cumsum([0] + [len(p) for p in fine_pts[:-1]])
    rng = np.random.default_rng(4)
    r_max = max(p.size[0] for p in fac.primitives if p.kind == "cylinder")
    tess = r_max * (1 - math.cos(math.pi / 32))
    for s in rng.uniform(1.0, fac.route.length - 1.0, 2):
        pos = fac.route.point_at([s])[0] + rng.normal(0, 0.1, 3)
        yaw = float(rng.uniform(-math.pi, math.pi))
        ours, _ = disp.query(_state(pos, yaw))
        r = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
        _, dist, _ = trimesh.proximity.closest_point(fac.mesh, pos + np.concatenate(fine_pts) @ r.T)
        ref = np.minimum.reduceat(dist, starts)
        # coarse sampling only overestimates; the polygonal mesh overestimates by ≤ tess
        np.testing.assert_array_less(ref - tess - 1e-9, ours)
        np.testing.assert_array_less(ours, ref + 0.15**2 / (8 * np.maximum(ref, 0.05)) + 0.01)


def test_pipe_overhead_left_buzzes_left_and_top():
    from sim.world import Facility, Route, cylinder

    # one pipe along x, up and to the left of a vehicle at the origin, 0.2 m off each face
    gap = 0.2
    pipe = cylinder([0.0, HALF[1] + gap + 0.05, HALF[2] + gap + 0.05], 0.05, 2.0, "x")
    route = Route(np.array([[-1.0, 0, 0], [1.0, 0, 0]]), np.zeros(3), 0.0, np.array([1.0, 0, 0]), 0.5)
    fac = Facility(_corridor(), 0, (pipe,), route, 0.0)
    names = ("front_left", "left", "rear_left", "rear_right", "right", "front_right", "top", "bottom")
    expected = gap * np.sqrt(2) + 0.05 * (np.sqrt(2) - 1)  # edge to pipe surface, along the diagonal
    out_c, out_i = HapticDisplay(fac).query(_state(np.zeros(3), 0.0))
    active = {n for n, i in zip(names, out_i, strict=True) if i > 0}
    assert active == {"left", "top"}
    assert out_c[1] == pytest.approx(expected, abs=1e-9) and out_c[6] == pytest.approx(expected, abs=1e-9)
    set_c, set_i = HapticDisplay(fac, HapticConfig(clearance_mode="set")).query(_state(np.zeros(3), 0.0))
    assert {n for n, i in zip(names, set_i, strict=True) if i > 0} == {"front_left", "left", "rear_left", "top"}
    np.testing.assert_allclose(set_c[[0, 1, 2, 6]], expected, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.0, 0.3), st.floats(0.05, 1.0), st.floats(0.1, 1.0),
       st.sampled_from(["saturate", "silence"]),
       st.lists(st.floats(-0.5, 2.0), min_size=1, max_size=12))
def test_query_fast_law_is_the_array_law_bit_for_bit(d_min, span, i_max, below, ds):
    # HapticDisplay.query evaluates the γ = 2 law on plain floats; it must give the
    # array law's values exactly (and at the hand values of test_law_hand_values)
    from sim.haptics import _intensity_list

    cfg = HapticConfig(d_min=d_min, d_thresh=d_min + span, gamma=2.0, i_max=i_max, below_min=below)
    d = np.array(ds + [d_min, d_min + span])
    np.testing.assert_array_equal(np.array(_intensity_list(d.tolist(), cfg)), haptic_intensity(d, cfg))
    hand = HapticConfig(i_max=1.0, d_thresh=0.8, d_min=0.05, gamma=2.0)
    assert _intensity_list([0.425, 0.2, 0.8, 0.02], hand) == pytest.approx([0.25, 0.64, 0.0, 1.0])
