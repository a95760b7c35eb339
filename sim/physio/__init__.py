"""Synthetic participants: the fNIRS recording a participant's session would give.

- :mod:`.config` — ``PhysioConfig`` (the study TOML's ``[physio]``)
- :mod:`.montage` — 16 × 15 prefrontal montage, 8 short channels, ROI map
- :mod:`.workload` — demand → recruitment with a capacity (inverted U)
- :mod:`.hemodynamics` — canonical HRF, HbO/HbR block responses
- :mod:`.noise` — cardiac, respiration, Mayer, drift, superficial signal
- :mod:`.artifacts` — motion spikes and baseline shifts
- :mod:`.intensity` — inverse MBLL, poor coupling, raw intensity
- :mod:`.session` — ``simulate_session``: one continuous session
- :mod:`.writer` — SNIRF + events.tsv + ground truth

See ``docs/simulator-physio.md``.
"""

from .config import PhysioConfig
from .montage import Montage, make_info, make_montage, roi_map, roi_toml
from .session import Session, TrialRecord, condition_label, simulate_session
from .writer import write_groundtruth, write_session

__all__ = [
    "Montage",
    "PhysioConfig",
    "Session",
    "TrialRecord",
    "condition_label",
    "make_info",
    "make_montage",
    "roi_map",
    "roi_toml",
    "simulate_session",
    "write_groundtruth",
    "write_session",
]
