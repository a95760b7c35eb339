"""Input and output: recordings, events, trial logs, study folders, atomic writers.

Public names are re-exported lazily from the modules that define them, so that
importing ``nirsflow.io`` stays cheap:

- :mod:`nirsflow.io.raw` — ``read_raw`` (SNIRF, NIRx folders, BIDS ``nirs/`` paths)
- :mod:`nirsflow.io.events` — ``read_events``, ``write_events`` (BIDS events.tsv)
- :mod:`nirsflow.io.schemas` — the MCAP JSON schemas shared with the simulator
- :mod:`nirsflow.io.trial_log` — ``read_trial_log``, ``TrialLog``, ``iter_trial_images``
  (the writer is the simulator's: ``sim.trial_log_writer``)
- :mod:`nirsflow.io.study_folder` — ``discover_study``
"""

from __future__ import annotations

import importlib

from ._atomic import atomic_dir, atomic_path, atomic_write_bytes, atomic_write_text

_LAZY = {
    "read_raw": "raw",
    "read_events": "events",
    "write_events": "events",
    "iter_trial_images": "trial_log",
    "TrialLog": "trial_log",
    "read_trial_log": "trial_log",
    "discover_study": "study_folder",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "atomic_dir",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    *_LAZY,
]
