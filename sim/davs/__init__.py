"""DAVS, the dynamic adaptive viewpoint system (paper III-B).

Candidates on a sphere of radius R around the ROV are scored with
J(c) = α·J_occ − β·J_ent + γ·J_smooth + δ·J_dist; the minimiser is smoothed
with an EMA and the camera looks at the ROV. See ``docs/davs.md``.

Typical use (one call per exocentric frame)::

    from sim.davs import DavsConfig, DavsOptimizer
    davs = DavsOptimizer(DavsConfig())
    view = davs.step(p_rov, points)     # Viewpoint
    writer.viewpoint(t_ns, position=view.position, orientation=view.orientation,
                     cost=view.cost, candidates=view.candidates)
"""

from .config import DavsConfig
from .costs import (
    CandidateCosts,
    candidate_costs,
    depth_histogram,
    distance_cost,
    entropy_reward,
    expected_crossing,
    normalised_entropy,
    occlusion_cost,
    occlusion_expected_count,
    smoothness_cost,
    surface_density,
    total_cost,
)
from .geometry import (
    ROS_TO_OPENCV,
    candidate_offsets,
    fibonacci_sphere,
    look_at,
    opencv_pose,
    pose_matrix,
    rotation_to_quaternion,
    view_matrix,
)
from .optimizer import DavsOptimizer, Viewpoint

__all__ = [
    "ROS_TO_OPENCV",
    "CandidateCosts",
    "DavsConfig",
    "DavsOptimizer",
    "Viewpoint",
    "candidate_costs",
    "candidate_offsets",
    "depth_histogram",
    "distance_cost",
    "entropy_reward",
    "fibonacci_sphere",
    "look_at",
    "normalised_entropy",
    "expected_crossing",
    "occlusion_cost",
    "occlusion_expected_count",
    "opencv_pose",
    "pose_matrix",
    "rotation_to_quaternion",
    "smoothness_cost",
    "surface_density",
    "total_cost",
    "view_matrix",
]
