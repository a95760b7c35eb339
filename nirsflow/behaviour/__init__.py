"""Behavioural measures of a trial (paper IV-B): completion time, average speed,
collision rate and trajectory RMSE from the route centerline.

- :func:`trial_metrics` — the measures of one trial log
- :func:`consensus_centerline` — median of all trials' arc-length-resampled paths
- :func:`distance_to_polyline`, :func:`resample_by_arc_length` — the geometry they use
"""

from ._centerline import consensus_centerline, distance_to_polyline, resample_by_arc_length
from ._metrics import BEHAVIOUR_MEASURES, trial_metrics

__all__ = [
    "BEHAVIOUR_MEASURES",
    "consensus_centerline",
    "distance_to_polyline",
    "resample_by_arc_length",
    "trial_metrics",
]
