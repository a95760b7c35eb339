"""Behavioural measures against hand-computed geometry."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.testing import assert_allclose

from nirsflow.behaviour import (
    consensus_centerline,
    distance_to_polyline,
    resample_by_arc_length,
    trial_metrics,
)
from nirsflow.io.trial_log import (
    CommandStream,
    HapticsStream,
    StateStream,
    TrialLog,
    ViewpointStream,
    read_trial_log,
)
from sim.trial_log_writer import TrialLogWriter

LINE = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])


def _log(t, pos, *, coll=None, sync=(), centerline=LINE) -> TrialLog:
    t = np.asarray(t, float)
    n = len(t)
    z3, e = np.zeros((n, 3)), np.empty((0,))
    state = StateStream(t=t, position=np.asarray(pos, float), orientation=np.tile([0, 0, 0, 1.0], (n, 1)),
                        linear_velocity=z3, angular_velocity=z3,
                        in_collision=np.zeros(n, bool) if coll is None else np.asarray(coll),
                        min_clearance=np.ones(n))
    return TrialLog(
        path=Path("mem.mcap"), trial={}, route={"centerline": centerline, "target": None},
        state=state, command=CommandStream(e, np.empty((0, 4)), np.empty((0, 4))),
        haptics=HapticsStream(e, np.empty((0, 0)), np.empty((0, 0))),
        viewpoint=ViewpointStream(e, np.empty((0, 3)), np.empty((0, 4)), e),
        sync=pd.DataFrame({"t": [s[0] for s in sync], "event": [s[1] for s in sync],
                           "detail": [""] * len(sync)}),
        truncated=False)


def _straight(offset=0.3, rate=10):
    """1 m/s along x for 10 s, ``offset`` m to the side of the centerline."""
    t = np.arange(0, 10 * rate + 1) / rate
    pos = np.column_stack([t, np.full_like(t, offset), np.zeros_like(t)])
    return t, pos


def test_straight_line_with_known_offset():
    t, pos = _straight()
    m = trial_metrics(_log(t, pos, sync=[(0.0, "trial_start"), (10.0, "target_reached")]))
    assert m["complete"]
    assert_allclose(m["completion_time_s"], 10.0)
    assert_allclose(m["path_length_m"], 10.0)
    assert_allclose(m["average_speed_m_s"], 1.0)
    assert_allclose(m["rmse_m"], 0.3)
    assert m["collision_fraction"] == 0.0


def test_known_collision_intervals_are_time_weighted():
    t, pos = _straight()
    coll = ((t >= 2.0) & (t < 3.0 - 1e-9)) | ((t >= 5.0) & (t < 5.5 - 1e-9))
    m = trial_metrics(_log(t, pos, coll=coll, sync=[(0, "trial_start"), (10, "target_reached")]))
    assert_allclose(m["collision_fraction"], 1.5 / 10)  # [2, 3) and [5, 5.5) of 10 s
    assert_allclose(m["collision_rate_pct"], 15.0)
    # uneven sampling: a collision sample held for 2 s out of 4 s
    t2 = np.array([0.0, 1.0, 3.0, 4.0])
    p2 = np.column_stack([t2, np.zeros(4), np.zeros(4)])
    m2 = trial_metrics(_log(t2, p2, coll=[False, True, False, False],
                            sync=[(0, "trial_start"), (4, "target_reached")]))
    assert_allclose(m2["collision_fraction"], 0.5)


def test_samples_outside_the_traversal_are_ignored():
    t, pos = _straight()
    before_t = np.array([-2.0, -1.0])
    before_p = np.array([[0.0, 5.0, 0.0], [0.0, 5.0, 0.0]])
    log = _log(np.concatenate([before_t, t]), np.vstack([before_p, pos]),
               coll=np.r_[True, True, np.zeros(len(t), bool)],
               sync=[(0.0, "trial_start"), (10.0, "target_reached")])
    m = trial_metrics(log)
    assert_allclose(m["rmse_m"], 0.3)
    assert_allclose(m["path_length_m"], 10.0)
    assert m["collision_fraction"] == 0.0


def test_incomplete_trial_is_flagged(caplog):
    t, pos = _straight()
    with caplog.at_level(logging.WARNING):
        m = trial_metrics(_log(t, pos, sync=[(0.0, "trial_start"), (8.0, "timeout")]))
    assert not m["complete"]
    assert np.isnan(m["completion_time_s"]) and np.isnan(m["average_speed_m_s"])
    assert_allclose(m["path_length_m"], 8.0)  # up to the timeout
    assert_allclose(m["traversal_time_s"], 8.0)
    assert "incomplete" in caplog.text


def test_rmse_from_a_given_centerline():
    t, pos = _straight(offset=0.0)
    shifted = LINE + [0.0, 0.4, 0.0]
    m = trial_metrics(_log(t, pos, sync=[(0, "trial_start"), (10, "target_reached")]),
                      centerline=shifted)
    assert_allclose(m["rmse_m"], 0.4)


def test_distance_to_polyline_hand_computed():
    poly = [[0, 0, 0], [1, 0, 0], [1, 1, 0]]
    pts = [[2, 0.5, 0], [-1, 0, 0], [0.5, 0.5, 0], [1.5, -1, 0], [1, 2, 2], [0.5, 0, 0]]
    expected = [1.0, 1.0, 0.5, np.hypot(0.5, 1.0), np.sqrt(1 + 4), 0.0]
    assert_allclose(distance_to_polyline(pts, poly), expected)
    assert_allclose(distance_to_polyline([[3, 4, 0]], [[0, 0, 0]]), [5.0])  # one vertex
    assert_allclose(distance_to_polyline([[0, 1, 0]], [[0, 0, 0], [0, 0, 0], [2, 0, 0]]), [1.0])


@settings(max_examples=40, deadline=None)
@given(arrays(float, (6, 3), elements=st.floats(-5, 5)),
       arrays(float, (4, 3), elements=st.floats(-5, 5)))
def test_distance_matches_dense_sampling(pts, poly):
    """Exact projection against a brute-force minimum over densely sampled segments."""
    u = np.linspace(0, 1, 2001)[:, None]
    dense = np.vstack([a + u * (b - a) for a, b in zip(poly[:-1], poly[1:])])
    brute = np.linalg.norm(pts[:, None] - dense[None], axis=2).min(axis=1)
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1).max()
    d = distance_to_polyline(pts, poly)
    assert np.all(d <= brute + 1e-7)
    assert np.all(brute - d <= seg / 2000 + 1e-9)


def test_distance_matches_the_direct_formula_far_from_the_origin():
    """A realistic route (300 vertices, 1 km from the origin) against the textbook projection
    onto each segment in turn: the matrix expansion must not lose centimetres to rounding."""
    rng = np.random.default_rng(1)
    s = np.linspace(0, 6, 300)
    poly = np.column_stack([5 * s, np.sin(s), 0.1 * s]) + 1000.0
    pts = poly[rng.integers(0, 300, 2000)] + rng.normal(0, 0.05, (2000, 3))
    ref = np.full(len(pts), np.inf)
    for a, b in zip(poly[:-1], poly[1:]):
        u = np.clip((pts - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        ref = np.minimum(ref, np.linalg.norm(pts - a - u[:, None] * (b - a), axis=1))
    assert_allclose(distance_to_polyline(pts, poly), ref, rtol=1e-9, atol=1e-12)


def test_resample_by_arc_length():
    path = [[0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 1, 0]]  # with a stationary repeat
    assert_allclose(resample_by_arc_length(path, 3), [[0, 0, 0], [1, 0, 0], [1, 1, 0]])
    assert_allclose(resample_by_arc_length(path, 5)[1], [0.5, 0, 0])
    with pytest.raises(ValueError, match="zero length"):
        resample_by_arc_length([[1, 1, 1], [1, 1, 1]], 4)


def test_consensus_centerline_is_the_median_path():
    paths = []
    for y, n in [(-1.0, 50), (0.0, 77), (2.0, 130)]:  # different sampling of each trial
        x = np.linspace(0, 10, n) ** 2 / 10  # uneven speed along the path
        paths.append(np.column_stack([x, np.full(n, y), np.zeros(n)]))
    c = consensus_centerline(paths, n_points=11)
    assert_allclose(c, np.column_stack([np.arange(11.0), np.zeros(11), np.zeros(11)]),
                    atol=1e-12)
    # from logs: the traversal of each, and RMSE from it as an option
    logs = [_log(np.linspace(0, 10, len(p)), p,
                 sync=[(0, "trial_start"), (10, "target_reached")]) for p in paths]
    c2 = consensus_centerline(logs, n_points=11)
    assert_allclose(c2, c, atol=1e-12)
    assert_allclose(trial_metrics(logs[2], centerline=c2)["rmse_m"], 2.0)


def test_metrics_from_a_written_log(tmp_path):
    t, pos = _straight(offset=-0.2, rate=90)
    route = {"centerline": LINE.tolist(), "target": {"center": [10, 0, 0], "radius": 0.5}}
    path = tmp_path / "run.mcap"
    with TrialLogWriter(path, trial={}, route=route) as w:
        w.sync(1_000_000_000, "trial_start")
        for ti, p in zip(t, pos):
            w.state(int(round((ti + 1) * 1e9)), position=p, orientation=[0, 0, 0, 1],
                    linear_velocity=[1, 0, 0], angular_velocity=[0, 0, 0],
                    in_collision=4 <= ti < 5, min_clearance=0.5)
        w.sync(11_000_000_000, "target_reached")
    m = trial_metrics(read_trial_log(path))
    assert_allclose([m["completion_time_s"], m["average_speed_m_s"], m["rmse_m"]],
                    [10.0, 1.0, 0.2], rtol=1e-9)
    assert_allclose(m["collision_rate_pct"], 10.0, atol=1e-6)
