"""Behavioural outcome of one trial, measured from its closed-loop record (paper IV-B).

The definitions follow the paper: *RMSE* — root-mean-square distance of the
executed path from the route's centerline; *collision rate* — share of the
traversal time during which the vehicle's bounding volume intersects the
facility; *completion time* — from the start to the arrival in the target
zone. The counts are this project's, defined below.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .operator.centerline import Centerline

__all__ = ["TrialSummary", "count_corrections", "count_episodes", "summarise"]


@dataclass(frozen=True)
class TrialSummary:
    """What one trial measured.

    Attributes
    ----------
    complete : bool
        The vehicle reached the target zone.
    timed_out : bool
        The trial hit its timeout first.
    completion_time_s : float or None
        Start → target arrival, s (None when not complete).
    duration_s : float
        Simulated length of the trial, s.
    collision_rate_pct : float
        Percentage of the 90 Hz samples with the vehicle in contact.
    rmse_m : float
        RMS distance of the sampled positions from the centerline, m.
    n_collisions : int
        Contact episodes; contacts less than 0.25 s apart count as one.
    n_near_misses : int
        Episodes with the clearance below the near-miss distance that
        contain no contact.
    n_corrections : int
        Reversals of the issued sway or yaw command (each axis counted once
        its command crosses from beyond +0.1 to beyond −0.1 or back).
    mean_clearance_m : float
        Mean of the finite minimum clearances, m (NaN if none is finite).
    """

    complete: bool
    timed_out: bool
    completion_time_s: float | None
    duration_s: float
    collision_rate_pct: float
    rmse_m: float
    n_collisions: int
    n_near_misses: int
    n_corrections: int
    mean_clearance_m: float

    def as_dict(self) -> dict:
        """A plain dict (column names are API)."""
        return asdict(self)

    def one_line(self) -> str:
        """``time 102.4 s, collision rate 0.02 %, RMSE 0.21 m`` (or ``timed out after ...``)."""
        head = (
            f"time {self.completion_time_s:.1f} s"
            if self.complete
            else f"timed out after {self.duration_s:.1f} s"
        )
        return (
            f"{head}, collision rate {self.collision_rate_pct:.2f} %, RMSE {self.rmse_m:.3f} m, "
            f"{self.n_collisions} collisions, mean clearance {self.mean_clearance_m:.2f} m"
        )


def count_episodes(flag: np.ndarray, *, merge_gap: int = 0) -> int:
    """Number of runs of True in a boolean series.

    Runs separated by at most ``merge_gap`` False samples count as one (a
    grazing contact that flickers is one collision).
    """
    f = np.asarray(flag, dtype=bool)
    if not f.any():
        return 0
    edges = np.flatnonzero(np.diff(np.r_[0, f.astype(np.int8), 0]))
    starts, stops = edges[::2], edges[1::2]
    gaps = starts[1:] - stops[:-1]
    return 1 + int(np.count_nonzero(gaps > merge_gap))


def count_near_misses(clearance: np.ndarray, in_collision: np.ndarray, *, near_m: float) -> int:
    """Episodes of clearance < ``near_m`` that contain no contact."""
    close = np.asarray(clearance, float) < near_m
    contact = np.asarray(in_collision, bool)
    episode = close | contact
    if not episode.any():
        return 0
    edges = np.flatnonzero(np.diff(np.r_[0, episode.astype(np.int8), 0]))
    starts, stops = edges[::2], edges[1::2]
    return int(sum(not contact[a:b].any() and close[a:b].any() for a, b in zip(starts, stops)))


def count_corrections(commands: np.ndarray, *, threshold: float = 0.1) -> int:
    """Reversals of each column of ``commands`` (n, k) with hysteresis ±``threshold``."""
    c = np.asarray(commands, float)
    total = 0
    for col in c.T:
        sign = np.where(col > threshold, 1, np.where(col < -threshold, -1, 0))
        sign = sign[sign != 0]
        total += int(np.count_nonzero(sign[1:] != sign[:-1]))
    return total


def summarise(
    *,
    positions: np.ndarray,
    in_collision: np.ndarray,
    min_clearance: np.ndarray,
    issued: np.ndarray,
    centerline: Centerline,
    complete: bool,
    timed_out: bool,
    completion_time_s: float | None,
    duration_s: float,
    near_miss_m: float,
    sample_hz: float = 90.0,
) -> TrialSummary:
    """Compute a :class:`TrialSummary` from a trial's sampled record.

    Parameters
    ----------
    positions : ndarray of shape (n, 3)
        Vehicle positions at the logging rate, m.
    in_collision : ndarray of shape (n,)
    min_clearance : ndarray of shape (n,)
        m (inf: nothing within range).
    issued : ndarray of shape (m, 4)
        Commands as issued (surge, sway, heave, yaw), one row per operator tick.
    centerline : Centerline
    near_miss_m : float
        Clearance below which a contact-free moment counts as a near miss, m.
    sample_hz : float, default=90.0
        Rate of the sampled record, Hz.
    """
    pos = np.asarray(positions, float).reshape(-1, 3)
    contact = np.asarray(in_collision, bool)
    clear = np.asarray(min_clearance, float)
    dist = centerline.distance(pos) if len(pos) else np.zeros(0)
    finite = clear[np.isfinite(clear)]
    return TrialSummary(
        complete=bool(complete),
        timed_out=bool(timed_out),
        completion_time_s=None if completion_time_s is None else float(completion_time_s),
        duration_s=float(duration_s),
        collision_rate_pct=float(100.0 * contact.mean()) if contact.size else 0.0,
        rmse_m=float(np.sqrt(np.mean(dist**2))) if dist.size else float("nan"),
        n_collisions=count_episodes(contact, merge_gap=int(round(0.25 * sample_hz))),
        n_near_misses=count_near_misses(clear, contact, near_m=near_miss_m),
        n_corrections=count_corrections(np.asarray(issued, float).reshape(-1, 4)[:, [1, 3]]),
        mean_clearance_m=float(finite.mean()) if finite.size else float("nan"),
    )
