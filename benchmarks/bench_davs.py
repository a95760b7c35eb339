"""DAVS step (paper III-B): compiled and vectorised cost kernels vs the literal per-candidate loops.

No library computes the DAVS cost, so the reference is ours and runs in the
same process: ``sim.davs.reference`` evaluates J_occ and J_ent one candidate
at a time, numpy over the points (the "straightforward" implementation).

The cloud: 20k points sampled (seeded) on the surfaces around the ROV, a
floor, a wall and two pipes, all within the 3.4 m local radius, so every
point enters both terms. BLAS is pinned to one thread (``threadpoolctl``) to
measure one core. Printed per layout: best wall time and best CPU time of
``--repeat`` runs of ``DavsOptimizer.step`` and of the two loops, their ratio,
and the largest difference between the two J; and J through the NumPy
(BLAS) path alone (``sim.davs.kernels`` off), whose bits the compiled
kernels reproduce (``tests/test_davs_kernels.py``). On a shared machine the CPU
time (``time.process_time``) is the steadier figure; the 10 Hz frame budget
is 100 ms.

Usage: ``python benchmarks/bench_davs.py [--repeat 7] [--points 20000]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from sim.davs import (
    DavsConfig,
    DavsOptimizer,
    candidate_costs,
    distance_cost,
    kernels,
    smoothness_cost,
)
from sim.davs.reference import entropy_reward_loop, occlusion_cost_loop


def _cloud(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points on a floor, a wall and two pipes around an ROV at the origin, m."""
    k = n // 4
    floor = np.column_stack([rng.uniform(-2.4, 2.4, (k, 2)), np.full(k, -1.2)])
    wall = np.column_stack([rng.uniform(-2.4, 2.4, k), np.full(k, 1.5), rng.uniform(-1.2, 2.0, k)])
    a = rng.uniform(0, 2 * np.pi, k)
    vertical = np.column_stack([1.0 + 0.2 * np.cos(a), -0.6 + 0.2 * np.sin(a),
                                rng.uniform(-1.2, 2.0, k)])
    m = n - 3 * k
    b = rng.uniform(0, 2 * np.pi, m)
    horizontal = np.column_stack([rng.uniform(-2.4, 2.4, m), 0.15 * np.cos(b),
                                  0.8 + 0.15 * np.sin(b)])
    return np.vstack([floor, wall, vertical, horizontal])


def _loop_costs(candidates, p_rov, points, previous, cfg: DavsConfig) -> np.ndarray:
    occ = occlusion_cost_loop(candidates, p_rov, points, cylinder_radius=cfg.cylinder_radius)
    ent = entropy_reward_loop(candidates, p_rov, points, half_angle_deg=cfg.cone_half_angle_deg,
                              n_bins=cfg.depth_bins, depth_max=cfg.depth_max)
    smooth = smoothness_cost(candidates, previous, radius=cfg.radius)
    dist = distance_cost(candidates, p_rov, radius=cfg.radius)
    return cfg.alpha * occ - cfg.beta * ent + cfg.gamma * smooth + cfg.delta * dist


def _best(fn, repeat: int) -> tuple[float, float, object]:
    wall, cpu = [], []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--points", type=int, default=20000)
    args = parser.parse_args()
    rng = np.random.default_rng(np.random.SeedSequence(2026))
    points = _cloud(args.points, rng)
    p_rov = np.zeros(3)
    previous = np.array([1.2, -1.0, 0.6])
    layouts = {
        # the loop reference counts J_occ as the paper's share of all points
        "default: 64 directions x 3 radii": DavsConfig(occlusion_normalisation="share"),
        "200 directions x 1 radius": DavsConfig(n_directions=200, radius_factors=(1.0,),
                                                occlusion_normalisation="share"),
    }
    with threadpool_limits(limits=1):
        for name, cfg in layouts.items():
            davs = DavsOptimizer(cfg)
            candidates = p_rov + davs.offsets

            def step(davs=davs):
                davs.reset(previous)
                return davs.step(p_rov, points)

            w_step, c_step, _ = _best(step, args.repeat)
            w_fast, c_fast, fast = _best(
                lambda cfg=cfg, c=candidates: candidate_costs(c, p_rov, points, previous, cfg).total,
                args.repeat)
            compiled, kernels.AVAILABLE = kernels.AVAILABLE, False
            try:
                _, c_numpy, numpy_total = _best(
                    lambda cfg=cfg, c=candidates: candidate_costs(c, p_rov, points, previous, cfg).total,
                    args.repeat)
            finally:
                kernels.AVAILABLE = compiled
            same = "same bits" if numpy_total.tobytes() == fast.tobytes() else "DIFFERENT bits"
            w_loop, c_loop, loop = _best(
                lambda cfg=cfg, c=candidates: _loop_costs(c, p_rov, points, previous, cfg),
                max(1, args.repeat // 3))
            print(
                f"{name}, {len(candidates)} candidates x {len(points)} points: "
                f"step {w_step * 1e3:.1f} ms wall / {c_step * 1e3:.1f} ms CPU | "
                f"J {c_fast * 1e3:.1f} ms CPU (NumPy path {c_numpy * 1e3:.1f} ms, "
                f"{c_numpy / c_fast:.1f}x, {same}) | loop J {w_loop * 1e3:.0f} ms wall / "
                f"{c_loop * 1e3:.0f} ms CPU ({c_loop / c_fast:.0f}x CPU, {w_loop / w_fast:.0f}x wall)"
                f" | max |dJ| {np.abs(fast - loop).max():.1e}"
            )


if __name__ == "__main__":
    main()
