"""3DGS CPU renderer: tile renderer vs the per-Gaussian reference renderer.

No library rasterises 3D Gaussians on a CPU (gsplat and diff-gaussian-
rasterization are CUDA only), so the reference is our own slow, obviously
correct renderer (``sim.splat.render_reference``: one Gaussian at a time,
every pixel at once), run in the same process on the same scene.

Scene: N Gaussians with random means in a 6 × 4 × 6 m box 2–8 m in front of
a 320 × 240, 70° camera; log-uniform scales 2–10 cm, random orientations,
opacities and degree-3 SH. Prints the best of ``--repeat`` wall times of
the tile renderer (forward, and forward + backward), the reference's time
and the ratio, in wall time and in process CPU time (all threads; the better
figure on a shared machine).

The reference costs the same for every Gaussian (each is tested against all
W·H pixels), so by default it renders the first ``--reference-subset``
Gaussians and its time is scaled by N / subset (printed with "~"); the
largest difference between the two renderers is measured on that subset.
``--full-reference`` renders all N (minutes at 5k on a shared CPU).

Usage: ``python benchmarks/bench_splat.py [--sizes 5000 20000] [--repeat 3] [--threads 2]``
"""

from __future__ import annotations

import argparse
import time

import torch

from sim.splat import Camera, GaussianMap, render, render_reference


def scene(n: int, *, seed: int = 0) -> GaussianMap:
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.tensor([-3.0, -2.0, 2.0]), torch.tensor([3.0, 2.0, 8.0])
    return GaussianMap(
        means=lo + (hi - lo) * torch.rand(n, 3, generator=g),
        quats=torch.randn(n, 4, generator=g),
        log_scales=torch.log(torch.tensor(0.02))
        + torch.log(torch.tensor(5.0)) * torch.rand(n, 3, generator=g),
        opacity_logits=torch.randn(n, generator=g),
        sh=0.3 * torch.randn(n, 16, 3, generator=g),
    )


def best_of(fn, repeat: int) -> tuple[float, float]:
    """Best wall time and best process CPU time (all threads) of ``repeat`` calls, s."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5000, 20000])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--reference-subset", type=int, default=500)
    parser.add_argument("--full-reference", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cam = Camera.look_at(
        (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), up=(0.0, -1.0, 0.0),
        width=args.width, height=args.height, hfov_deg=70.0,
    )  # fmt: skip
    print(f"{args.width}x{args.height}, {args.threads} threads, torch {torch.__version__}")
    for n in args.sizes:
        gmap = scene(n)
        m = n if args.full_reference else min(n, args.reference_subset)
        sub = gmap.select(torch.arange(n) < m)
        with torch.no_grad():
            render(gmap, cam)  # warm-up
            t_fast, c_fast = best_of(lambda gm=gmap: render(gm, cam), args.repeat)
            t0, c0 = time.perf_counter(), time.process_time()
            ref_rgb, _, _ = render_reference(sub, cam)
            t_ref = (time.perf_counter() - t0) * n / m
            c_ref = (time.process_time() - c0) * n / m
            diff = float((render(sub, cam).rgb - ref_rgb).abs().max())
        train = gmap.detached(requires_grad=True)

        def fwd_bwd(gm=train) -> None:
            render(gm, cam).rgb.sum().backward()

        t_grad, c_grad = best_of(fwd_bwd, args.repeat)
        est = "" if m == n else "~"
        print(
            f"N={n:6d}  wall: tile {t_fast * 1e3:7.1f} ms (fwd+bwd {t_grad * 1e3:7.1f})  "
            f"reference {est}{t_ref * 1e3:9.1f} ms  ratio {t_ref / t_fast:6.1f}x\n"
            f"          cpu:  tile {c_fast * 1e3:7.1f} ms (fwd+bwd {c_grad * 1e3:7.1f})  "
            f"reference {est}{c_ref * 1e3:9.1f} ms  ratio {c_ref / c_fast:6.1f}x  "
            f"max|Δrgb| {diff:.1e} (on {m} Gaussians)"
        )


if __name__ == "__main__":
    main()
