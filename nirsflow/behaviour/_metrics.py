"""Behavioural measures of one trial (paper IV-B).

The traversal runs from the ``trial_start`` sync tag to ``target_reached``
(or, for an incomplete trial, to ``timeout`` or the last state sample).
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import UserError
from ._centerline import distance_to_polyline, path_length

logger = logging.getLogger(__name__)

BEHAVIOUR_MEASURES = ("completion_time_s", "average_speed_m_s", "collision_rate_pct", "rmse_m")
"""The behavioural measures that enter the group statistics (``measures.csv``)."""


def _first_event(log, event: str, after: float = -np.inf) -> float | None:
    s = log.sync
    hit = s.t[(s.event == event) & (s.t >= after)]
    return float(hit.iloc[0]) if len(hit) else None


def traversal_window(log) -> tuple[float, float, bool]:
    """``(t_start, t_end, complete)`` of a trial's traversal, in seconds of the session clock."""
    t = log.state.t
    if len(t) == 0:
        raise UserError("trial log has no /rov/state samples", path=log.path,
                        hint="the log cannot give behavioural measures")
    t0 = _first_event(log, "trial_start")
    if t0 is None:
        logger.warning("%s: no trial_start sync tag; the traversal starts at the first state "
                       "sample", log.path)
        t0 = float(t[0])
    t1 = _first_event(log, "target_reached", after=t0)
    if t1 is not None:
        return t0, t1, True
    end = _first_event(log, "timeout", after=t0)
    return t0, float(t[-1]) if end is None else end, False


def traversal_positions(log) -> np.ndarray:
    """Positions (n, 3), m, of the state samples within the traversal window."""
    t0, t1, _ = traversal_window(log)
    t = log.state.t
    return log.state.position[(t >= t0) & (t <= t1)]


def _held_durations(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Time each sample holds its value within [t0, t1] (zero-order hold), s."""
    ends = np.append(t[1:], max(t1, t[-1]))
    return np.clip(np.minimum(ends, t1) - np.maximum(t, t0), 0.0, None)


def trial_metrics(log, *, centerline=None) -> dict:
    """Completion time, average speed, collision rate and RMSE of one trial.

    Parameters
    ----------
    log : TrialLog
        From :func:`nirsflow.io.read_trial_log`.
    centerline : array-like of shape (m, 3), optional
        Reference polyline for the RMSE, m; default the route centerline in the
        log's metadata (pass :func:`consensus_centerline`'s result for the
        consensus option).

    Returns
    -------
    dict
        - ``completion_time_s``: trial_start → target_reached, s (NaN if incomplete)
        - ``average_speed_m_s``: path length / completion time, m/s (NaN if
          incomplete) — the mean speed over the traversal, not a mean of
          instantaneous speeds
        - ``path_length_m``: length of the executed path over the traversal, m
        - ``collision_fraction``: share of traversal time with ``in_collision``
          (each sample holds until the next), in [0, 1]
        - ``collision_rate_pct``: the same in percent
        - ``rmse_m``: root mean square of the closest-point distance of each
          state sample in the traversal to the centerline, m (NaN without one)
        - ``traversal_time_s``: duration of the window the measures cover, s
        - ``n_samples``: state samples in the traversal
        - ``complete``: the trial reached its target

    Notes
    -----
    Paper IV-B: "collision rate" is the share of traversal time during which
    the bounding volume intersects the facility; RMSE is the deviation of the
    executed path from the centerline. A trial without ``target_reached`` is
    flagged incomplete and its time and speed are left out (NaN), with a
    warning; collision rate and RMSE are still computed over what it did.
    """
    t0, t1, complete = traversal_window(log)
    t = log.state.t
    inside = (t >= t0) & (t <= t1)
    pos = log.state.position[inside]

    dur = _held_durations(t, t0, t1)
    total = float(dur.sum())
    frac = float(dur[log.state.in_collision].sum() / total) if total > 0 else float("nan")

    length = path_length(pos) if len(pos) else 0.0
    if complete:
        completion = t1 - t0
        speed = length / completion if completion > 0 else float("nan")
    else:
        logger.warning("%s: no target_reached: trial flagged incomplete, left out of "
                       "completion time and average speed", log.path)
        completion = speed = float("nan")

    ref = log.route["centerline"] if centerline is None else np.asarray(centerline, float)
    if len(ref) == 0:
        logger.warning("%s: no route centerline; RMSE is NaN", log.path)
        rmse = float("nan")
    elif len(pos) == 0:
        rmse = float("nan")
    else:
        d = distance_to_polyline(pos, ref)
        rmse = float(np.sqrt(np.mean(d**2)))

    return {
        "completion_time_s": float(completion),
        "average_speed_m_s": float(speed),
        "path_length_m": float(length),
        "collision_fraction": frac,
        "collision_rate_pct": 100.0 * frac,
        "rmse_m": rmse,
        "traversal_time_s": float(t1 - t0),
        "n_samples": int(inside.sum()),
        "complete": bool(complete),
    }
