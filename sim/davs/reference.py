"""Slow, literal references for the DAVS cost kernels: one candidate at a time.

Each function follows the paper's wording (III-B) step by step for one
candidate, with numpy over the points only. They exist to check
:mod:`sim.davs.costs` (tests) and to time it against (``benchmarks/bench_davs.py``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["entropy_reward_loop", "occlusion_cost_loop"]


def occlusion_cost_loop(candidates, p_rov, points, *, cylinder_radius: float) -> np.ndarray:
    """J_occ per candidate, shape (C,): ray d, projection t, distance r, then the share."""
    candidates = np.asarray(candidates, float)
    p_rov = np.asarray(p_rov, float)
    points = np.asarray(points, float)
    out = np.zeros(len(candidates))
    if len(points) == 0:
        return out
    for i, c in enumerate(candidates):
        length = np.linalg.norm(p_rov - c)
        d = (p_rov - c) / length
        t = (points - c) @ d
        r = np.linalg.norm(points - c - t[:, None] * d, axis=1)
        occluding = (t >= 0.0) & (t <= length) & (r < cylinder_radius)
        out[i] = occluding.sum() / len(points)
    return out


def entropy_reward_loop(candidates, p_rov, points, *, half_angle_deg: float, n_bins: int,
                        depth_max: float) -> np.ndarray:
    """J_ent per candidate, shape (C,): cone by angle, ``np.histogram`` of depth, H/log B."""
    candidates = np.asarray(candidates, float)
    p_rov = np.asarray(p_rov, float)
    points = np.asarray(points, float)
    cos = math.cos(math.radians(half_angle_deg))
    out = np.zeros(len(candidates))
    for i, c in enumerate(candidates):
        d = (p_rov - c) / np.linalg.norm(p_rov - c)
        v = points - c
        depth = v @ d
        dist = np.linalg.norm(v, axis=1)
        in_cone = (depth > 0.0) & (depth >= cos * dist) & (depth <= depth_max)
        counts, _ = np.histogram(depth[in_cone], bins=n_bins, range=(0.0, depth_max))
        n = counts.sum()
        if n < 2:
            continue
        prob = counts[counts > 0] / n
        out[i] = -np.sum(prob * np.log(prob)) / math.log(n_bins)
    return out
