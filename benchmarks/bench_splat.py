"""3DGS CPU renderer: the fused ``"cpu"`` backend against the torch reference, same process.

Both backends of ``sim.splat.render`` run on the same scene in the same process:
``backend="torch"`` (the readable reference, plain torch + autograd) and
``backend="cpu"`` (fused numba kernels, hand-written backward). Every line
prints the best-of-``--repeat`` wall time of each, the ratio, and the process
CPU time (all threads; on a shared machine wall time includes waiting for cores).
Idle OpenMP threads are told to sleep (``OMP_WAIT_POLICY=PASSIVE`` unless set),
so the CPU time is the work done, not threads spinning at a barrier.

Scene (``--scene``): ``cloud`` (default; the scene of the issue's figures), N
Gaussians with random means in a 6 × 4 × 6 m box 2–8 m in front of a 70° camera,
log-uniform scales 2–10 cm, random orientations, opacities sigmoid(N(0, 1)) and
degree-3 SH — a semi-transparent volume in which a pixel blends ~300 Gaussians
and never reaches the T < 1e-4 stop (a worst case); ``room``, flat opaque-ish
discs on the inside of a room (see :func:`room`), closer to a mapped surface.

Parts (``--parts``):

- ``forward``: one render, no grad, for every N in ``--sizes`` at every
  ``--resolutions``;
- ``backward``: forward + backward of ``rgb.sum() + depth.sum() + alpha.sum()``
  with all five parameter tensors requiring grad, same grid;
- ``tracking``: one MonoGS tracking iteration at ``--tracking-size``
  (``sim.splat.tracking.PoseRefiner.step``, the loop of ``track_frame``: render at
  the current pose, the fused photometric loss, backward to the pose only, Adam
  step on the twist, fold), 320 × 240;
- ``mapping``: one mapping iteration at ``--mapping-size`` (render,
  0.95·L1(rgb) + 0.05·L1(depth), backward to all parameters, Adam step), 320 × 240;
- ``stages``: process CPU time of each kernel of the ``"cpu"`` backend (one forward
  and one backward at ``--stage-size``, 320 × 240, best of ``--repeat``), to see
  where the time goes;
- ``memory``: peak resident memory above the loaded scene of one forward
  and one forward + backward render of ``--memory-size`` Gaussians at 640 × 480,
  each backend in a fresh subprocess (Linux ``VmHWM`` after ``clear_refs``); the
  reference's forward + backward only with ``--memory-reference-backward``.

The cost's growth: ``log(time)`` against ``log(N)`` and ``log(pixels)``,
least-squares slopes printed at the end of the forward part.

``--goals``: only the three figures issue 11 sets goals for — one tracking iteration at
20k Gaussians (≤ 25 ms), the forward at 50k (≥ 20 frames/s, ≤ 50 ms) and one mapping
iteration at 50k (≤ 150 ms), all at 320 × 240 — each against the torch reference, then one
line per goal with its verdict on the wall time (about a minute on an idle 2-core machine).

Usage: ``python benchmarks/bench_splat.py [--parts forward tracking] [--sizes 5000 50000]
[--resolutions 320x240] [--repeat 3] [--threads 2] [--reference-repeat 1]``, or
``python benchmarks/bench_splat.py --goals [--repeat 7]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable

# Idle OpenMP threads sleep instead of spinning (read when libgomp loads, so before
# torch / numba): spinning threads count as CPU time and, on a shared machine, take
# cores from the thread doing the work. An explicit OMP_WAIT_POLICY is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from sim.splat import Camera, GaussianMap, render, se3_exp  # noqa: E402
from sim.splat._cpu_kernels import set_threads  # noqa: E402
from sim.splat.tracking import PoseRefiner  # noqa: E402

PARTS = ("forward", "backward", "tracking", "mapping", "memory", "stages")
# issue 11's goals on a 2-core machine, wall time per call, s
GOALS = {"tracking": 0.025, "forward": 0.050, "mapping": 0.150}


def room(n: int, *, seed: int = 0) -> GaussianMap:
    """N flat Gaussians on the walls, floor and ceiling of an 8 × 6 × 10 m room, camera inside.

    Like a mapped surface scene: discs 2–10 cm across (a tenth of that along the
    surface normal), opacity logits N(2, 1) (α ≈ 0.88 typical), so pixels saturate
    after a few layers.
    """
    g = torch.Generator().manual_seed(seed)
    half = torch.tensor([4.0, 3.0, 5.0])
    centre = torch.tensor([0.0, 0.0, 3.0])  # camera at the origin, 2 m from the back wall
    face = torch.randint(0, 6, (n,), generator=g)
    axis, side = face // 2, (face % 2).float() * 2 - 1
    means = (torch.rand(n, 3, generator=g) * 2 - 1) * half
    means[torch.arange(n), axis] = side * half[axis]
    log_s = torch.log(torch.tensor(0.01)) + torch.log(torch.tensor(5.0)) * torch.rand(
        n, 3, generator=g
    )
    log_s[torch.arange(n), axis] -= torch.log(torch.tensor(10.0))
    return GaussianMap(
        means=means + centre,
        quats=torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(n, 4).clone(),
        log_scales=log_s,
        opacity_logits=2.0 + torch.randn(n, generator=g),
        sh=0.3 * torch.randn(n, 16, 3, generator=g),
    )


def scene(n: int, *, seed: int = 0, kind: str = "cloud") -> GaussianMap:
    """The benchmark scene: ``"cloud"`` (the default, below) or ``"room"`` (:func:`room`)."""
    if kind == "room":
        return room(n, seed=seed)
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


def camera(width: int, height: int) -> Camera:
    return Camera.look_at(
        (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), up=(0.0, -1.0, 0.0),
        width=width, height=height, hfov_deg=70.0,
    )  # fmt: skip


def best_of(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Best wall time and best process CPU time (all threads) of ``repeat`` calls, s."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def compare(label: str, make: Callable[[str], Callable[[], object]], args) -> dict:
    """Time ``make(backend)()`` for both backends (one warm-up call each) and print a line."""
    out = {}
    for backend, repeat in (("cpu", args.repeat), ("torch", args.reference_repeat)):
        fn = make(backend)
        fn()  # warm-up (numba JIT / cache load, allocator)
        out[backend] = best_of(fn, repeat)
    (tw, tc), (rw, rc) = out["cpu"], out["torch"]
    print(
        f"{label:34s} cpu {tw * 1e3:8.1f} ms ({1 / tw:6.1f}/s, CPU {tc * 1e3:8.1f})  "
        f"torch {rw * 1e3:9.1f} ms (CPU {rc * 1e3:9.1f})  ratio {rw / tw:6.1f}x wall, "
        f"{rc / tc:6.1f}x CPU",
        flush=True,
    )
    return {"cpu_wall": tw, "cpu_cpu": tc, "torch_wall": rw, "torch_cpu": rc}


def part_forward(args, *, backward: bool) -> list:
    rows = []
    for res in args.resolutions:
        w, h = map(int, res.split("x"))
        cam = camera(w, h)
        for n in args.sizes:
            gmap = scene(n, kind=args.scene)
            if backward:
                train = gmap.detached(requires_grad=True)

                def make(backend, gm=train, cam=cam):
                    def step():
                        out = render(gm, cam, backend=backend)
                        (out.rgb.sum() + out.depth.sum() + out.alpha.sum()).backward()

                    return step

                label = f"fwd+bwd N={n:6d} {w}x{h}"
            else:

                def make(backend, gm=gmap, cam=cam):
                    def step():
                        with torch.no_grad():
                            render(gm, cam, backend=backend)

                    return step

                label = f"forward N={n:6d} {w}x{h}"
            rows.append((n, w * h, compare(label, make, args)))
    n_, p_ = (np.log([r[i] for r in rows]) for i in (0, 1))
    if len(set(n_)) > 1 and len(set(p_)) > 1:
        for key in ("cpu_cpu", "torch_cpu"):
            t_ = np.log([r[2][key] for r in rows])
            design = np.column_stack([np.ones_like(n_), n_, p_])
            coef = np.linalg.lstsq(design, t_, rcond=None)[0]
            print(f"  {key}: CPU time ∝ N^{coef[1]:.2f} · pixels^{coef[2]:.2f} (least squares)")
    return rows


def part_tracking(args) -> dict:
    n = args.tracking_size
    cam = camera(320, 240)
    gmap = scene(n, kind=args.scene).detached()
    true_pose = cam.world_to_camera
    with torch.no_grad():
        image = render(gmap, cam).rgb
    start = (
        se3_exp(torch.tensor([0.02, -0.01, 0.03]), torch.tensor([0.01, 0.02, -0.01])) @ true_pose
    )

    def make(backend):
        # one iteration of track_frame's loop (MonoGS's rates 1e-3 m, 3e-3 rad; no depth prior)
        return PoseRefiner(gmap, image, cam.with_pose(start), backend=backend).step

    return compare(f"tracking iteration N={n} 320x240", make, args)


def part_mapping(args) -> dict:
    n = args.mapping_size
    cam = camera(320, 240)
    with torch.no_grad():
        target = render(scene(n, seed=1, kind=args.scene), cam)

    def make(backend):
        work = scene(n, kind=args.scene).detached(requires_grad=True)
        opt = torch.optim.Adam(list(work.parameters().values()), lr=1e-3)

        def step():
            opt.zero_grad()
            out = render(work, cam, backend=backend)
            loss = (
                0.95 * (out.rgb - target.rgb).abs().mean()
                + 0.05 * (out.depth - target.depth).abs().mean()
            )
            loss.backward()
            opt.step()

        return step

    return compare(f"mapping iteration N={n} 320x240", make, args)


def part_goals(args) -> None:
    """Issue 11's three goal figures, each against the reference, and a verdict per goal."""
    args.sizes, args.resolutions = [50000], ["320x240"]
    args.tracking_size, args.mapping_size = 20000, 50000
    results = {
        "tracking": part_tracking(args),
        "forward": part_forward(args, backward=False)[0][2],
        "mapping": part_mapping(args),
    }
    what = {"tracking": "tracking iteration, 20k", "forward": "forward, 50k",
            "mapping": "mapping iteration, 50k"}  # fmt: skip
    with open("/proc/loadavg") as f:
        load = " ".join(f.read().split()[:3])
    for key, res in results.items():
        verdict = "met" if res["cpu_wall"] <= GOALS[key] else "NOT met"
        print(f"goal {what[key]:26s} ≤ {GOALS[key] * 1e3:5.0f} ms: wall {res['cpu_wall'] * 1e3:6.1f} ms, "
              f"CPU {res['cpu_cpu'] * 1e3:6.1f} ms (best of {args.repeat}) -> {verdict}")  # fmt: skip
    print(f"load average at the end {load}")


