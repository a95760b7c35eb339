"""The fused CPU kernels (``render(..., backend="cpu")``) against the torch reference.

The float32 kernel's outputs are held to the torch reference (``backend="torch"``)
evaluated in float64 on the same float32 values: rgb, depth and alpha within
1e-5, every gradient within 1e-4 of the largest reference gradient of its tensor.
Scenes: hypothesis-drawn random ones, and built ones (a wall, a pillar in
front of a wall, Gaussians behind / at / straddling the near plane and centred
on tile borders). The reference itself passes ``torch.autograd.gradcheck`` in
float64, and so does the kernel's hand-written backward (finite differences).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.splat import Camera, GaussianMap, render, se3_exp
from sim.splat._sh import rgb_to_sh_dc

torch.set_num_threads(1)
W, H = 40, 36  # 3 × 3 tiles, partial at the right and bottom
F = 30.0
NAMES = ["means", "quats", "log_scales", "opacity_logits", "sh", "pose"]


def _camera(pose: torch.Tensor, w: int = W, h: int = H) -> Camera:
    return Camera(fx=F, fy=F, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h,
                  world_to_camera=pose)  # fmt: skip


def _pose(seed: int, dtype=torch.float64) -> torch.Tensor:
    g = torch.Generator().manual_seed(100 + seed)
    tw = 0.05 * torch.randn(6, generator=g, dtype=torch.float64)
    return se3_exp(tw[:3], tw[3:]).to(dtype)


def _random_scene(seed: int, n: int) -> GaussianMap:
    g = torch.Generator().manual_seed(seed)
    f64 = torch.float64
    means = torch.randn(n, 3, generator=g, dtype=f64) * torch.tensor([0.6, 0.5, 0.6], dtype=f64)
    means[:, 2] += 2.5
    return GaussianMap(
        means=means,
        quats=torch.randn(n, 4, generator=g, dtype=f64),
        log_scales=torch.log(0.03 + 0.15 * torch.rand(n, 3, generator=g, dtype=f64)),
        opacity_logits=2.0 * torch.randn(n, generator=g, dtype=f64),
        sh=0.4 * torch.randn(n, 16, 3, generator=g, dtype=f64),
    )


def _weights(w: int, h: int):
    g = torch.Generator().manual_seed(7)
    return torch.rand(h, w, 3, generator=g), torch.rand(h, w, generator=g)


def _loss(out, wr, wd):
    return (wr * out.rgb).sum() + 0.1 * (wd * out.depth).sum() + (wd * out.alpha).sum()


def _assert_kernel_matches_reference(gmap: GaussianMap, pose: torch.Tensor, *, w=W, h=H,
                                     mode="classic", background=(0.1, 0.2, 0.3),
                                     weights=None):  # fmt: skip
    """float32 "cpu" backend vs float64 "torch" backend on the same (float32) values."""
    g32 = GaussianMap(**{k: v.to(torch.float32) for k, v in gmap.parameters().items()})
    g32 = g32.detached(requires_grad=True)
    g64 = GaussianMap(**{k: v.to(torch.float64) for k, v in g32.parameters().items()})
    g64 = g64.detached(requires_grad=True)
    p32 = pose.to(torch.float32).detach().requires_grad_(True)
    p64 = p32.detach().to(torch.float64).requires_grad_(True)
    bg = torch.tensor(background, dtype=torch.float32)
    fast = render(g32, _camera(p32, w, h), background=bg, mode=mode, backend="cpu")
    ref = render(g64, _camera(p64, w, h), background=bg.double(), mode=mode, backend="torch")
    assert fast.rgb.dtype == torch.float32
    for name in ("rgb", "depth", "alpha"):
        a, b = getattr(fast, name).detach().double(), getattr(ref, name).detach()
        np.testing.assert_allclose(a.numpy(), b.numpy(), rtol=0, atol=1e-5, err_msg=name)
    np.testing.assert_array_equal(fast.radii.numpy(), ref.radii.numpy())
    np.testing.assert_array_equal(fast.visible.numpy(), ref.visible.numpy())
    wr, wd = _weights(w, h) if weights is None else weights
    g_fast = torch.autograd.grad(_loss(fast, wr, wd), [*g32.parameters().values(), p32])
    loss_ref = _loss(ref, wr.double(), wd.double())
    if loss_ref.requires_grad:
        g_ref = torch.autograd.grad(loss_ref, [*g64.parameters().values(), p64])
    else:  # no Gaussian in view: the reference image is the background, every gradient is 0
        g_ref = [torch.zeros_like(t) for t in (*g64.parameters().values(), p64)]
    for name, a, b in zip(NAMES, g_fast, g_ref):
        scale = float(b.abs().max())
        err = float((a.double() - b).abs().max())
        assert err <= 1e-4 * scale + 1e-9, f"{name}: max error {err:.3g} vs max |grad| {scale:.3g}"
    return fast, ref


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 40),
       mode=st.sampled_from(["classic", "antialiased"]))  # fmt: skip
def test_float32_kernel_matches_the_reference_on_random_scenes(seed, n, mode):
    _assert_kernel_matches_reference(_random_scene(seed, n), _pose(seed), mode=mode)


def test_a_scene_that_draws_no_pixel_gives_zero_gradients():
    # hypothesis found it (seed 237, n = 1): the one Gaussian is projected (radius > 0) but draws
    # no pixel, so the reference's output is the background, with no autograd graph; the
    # kernel's gradients must all be 0 (checked inside, against zeros)
    gmap = _random_scene(237, 1)
    fast, _ = _assert_kernel_matches_reference(gmap, _pose(237), mode="classic")
    assert float(fast.alpha.detach().max()) == 0.0


def _grid_map(points: np.ndarray, colours: np.ndarray, sigma: float, opacity: float,
              normal_axis: int | None = None) -> GaussianMap:  # fmt: skip
    f64 = torch.float64
    gm = GaussianMap.from_points(torch.tensor(points, dtype=f64), torch.tensor(colours, dtype=f64),
                                 scales=sigma, opacity=opacity)  # fmt: skip
    if normal_axis is not None:  # flat discs: thin along the surface normal
        ls = gm.log_scales.clone()
        ls[:, normal_axis] = np.log(sigma / 10)
        gm = GaussianMap(**{**gm.parameters(), "log_scales": ls})
    return gm


def _wall(z: float, step: float, sigma: float, seed: int) -> GaussianMap:
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(-1.8, 1.8, step), np.arange(-1.6, 1.6, step))
    pts = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)])
    pts += rng.normal(0.0, 0.01, pts.shape)
    return _grid_map(pts, rng.uniform(0.1, 0.9, pts.shape), sigma, 0.9, normal_axis=2)


def test_wall_of_opaque_discs():
    # overlapping discs saturate every pixel: the T < 1e-4 stop decides most pixels
    gm = _wall(2.0, 0.06, 0.05, seed=1)
    fast, _ = _assert_kernel_matches_reference(gm, _pose(3))
    inner = fast.alpha.detach()[2:-2, 2:-2]
    assert float(inner.min()) > 0.99 and float((inner > 0.999).double().mean()) > 0.9
    assert float(fast.alpha.detach().max()) <= 1 - 1e-4 + 1e-7  # stopped before T < 1e-4


def test_pillar_in_front_of_a_wall():
    rng = np.random.default_rng(2)
    angle = rng.uniform(0, 2 * np.pi, 150)
    height = rng.uniform(-1.0, 1.0, 150)
    pillar = np.column_stack([0.3 * np.cos(angle) + 0.2, height, 0.3 * np.sin(angle) + 2.0])
    gm = _wall(3.5, 0.12, 0.08, seed=3).concat(
        _grid_map(pillar, rng.uniform(0, 1, pillar.shape), 0.04, 0.7)
    )
    fast, _ = _assert_kernel_matches_reference(gm, _pose(4), w=48, h=40)
    assert float(fast.depth.detach().max()) > 3.0  # the wall shows beside the pillar


def test_near_plane_and_tile_borders():
    # means behind the camera, behind / at / just past the 0.2 m near plane, large ones
    # straddling it, and means projecting exactly onto tile borders and pixel centres
    z_near = [-0.5, 0.1, 0.2, 0.2001, 0.25, 0.3]
    near = [[0.01 * i, -0.01 * i, z] for i, z in enumerate(z_near)]
    borders = []
    for u in (15.0, 15.5, 16.0, 31.5, 32.0):
        for v in (15.5, 16.0, 31.0):
            z = 2.0 + 0.1 * len(borders) % 0.7
            borders.append([(u - (W - 1) / 2) / F * z, (v - (H - 1) / 2) / F * z, z])
    pts = np.array(near + borders)
    rng = np.random.default_rng(5)
    gm = _grid_map(pts, rng.uniform(0, 1, pts.shape), 0.05, 0.6)
    ls = gm.log_scales.clone()
    ls[: len(near)] = np.log(0.3)  # large: straddle the near plane, cover many tiles
    gm = GaussianMap(**{**gm.parameters(), "log_scales": ls})
    fast, ref = _assert_kernel_matches_reference(gm, torch.eye(4, dtype=torch.float64))
    culled = ~fast.visible[:2]  # z = -0.5, 0.1 (0.2 rounds up to 0.2000000030 in float32)
    assert bool(culled.all()) and bool(fast.visible[3:].any())


def test_same_inputs_give_the_same_bytes():
    gm = _random_scene(11, 30).detached(requires_grad=True)
    cam = _camera(_pose(11))
    a = render(gm, cam)
    grads_a = torch.autograd.grad(a.rgb.sum() + a.depth.sum(), [gm.means, gm.sh])
    b = render(gm, cam)
    grads_b = torch.autograd.grad(b.rgb.sum() + b.depth.sum(), [gm.means, gm.sh])
    assert torch.equal(a.rgb, b.rgb) and torch.equal(a.depth, b.depth)
    assert all(torch.equal(x, y) for x, y in zip(grads_a, grads_b))


def _tiny_scene() -> tuple[GaussianMap, torch.Tensor]:
    """Three Gaussians on a 20 × 18 image; seed chosen away from the 1/255, 0.99 and tile edges."""
    gm = _random_scene(3, 3)
    means = gm.means.clone()
    means[:, 2] = torch.tensor([2.0, 2.4, 2.8], dtype=torch.float64)
    means[:, :2] *= 0.3
    gm = GaussianMap(**{**gm.parameters(), "means": means})
    return gm, _pose(5)


def _gradcheck(backend: str) -> None:
    gm, pose = _tiny_scene()
    w, h = 20, 18
    g = torch.Generator().manual_seed(9)
    wr = torch.rand(h, w, 3, generator=g, dtype=torch.float64)
    wd = torch.rand(h, w, generator=g, dtype=torch.float64)
    bg = torch.tensor([0.2, 0.1, 0.3], dtype=torch.float64)

    def f(means, quats, log_scales, logits, sh, view):
        out = render(GaussianMap(means, quats, log_scales, logits, sh), _camera(view, w, h),
                     background=bg, backend=backend)  # fmt: skip
        return (wr * out.rgb).sum(), (wd * out.depth).sum(), (wd * out.alpha).sum()

    inputs = [t.detach().clone().requires_grad_(True) for t in (*gm.parameters().values(), pose)]
    assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-5, rtol=1e-4, fast_mode=True)


def test_gradcheck_of_the_torch_reference_in_float64():
    _gradcheck("torch")


def test_kernel_gradients_match_finite_differences():
    _gradcheck("cpu")


def test_backend_choice_is_checked():
    gm = _random_scene(0, 2)
    with pytest.raises(ValueError, match="backend must be one of"):
        render(gm, _camera(torch.eye(4, dtype=torch.float64)), backend="cuda")
    from sim.splat._gsplat import gsplat_available

    if not gsplat_available():
        with pytest.raises(RuntimeError, match="needs a CUDA device and the gsplat package"):
            render(gm, _camera(torch.eye(4, dtype=torch.float64)), backend="gsplat")


def test_sh_colour_of_the_kernel_is_the_dc_colour_plus_view_terms():
    # a single Gaussian with only the DC term shows exactly its colour at the centre
    gm = GaussianMap.from_points(torch.tensor([[0.0, 0.0, 2.0]]), torch.tensor([[0.2, 0.5, 0.8]]),
                                 scales=0.1, opacity=0.98)  # fmt: skip
    out = render(gm, _camera(torch.eye(4)))
    centre = out.rgb[17, 19].double() / out.alpha[17, 19].double()
    np.testing.assert_allclose(centre.numpy(), [0.2, 0.5, 0.8], rtol=1e-6)
    np.testing.assert_allclose(float(rgb_to_sh_dc(torch.tensor(0.5))), 0.0)


@pytest.mark.parametrize("mode", ["classic", "antialiased"])
def test_pose_only_gradient_matches_the_reference(mode):
    # tracking's case: the map is fixed and only the pose asks for a gradient, so the
    # kernel skips the map's own gradients; the pose's must still be the reference's
    scene = _random_scene(5, 40).parameters()
    g32 = GaussianMap(**{k: v.to(torch.float32) for k, v in scene.items()})
    g64 = GaussianMap(**{k: v.to(torch.float64) for k, v in g32.parameters().items()})
    p32 = _pose(5, torch.float32).requires_grad_(True)
    p64 = p32.detach().to(torch.float64).requires_grad_(True)
    bg = torch.tensor((0.1, 0.2, 0.3))
    wr, wd = _weights(W, H)
    fast = render(g32, _camera(p32), background=bg, mode=mode, backend="cpu")
    ref = render(g64, _camera(p64), background=bg.double(), mode=mode, backend="torch")
    (a,) = torch.autograd.grad(_loss(fast, wr, wd), [p32])
    (b,) = torch.autograd.grad(_loss(ref, wr.double(), wd.double()), [p64])
    scale, err = float(b.abs().max()), float((a.double() - b).abs().max())
    assert scale > 0.0 and err <= 1e-4 * scale + 1e-9, f"max error {err:.3g} vs {scale:.3g}"


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-708.0, 708.0, allow_nan=False))
def test_polynomial_exp_of_the_lane_loops_is_math_exp(x):
    # the compositing's e^x is arithmetic (so its lane loops vectorise); it must be libm's to ~1 ulp
    from sim.splat._cpu_kernels import _exp

    assert abs(_exp(x) / np.exp(x) - 1.0) <= 1e-15


def test_long_thin_and_large_gaussians():
    # a thin diagonal line (conic eigenvalue ~1/0.3, the largest the low-pass allows) whose
    # bounding box covers whole tiles it only clips: far lanes of the tile start below the
    # e^-600 guard and their row ratios leave float64's range; a large soft Gaussian close to
    # the camera covering every tile; small ones in between
    f64 = torch.float64
    angle = torch.tensor([np.pi / 8, 3 * np.pi / 8, -np.pi / 5], dtype=f64)
    quats = torch.stack([torch.cos(angle / 2), 0 * angle, 0 * angle, torch.sin(angle / 2)], -1)
    lines = GaussianMap(
        means=torch.tensor([[0.1, -0.05, 1.0], [-0.2, 0.1, 1.3], [0.15, 0.2, 0.9]], dtype=f64),
        quats=quats,
        log_scales=torch.log(torch.tensor([[0.5, 0.002, 0.002]] * 3, dtype=f64)),
        opacity_logits=torch.tensor([3.0, 2.0, 4.0], dtype=f64),
        sh=0.4 * torch.randn(3, 16, 3, generator=torch.Generator().manual_seed(3), dtype=f64),
    )
    big = GaussianMap.from_points(torch.tensor([[0.05, 0.0, 0.6]], dtype=f64),
                                  torch.tensor([[0.3, 0.6, 0.2]], dtype=f64),
                                  scales=0.4, opacity=0.5)  # fmt: skip
    gm = lines.concat(big).concat(_random_scene(21, 15))
    _assert_kernel_matches_reference(gm, _pose(21), w=48, h=40)


def test_pose_only_backward_equals_the_full_backwards_pose_gradient():
    # same kernel, same scene: the pose gradient must not depend on whether the map's own
    # gradients were asked for (tracking skips them)
    scene = _random_scene(8, 40).parameters()
    pose = _pose(8, torch.float32)
    bg = torch.tensor((0.1, 0.2, 0.3))
    wr, wd = _weights(W, H)
    grads = []
    for with_map in (False, True):
        gm = GaussianMap(**{k: v.to(torch.float32) for k, v in scene.items()})
        gm = gm.detached(requires_grad=with_map)
        p = pose.detach().requires_grad_(True)
        out = render(gm, _camera(p), background=bg, mode="antialiased", backend="cpu")
        (g,) = torch.autograd.grad(_loss(out, wr, wd), [p])
        grads.append(g)
    assert float(grads[1].abs().max()) > 0.0
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-6, atol=0.0)


@pytest.mark.parametrize("mode", ["classic", "antialiased"])
def test_tiles_without_depth_gradient_skip_the_depth_terms(mode):
    # a loss without a depth term (tracking without a depth prior), or with one on the left
    # tile column only: tiles whose depth gradient is 0 at every pixel leave the depth terms
    # out of the backward (and pose-only classic also the opacity sum, which only the logits
    # or the antialiased compensation use); map and pose gradients must stay the reference's
    scene, pose = _random_scene(41, 40).parameters(), _pose(41)
    wr, wa = _weights(W, H)
    left = wa.clone()
    left[:, 16:] = 0.0
    bg = torch.tensor((0.1, 0.2, 0.3))
    for w_depth in (torch.zeros_like(wa), left):
        for with_map in (True, False):
            grads = []
            for dtype, backend in ((torch.float32, "cpu"), (torch.float64, "torch")):
                g32 = GaussianMap(**{k: v.to(torch.float32) for k, v in scene.items()})
                gm = GaussianMap(**{k: v.to(dtype) for k, v in g32.parameters().items()})
                gm = gm.detached(requires_grad=with_map)
                p = pose.to(torch.float32).to(dtype).requires_grad_(True)
                out = render(gm, _camera(p), background=bg.to(dtype), mode=mode, backend=backend)
                wr_, wd_, wa_ = (t.to(dtype) for t in (wr, w_depth, wa))
                loss = (
                    (wr_ * out.rgb).sum() + 0.1 * (wd_ * out.depth).sum() + (wa_ * out.alpha).sum()
                )
                inputs = [*gm.parameters().values(), p] if with_map else [p]
                grads.append(torch.autograd.grad(loss, inputs))
            for name, a, b in zip(NAMES if with_map else ["pose"], *grads):
                scale = float(b.abs().max())
                err = float((a.double() - b).abs().max())
                assert scale > 0.0 or name == "opacity_logits"
                assert err <= 1e-4 * scale + 1e-9, f"{name}: max error {err:.3g} vs {scale:.3g}"


def test_pixels_without_loss_gradient_are_left_out_of_the_backward_walk():
    # tracking's photometric loss masks dark pixels: tiles (and list tails) whose pixels get no
    # gradient are not walked back; the gradients must still be the reference's
    wr, wd = _weights(W, H)
    wr, wd = wr.clone(), wd.clone()
    wr[:, :20], wd[:, :20] = 0.0, 0.0  # the left tile column and part of the middle one
    wr[20:, 20:], wd[20:, 20:] = 0.0, 0.0
    _assert_kernel_matches_reference(_random_scene(31, 40), _pose(31), weights=(wr, wd))


def test_numpy_casts_at_the_kernel_boundary_keep_values_and_layout():
    """``_f64`` / ``_tensor`` (numpy casts instead of ``Tensor.to``): strided, expanded
    (stride 0, as autograd hands a ``sum``'s gradient) and negative-view tensors
    come out as C-contiguous float64 with the same values; float32 outputs round
    like ``Tensor.to``."""
    from sim.splat._cpu import _f64, _tensor

    g = torch.Generator().manual_seed(7)
    base = torch.randn(6, 5, 3, generator=g, dtype=torch.float32)
    cases = {
        "strided": base[:, ::2, :],
        "transposed": base.transpose(0, 1),
        "expanded": torch.tensor(0.25).expand(4, 5, 3),
        "neg view": torch._neg_view(base),
        "requires grad": base.clone().requires_grad_(True),
        "float64": base.to(torch.float64),
    }
    for name, t in cases.items():
        a = _f64(t)
        assert a.dtype == np.float64 and a.flags.c_contiguous, name
        np.testing.assert_array_equal(a, t.detach().resolve_neg().to(torch.float64).numpy())
    x = np.random.default_rng(3).normal(size=(7, 9, 3)) * 1e3
    for dtype in (torch.float32, torch.float64):
        out = _tensor(x, dtype)
        assert out.dtype == dtype
        assert torch.equal(out, torch.from_numpy(x).to(dtype))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(0, 300), n_values=st.integers(1, 400))
def test_depth_order_is_numpys_stable_argsort(seed, n, n_values):
    # the radix sort of the kernels must give exactly numpy's stable order of the visible
    # Gaussians' depths: ties (few distinct values) by index, culled ones (radius 0) left out
    from sim.splat import _cpu_kernels as K

    rng = np.random.default_rng(seed)
    values = 0.2 + rng.exponential(5.0, size=n_values) * rng.choice([1e-9, 1.0, 1e6], n_values)
    depth = rng.choice(values, size=n)
    radii = np.where(rng.random(n) < 0.2, 0, rng.integers(1, 50, size=n)).astype(np.int64)
    splats = rng.normal(size=(n, K.N_SPLAT))
    splats[:, K.S_Z] = depth
    visible = np.flatnonzero(radii > 0)
    expected = visible[np.argsort(depth[visible], kind="stable")]
    np.testing.assert_array_equal(K.depth_order(radii, splats), expected)


def test_numba_threads_start_with_sleeping_workers_and_the_environment_unchanged():
    # numba's OpenMP runtime is loaded with OMP_WAIT_POLICY=PASSIVE (GOMP_SPINCOUNT 0: idle
    # workers sleep), and the variable is not left in the process's environment (torch's
    # runtime, loaded before, keeps its own setting); the last runtime to report is numba's
    import os
    import subprocess
    import sys

    code = (
        "import os, torch\n"
        "print('MARK', flush=True)\n"
        "from sim.splat import _cpu\n"
        "_cpu._start_numba_threads()\n"
        "import numba\n"
        "print('LAYER', numba.threading_layer(), 'OMP_WAIT_POLICY' in os.environ, flush=True)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    env["OMP_DISPLAY_ENV"] = "VERBOSE"
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)  # fmt: skip
    layer = [line.split() for line in res.stdout.splitlines() if line.startswith("LAYER")][0]
    assert layer[2] == "False"
    if layer[1] != "omp":
        pytest.skip(f"numba uses the {layer[1]} threading layer here, not OpenMP")
    spins = [line.split("=")[1].strip() for line in res.stderr.splitlines()
             if "GOMP_SPINCOUNT" in line]  # fmt: skip
    assert spins[-1] == "'0'", res.stderr


def test_float32_images_written_and_read_by_the_kernels_keep_the_bytes(monkeypatch):
    # a float32 map's rgb / depth / alpha are written by the compositing kernel as float32 and
    # their gradients read as float32 (no casts); outputs and every gradient must be the bytes
    # of the float64 images cast afterwards (the path of other dtypes), with and without a
    # depth gradient (None: zeros of the image dtype)
    from sim.splat import _cpu

    gm = GaussianMap(
        **{k: v.to(torch.float32) for k, v in _random_scene(13, 40).parameters().items()}
    )
    pose = _pose(13, torch.float32)
    wr, wd = _weights(W, H)

    def run(depth_loss):
        g = gm.detached(requires_grad=True)
        p = pose.detach().requires_grad_(True)
        out = render(g, _camera(p), background=torch.tensor((0.1, 0.2, 0.3)), backend="cpu")
        loss = _loss(out, wr, wd) if depth_loss else (wr * out.rgb).sum() + out.alpha.sum()
        grads = torch.autograd.grad(loss, [*g.parameters().values(), p])
        return [out.rgb, out.depth, out.alpha, *grads]

    assert _cpu._image_dtype(torch.float32) == np.float32
    for depth_loss in (True, False):
        direct = run(depth_loss)
        with monkeypatch.context() as m:
            m.setattr(_cpu, "_image_dtype", lambda dtype: np.dtype(np.float64))
            cast = run(depth_loss)
        for a, b in zip(direct, cast):
            assert a.dtype == b.dtype == torch.float32
            assert torch.equal(a, b)


def test_float32_sh_reaches_the_kernels_uncast_with_the_same_bytes(monkeypatch):
    # a float32 map's SH go to the kernels as a float32 view (no N × 48 copy); every use there
    # is a product with a float64, so outputs and gradients must be the bytes of the float64 copy
    from sim.splat import _cpu

    gm = GaussianMap(
        **{k: v.to(torch.float32) for k, v in _random_scene(12, 40).parameters().items()}
    )
    pose = _pose(12, torch.float32)
    wr, wd = _weights(W, H)

    def run():
        g = gm.detached(requires_grad=True)
        p = pose.detach().requires_grad_(True)
        out = render(g, _camera(p), background=torch.tensor((0.1, 0.2, 0.3)), backend="cpu")
        grads = torch.autograd.grad(_loss(out, wr, wd), [*g.parameters().values(), p])
        return [out.rgb, out.depth, out.alpha, *grads]

    assert _cpu._sh_array(gm.sh).dtype == np.float32
    uncast = run()
    monkeypatch.setattr(_cpu, "_sh_array", _cpu._f64)
    cast = run()
    for a, b in zip(uncast, cast):
        assert torch.equal(a, b)


@pytest.mark.parametrize("mode", ["classic", "antialiased"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_fixed_map_constants_give_the_same_bytes(mode, dtype):
    # tracking renders one fixed map ~100 times: Σ and the opacity terms read from
    # fixed_map_constants must give the bytes of computing them in the pass, images and
    # the pose gradient alike (the pose-only backward reads them too)
    from sim.splat._cpu import fixed_map_constants

    scene = GaussianMap(**{k: v.to(dtype) for k, v in _random_scene(11, 40).parameters().items()})
    consts = fixed_map_constants(scene)
    sig = torch.sigmoid(scene.opacity_logits.double()).numpy()
    np.testing.assert_allclose(consts[:, 9], sig, rtol=1e-15)  # α₀, against torch
    sigma = GaussianMap(**{k: v.double() for k, v in scene.parameters().items()}).covariances()
    np.testing.assert_allclose(consts[:, :9].reshape(-1, 3, 3), sigma.numpy(), rtol=1e-12)
    bg = torch.tensor((0.1, 0.2, 0.3), dtype=dtype)
    wr, wd = _weights(W, H)
    outs = []
    for c in (None, consts):
        p = _pose(11, dtype).requires_grad_(True)
        out = render(scene, _camera(p), background=bg, mode=mode, constants=c)
        (g,) = torch.autograd.grad(_loss(out, wr.to(dtype), wd.to(dtype)), [p])
        outs.append([out.rgb.detach(), out.depth.detach(), out.alpha.detach(), out.radii, g])
    assert float(outs[0][4].abs().max()) > 0.0
    for a, b in zip(*outs):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="fixed_map_constants"):
        render(scene, _camera(_pose(11, dtype)), constants=consts[:-1])


def test_a_faint_gaussian_is_binned_only_where_it_can_show():
    # α₀ = 0.05: α ≥ 1/255 only inside dᵀΣ'⁻¹d ≤ 2·ln(255·0.05) = 5.1, well inside the
    # 3σ square (d² ≤ 9 round the largest axis) that sets the radius; an elongated one
    # (20:1) leaves most of that square's tiles out. Every tile with a pixel where the
    # Gaussian reaches 1/255 (brute force over the pixels, numpy) must still be listed.
    from sim.splat import _cpu_kernels as K
    from sim.splat._cpu import _f64

    w, h = 160, 128
    gm = GaussianMap(
        means=torch.tensor([[0.1, -0.05, 3.0]], dtype=torch.float64),
        quats=torch.tensor([[np.cos(0.35), 0.0, 0.0, np.sin(0.35)]], dtype=torch.float64),
        log_scales=torch.log(torch.tensor([[0.6, 0.03, 0.03]], dtype=torch.float64)),
        opacity_logits=torch.logit(torch.tensor([0.05], dtype=torch.float64)),
        sh=torch.zeros(1, 16, 3, dtype=torch.float64),
    )
    cam = Camera(fx=100.0, fy=100.0, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h,
                 world_to_camera=torch.eye(4, dtype=torch.float64))  # fmt: skip
    radii = np.empty(1, dtype=np.int64)
    splats = np.empty((1, K.N_SPLAT))
    rects = np.empty((1, 4), dtype=np.int64)
    arrays = [_f64(t) for t in gm.parameters().values()]
    K.project_forward(*arrays, 16, _f64(cam.world_to_camera), _f64(cam.centre), cam.fx, cam.fy,
                      cam.cx, cam.cy, w, h, False, radii, splats, rects,
                      np.empty((0, K.N_CONST)))  # fmt: skip
    u, v = splats[0, K.S_U], splats[0, K.S_V]
    a, b, cc, op = (splats[0, K.S_A], splats[0, K.S_B], splats[0, K.S_C], splats[0, K.S_OP])
    ys, xs = np.mgrid[0:h, 0:w]
    dx, dy = u - xs, v - ys
    alpha = op * np.exp(-0.5 * (a * dx * dx + cc * dy * dy) - b * dx * dy)
    shown = {(y // 16, x // 16) for y, x in zip(*np.nonzero(alpha >= 1 / 255))}
    tx0, tx1, ty0, ty1 = rects[0]
    listed = {(ty, tx) for ty in range(ty0, ty1 + 1) for tx in range(tx0, tx1 + 1)}
    assert shown and shown <= listed
    r = radii[0]  # the 3σ square's tiles, as binned before
    square = ((min(int(np.floor(u + r)), w - 1) // 16 - max(int(np.ceil(u - r)), 0) // 16 + 1)
              * (min(int(np.floor(v + r)), h - 1) // 16 - max(int(np.ceil(v - r)), 0) // 16 + 1))
    assert len(listed) < 0.7 * square


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 50), m=st.integers(0, 400),
       parts=st.integers(1, 7))  # fmt: skip
def test_the_parallel_reduction_sums_in_list_order_for_any_number_of_parts(seed, n, m, parts):
    from sim.splat import _cpu_kernels as K

    rng = np.random.default_rng(seed)
    gids = rng.integers(0, n, m)
    rows = rng.standard_normal((m, K.N_GRAD)) * 10.0 ** rng.integers(-8, 8, (m, 1))
    serial = np.zeros((n, K.N_GRAD))
    for k in range(m):  # the serial order every Gaussian's sum must follow
        serial[gids[k]] += rows[k]
    np.testing.assert_array_equal(K.reduce_intersections(gids, rows, n, parts), serial)
