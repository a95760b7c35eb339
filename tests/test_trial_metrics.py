"""Tests for sim.trial_metrics: counts and rates against hand-computed records."""

from __future__ import annotations

import numpy as np
import pytest

from sim.operator import Centerline
from sim.trial_metrics import count_corrections, count_episodes, count_near_misses, summarise


def test_count_episodes():
    assert count_episodes(np.array([0, 1, 1, 0, 1, 0, 0, 1], bool)) == 3
    assert count_episodes(np.array([1, 1, 0], bool)) == 1
    assert count_episodes(np.zeros(0, bool)) == 0
    assert count_episodes(np.array([1, 0, 1, 0, 0, 0, 1], bool), merge_gap=2) == 2


def test_near_misses_exclude_episodes_with_contact():
    clear = np.array([0.5, 0.05, 0.04, 0.5, 0.08, 0.0, 0.0, 0.06, 0.5, 0.09])
    contact = np.array([0, 0, 0, 0, 0, 1, 1, 0, 0, 0], bool)
    # episodes: [1,2] near miss; [4..7] has contact; [9] near miss
    assert count_near_misses(clear, contact, near_m=0.1) == 2


def test_corrections_with_hysteresis():
    sway = np.array([0.0, 0.2, 0.05, -0.05, -0.2, -0.3, 0.08, 0.15, 0.0])
    yaw = np.zeros_like(sway)
    # +0.2 → −0.2 (1), −0.3 → +0.15 (2); small wiggles inside ±0.1 do not count
    assert count_corrections(np.c_[sway, yaw]) == 2


def test_summarise_rates_and_rmse():
    line = Centerline([[0, 0, 0], [10, 0, 0]])
    n = 100
    pos = np.c_[np.linspace(0, 9, n), np.full(n, 0.3), np.full(n, 0.4)]  # 0.5 m off the line
    contact = np.zeros(n, bool)
    contact[10:15] = True
    clear = np.full(n, 0.6)
    clear[10:15] = 0.0
    s = summarise(
        positions=pos, in_collision=contact, min_clearance=clear,
        issued=np.zeros((30, 4)), centerline=line, complete=True, timed_out=False,
        completion_time_s=12.5, duration_s=12.5, near_miss_m=0.1,
    )
    assert s.collision_rate_pct == pytest.approx(5.0)
    assert s.rmse_m == pytest.approx(0.5)
    assert s.n_collisions == 1 and s.n_near_misses == 0
    assert s.mean_clearance_m == pytest.approx((95 * 0.6) / 100)
    assert "time 12.5 s" in s.one_line()