_MEMORY_CHILD = """
import json, sys, torch
sys.path.insert(0, {root!r})
from benchmarks.bench_splat import scene, camera
from sim.splat import render
from sim.splat._cpu_kernels import set_threads
torch.set_num_threads({threads}); set_threads({threads})
def hwm():
    for line in open('/proc/self/status'):
        if line.startswith(('VmHWM', 'VmRSS')):
            yield line.split()[0][:-1], int(line.split()[1]) / 1024
gm = scene({n}).detached(requires_grad={grad})
cam = camera(640, 480)
with torch.no_grad():
    render(scene(100), cam, backend={backend!r})  # JIT / cache load outside the measurement
base = dict(hwm())['VmRSS']
open('/proc/self/clear_refs', 'w').write('5')
out = render(gm, cam, backend={backend!r})
if {grad}:
    (out.rgb.sum() + out.depth.sum() + out.alpha.sum()).backward()
print(json.dumps({{'peak_mib': dict(hwm())['VmHWM'] - base}}))
"""


def part_memory(args) -> None:
    import pathlib

    root = str(pathlib.Path(__file__).resolve().parents[1])
    n = args.memory_size
    for grad in (False, True):
        line = []
        for backend in ("cpu", "torch") if not grad or args.memory_reference_backward else ("cpu",):
            code = _MEMORY_CHILD.format(root=root, threads=args.threads, n=n, grad=grad,
                                        backend=backend)  # fmt: skip
            res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            if res.returncode != 0:
                line.append(f"{backend} failed: {res.stderr.strip().splitlines()[-1]}")
                continue
            peak = json.loads(res.stdout.strip().splitlines()[-1])["peak_mib"]
            line.append(f"{backend} {peak:8.1f} MiB")
        what = "fwd+bwd" if grad else "forward"
        print(f"peak memory above the scene, {what} N={n} 640x480: " + ", ".join(line), flush=True)


