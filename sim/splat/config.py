"""Mapping and tracking settings (MonoGS defaults): every default in one place.

Values from MonoGS (Matsuki et al. 2024, "Gaussian Splatting SLAM", CVPR,
doi:10.1109/CVPR52733.2024.01708; muskie82/MonoGS ``configs/mono/base_config.yaml``)
as recorded in REFERENCES.md; learning rates from 3DGS (Kerbl et al. 2023,
``arguments/__init__.py``).
"""

from __future__ import annotations

from pydantic import Field

from nirsflow.config import StrictModel

__all__ = ["KeyframeConfig", "MappingConfig", "TrackingConfig", "SplatConfig"]


class KeyframeConfig(StrictModel):
    """When a frame becomes a keyframe (MonoGS ``is_keyframe``).

    A frame is a keyframe if its camera moved more than ``translation`` ×
    the median depth of the last keyframe, or if it moved more than
    ``translation_with_overlap`` × that depth while the covisibility (IoU of
    the sets of Gaussians each view sees) fell below ``overlap``; the paper's
    angular threshold is ``rotation_deg``.

    Attributes
    ----------
    translation : float, default=0.08
    translation_with_overlap : float, default=0.05
    overlap : float, default=0.9
    rotation_deg : float, default=30.0
        deg; a rotation beyond this since the last keyframe also makes a keyframe
        (the paper's "angular threshold"; MonoGS relies on the overlap test).
    window : int, default=8
        Keyframes optimised together by the mapper.
    """

    translation: float = Field(0.08, gt=0)
    translation_with_overlap: float = Field(0.05, gt=0)
    overlap: float = Field(0.9, gt=0, le=1)
    rotation_deg: float = Field(30.0, gt=0)
    window: int = Field(8, ge=1)


class MappingConfig(StrictModel):
    """Insertion, optimisation and pruning of the map.

    Attributes
    ----------
    downsample : int, default=64
        Insert one Gaussian per ``downsample`` valid depth pixels, chosen at random.
    initial_opacity : float, default=0.5
    iterations : int, default=150
        Adam steps per keyframe window (MonoGS ``mapping_itr_num``).
    lr_means : float, default=1.6e-4
        × scene extent (m).
    lr_sh_dc : float, default=2.5e-3
    lr_sh_rest : float, default=1.25e-4
        (DC rate / 20).
    lr_opacity : float, default=0.05
    lr_log_scales : float, default=1e-3
    lr_quats : float, default=1e-3
    depth_weight : float, default=0.05
        Weight of the L1 depth term (monocular depth prior, III-C); the
        photometric L1 term weighs 1 − depth_weight (MonoGS α = 0.95).
    prune_opacity : float, default=0.7
        Gaussians with α below this are pruned (MonoGS mono) — on the
        schedule below, and never those inserted by the keyframe being mapped.
    prune_radius_px : float, default=20.0
        … or with a screen radius above this in any keyframe.
    prune_scale : float, default=0.1
        … or with a largest scale above this × scene extent.
    prune_every : int, default=150
        The opacity prune and densification run at iterations
        ``prune_warmup + k·prune_every`` of an optimisation (MonoGS
        ``gaussian_update_every`` / ``gaussian_update_offset``).
    prune_warmup : int, default=50
        Iterations before the first prune of an optimisation.
    first_frame_iterations : int, default=1050
        Adam steps on the first keyframe (MonoGS ``init_itr_num``).
    first_frame_prune_opacity : float, default=0.005
        Opacity prune threshold on the first keyframe (MonoGS ``init_min_opacity``).
    first_frame_extent : float, default=30.0
        m; on the first keyframe the size prune uses max(scene extent, this)
        and no screen-radius test (MonoGS ``init_gaussian_extent``).
    isotropic_weight : float, default=10.0
        Weight of the isotropic regulariser mean |sᵢ − mean(s)| over the
        scales (m) of each Gaussian (MonoGS), which keeps Gaussians from
        becoming needles.
    densify_grad : float, default=0.02
        Gaussians whose mean gradient norm of the position (loss per m,
        averaged over the iterations since the last densification) exceeds
        this are densified: cloned if small, split in two if their largest
        scale exceeds ``percent_dense`` × scene extent (3DGS
        ``densify_and_clone`` / ``densify_and_split``; 3DGS thresholds the
        screen-space gradient, which our renderer does not expose, so the
        threshold here is on the world-space one — our choice).
    percent_dense : float, default=0.01
    """

    downsample: int = Field(64, ge=1)
    initial_opacity: float = Field(0.5, gt=0, lt=1)
    iterations: int = Field(150, ge=0)
    lr_means: float = Field(1.6e-4, ge=0)
    lr_sh_dc: float = Field(2.5e-3, ge=0)
    lr_sh_rest: float = Field(1.25e-4, ge=0)
    lr_opacity: float = Field(0.05, ge=0)
    lr_log_scales: float = Field(1e-3, ge=0)
    lr_quats: float = Field(1e-3, ge=0)
    depth_weight: float = Field(0.05, ge=0, le=1)
    prune_opacity: float = Field(0.7, ge=0, lt=1)
    prune_radius_px: float = Field(20.0, gt=0)
    prune_scale: float = Field(0.1, gt=0)
    prune_every: int = Field(150, ge=1)
    prune_warmup: int = Field(50, ge=0)
    first_frame_iterations: int = Field(1050, ge=0)
    first_frame_prune_opacity: float = Field(0.005, ge=0, lt=1)
    first_frame_extent: float = Field(30.0, gt=0)
    isotropic_weight: float = Field(10.0, ge=0)
    densify_grad: float = Field(0.02, gt=0)
    percent_dense: float = Field(0.01, gt=0)


class TrackingConfig(StrictModel):
    """Photometric pose refinement (MonoGS frontend).

    Attributes
    ----------
    iterations : int, default=100
        Most Adam steps per frame.
    lr_rotation : float, default=0.003
        rad per step (MonoGS ``cam_rot_delta``).
    lr_translation : float, default=0.001
        m per step (MonoGS ``cam_trans_delta``).
    converged : float, default=1e-4
        Stop when the last update's norm (rad, m) falls below this.
    rgb_boundary : float, default=0.01
        Pixels whose target intensity (mean of RGB) is at or below this are
        ignored (MonoGS ``rgb_boundary_threshold``).
    depth_weight : float, default=0.05
        λ of the depth term when the frame has a depth prior (MonoGS RGB-D
        tracking, α = 0.95).
    """

    iterations: int = Field(100, ge=1)
    lr_rotation: float = Field(0.003, gt=0)
    lr_translation: float = Field(0.001, gt=0)
    converged: float = Field(1e-4, gt=0)
    rgb_boundary: float = Field(0.01, ge=0)
    depth_weight: float = Field(0.05, ge=0, le=1)


class SplatConfig(StrictModel):
    """The ``[splat]`` section: keyframes, mapping, tracking."""

    keyframe: KeyframeConfig = KeyframeConfig()
    mapping: MappingConfig = MappingConfig()
    tracking: TrackingConfig = TrackingConfig()
