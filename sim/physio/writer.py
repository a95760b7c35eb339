"""Write a simulated session as a lab would: SNIRF + BIDS events, and the ground truth.

- ``nirs/<sub>_task-teleop_nirs.snirf``: raw CW intensity through
  ``mne_nirs.io.write_raw_snirf`` (SNIRF 1.1; MNE's ``read_raw_snirf`` reads
  it back), trials as SNIRF stims;
- ``nirs/<sub>_task-teleop_events.tsv``: ``onset, duration, trial_type, run,
  modality, delay_s`` (fNIRS-BIDS);
- ``derivatives/groundtruth/<sub>_recruitment.tsv`` and ``<sub>_physio.json``:
  the true per-trial × ROI recruitment and the participant's parameters.

Every file is written to a temporary sibling and renamed
(:mod:`nirsflow.io._atomic`); the same session gives the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
from mne_nirs.io import write_raw_snirf

from nirsflow.io import atomic_path, atomic_write_text

from .session import Session

TASK = "teleop"


def events_tsv(events: pd.DataFrame) -> str:
    """The events table as BIDS TSV text (``n/a`` for missing values)."""
    return events.to_csv(sep="\t", index=False, na_rep="n/a", lineterminator="\n")


def nirs_paths(folder: Path, participant_id: str) -> tuple[Path, Path]:
    """(SNIRF, events.tsv) paths of a participant inside a study ``folder`` or a ``sub-XX`` folder."""
    nirs = Path(folder) / "nirs"
    stem = f"{participant_id}_task-{TASK}"
    return nirs / f"{stem}_nirs.snirf", nirs / f"{stem}_events.tsv"


def write_session(session: Session, subject_folder: Path) -> tuple[Path, Path]:
    """Write the SNIRF and events.tsv of ``session`` under ``subject_folder/nirs/``.

    Returns
    -------
    (snirf_path, events_path)
    """
    pid = session.params["participant_id"]
    snirf, events = nirs_paths(subject_folder, pid)
    with atomic_path(snirf) as tmp:
        write_raw_snirf(session.raw, str(tmp))
    atomic_write_text(events, events_tsv(session.events))
    return snirf, events


def groundtruth_paths(study_folder: Path, participant_id: str) -> tuple[Path, Path]:
    """(recruitment TSV, physio JSON) of a participant under ``derivatives/groundtruth``."""
    gt = Path(study_folder) / "derivatives" / "groundtruth"
    return gt / f"{participant_id}_recruitment.tsv", gt / f"{participant_id}_physio.json"


def write_groundtruth(session: Session, study_folder: Path) -> tuple[Path, Path]:
    """Write the session's true recruitment (TSV) and parameters (JSON)."""
    pid = session.params["participant_id"]
    tsv, js = groundtruth_paths(study_folder, pid)
    atomic_write_text(tsv, session.truth.to_csv(sep="\t", index=False, lineterminator="\n",
                                                float_format="%.6g"))
    atomic_write_text(js, json.dumps(session.params, indent=1, sort_keys=True) + "\n")
    return tsv, js