def part_stages(args) -> None:
    import math

    from sim.splat import _cpu_kernels as K
    from sim.splat._cpu import _f64

    n = args.stage_size
    cam = camera(320, 240)
    gm = scene(n, kind=args.scene)
    w, h = cam.width, cam.height
    m, q, s, o, sh = (_f64(t) for t in gm.parameters().values())
    view, campos, bg = _f64(cam.world_to_camera), _f64(cam.centre), np.zeros(3)
    tiles_x, tiles_y = math.ceil(w / K.TILE), math.ceil(h / K.TILE)
    st: dict[str, object] = {}

    none = np.empty((0, K.N_CONST))
    fixed = K.map_constants(q, s, o)  # a map held fixed (tracking): Σ and α₀ once

    def project(consts=none):  # projection, SH colour and the compositing's table
        st["radii"] = radii = np.empty(n, dtype=np.int64)
        st["splats"] = splats = np.empty((n, K.N_SPLAT))
        st["rects"] = rects = np.empty((n, 4), dtype=np.int64)
        K.project_forward(m, q, s, o, sh, 16, view, campos, cam.fx, cam.fy, cam.cx, cam.cy,
                          w, h, False, radii, splats, rects, consts)  # fmt: skip

    def depth_sort():
        st["order"] = K.depth_order(st["radii"], st["splats"])

    def tile_binning():
        st["bins"] = K.bin_tiles(st["order"], st["rects"], tiles_x, tiles_y)

    def composite():
        st["img"] = img = (np.empty((h, w, 3)), np.empty((h, w)), np.empty((h, w)),
                           np.empty((h, w)), np.empty((h, w), dtype=np.int64))  # fmt: skip
        K.composite_forward(*st["bins"], st["splats"], bg, tiles_x, w, h, *img)

    def composite_back():
        offsets, gids = st["bins"]
        st["gi"] = gi = np.empty((gids.shape[0], K.N_GRAD))
        K.composite_backward(offsets, gids, st["splats"], bg,
                             tiles_x, w, h, st["img"][3], st["img"][4], np.ones((h, w, 3)),
                             np.ones((h, w)), np.ones((h, w)), gi,
                             np.zeros((offsets.shape[0] - 1, 3)))  # fmt: skip
        st["g2d"] = K.reduce_intersections(gids, gi, n, numba.get_num_threads())

    def project_back(params=True, consts=none):
        outs = (np.empty((n, 3)), np.empty((n, 4)), np.empty((n, 3)), np.empty(n),
                np.empty(sh.shape), np.empty((K.n_pose_chunks(n), 12)),
                np.empty((K.n_pose_chunks(n), 3)))  # fmt: skip
        K.project_backward(m, q, s, o, sh, 16, view, campos, cam.fx, cam.fy, w, h, False,
                           st["radii"], st["g2d"], params, *outs, consts)  # fmt: skip

    stages = [("project + table", project),
              ("project + table, fixed map", lambda: project(fixed)), ("depth sort", depth_sort),
              ("tile binning", tile_binning), ("composite", composite),
              ("composite backward + reduce", composite_back),
              ("project backward", project_back),
              ("project backward, pose only", lambda: project_back(False)),
              ("project backward, pose only, fixed map",
               lambda: project_back(False, fixed))]  # fmt: skip
    for _, fn in stages:
        fn()  # JIT / cache load
    for threads in sorted({1, args.threads}):
        set_threads(threads)
        parts = [f"{name} {best_of(fn, args.repeat)[1] * 1e3:.1f}" for name, fn in stages]
        print(f"stages N={n} 320x240, {threads} thread(s), CPU ms: " + ", ".join(parts))
    m_isect = st["bins"][1].shape[0]
    print(f"  {m_isect} tile intersections, {int(st['img'][4].mean())} list entries per pixel")
    set_threads(args.threads)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    parser.add_argument("--sizes", type=int, nargs="+", default=[5000, 20000, 50000, 200000])
    parser.add_argument("--resolutions", nargs="+", default=["320x240", "640x480"])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--reference-repeat", type=int, default=1)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--tracking-size", type=int, default=20000)
    parser.add_argument("--mapping-size", type=int, default=50000)
    parser.add_argument("--memory-size", type=int, default=200000)
    parser.add_argument(
        "--memory-reference-backward",
        action="store_true",
        help="also measure the torch reference's fwd+bwd peak (many minutes at 200k)",
    )
    parser.add_argument("--stage-size", type=int, default=50000)
    parser.add_argument("--scene", choices=["cloud", "room"], default="cloud")
    parser.add_argument(
        "--goals",
        action="store_true",
        help="only issue 11's three goal figures (tracking 20k, forward 50k, mapping 50k) "
        "and their verdicts; ignores --parts, --sizes and --resolutions",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    set_threads(args.threads)
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    print(f"{args.threads} threads (torch and numba), torch {torch.__version__}, "
          f"load average {' '.join(load)}")  # fmt: skip
    if args.goals:
        part_goals(args)
        return
    if "forward" in args.parts:
        part_forward(args, backward=False)
    if "backward" in args.parts:
        part_forward(args, backward=True)
    if "tracking" in args.parts:
        part_tracking(args)
    if "mapping" in args.parts:
        part_mapping(args)
    if "memory" in args.parts:
        part_memory(args)
    if "stages" in args.parts:
        part_stages(args)


if __name__ == "__main__":
    main()
