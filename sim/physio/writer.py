"""Write a simulated session as a lab would: SNIRF + BIDS events, and the ground truth.

- ``nirs/<sub>_task-teleop_nirs.snirf``: raw CW intensity through
  ``mne_nirs.io.write_raw_snirf`` (SNIRF 1.1; MNE's ``read_raw_snirf`` reads
  it back), trials as SNIRF stims;
- ``nirs/<sub>_task-teleop_events.tsv``: ``onset, duration, trial_type, run,
  modality, delay_s`` (fNIRS-BIDS), with its ``_events.json`` data dictionary;
- the fNIRS-BIDS sidecars of the recording (BIDS 1.9, "Near-Infrared
  Spectroscopy"): ``_nirs.json`` (the REQUIRED TaskName, SamplingFrequency,
  NIRSChannelCount, NIRSSourceOptodeCount, NIRSDetectorOptodeCount, and
  recommended keys), ``_channels.tsv`` (one row per source–detector–wavelength
  channel, type ``NIRSCWAMPLITUDE``), ``<sub>_optodes.tsv`` and ``<sub>_coordsystem.json``
  (optode positions in MNE's head frame, m); the study folder passes the BIDS
  validator (``tests/test_bids_validation.py``);
- ``derivatives/groundtruth/<sub>_recruitment.tsv`` and ``<sub>_physio.json``:
  the true per-trial × ROI recruitment and the participant's parameters.

Every file is written to a temporary sibling and renamed
(:mod:`nirsflow.io._atomic`); the same session gives the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path

import mne
import numpy as np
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
    write_bids_sidecars(session.raw, snirf)
    return snirf, events


BIDSIGNORE = "study.toml\nrois.toml\n*_beh.mcap\n*_beh/\n"
"""The study folder's ``.bidsignore``: files BIDS has no rule for (the study config, the
ROI map, the MCAP trial logs — BIDS ``beh/`` holds only TSV/JSON), so the validator skips
them (BIDS 1.9, "Common principles: .bidsignore")."""

PARTICIPANTS_JSON = {
    "participant_id": {"Description": "Simulated participant"},
    "latin_square_row": {"Description": "Row of the balanced Latin square (Williams 1949) "
                                        "giving the condition order"},
    "condition_order": {"Description": "Conditions (MODALITY/DELAY) in the order performed"},
}
"""The data dictionary of ``participants.tsv``."""

SHORT_CHANNEL_MAX_M = 0.015
"""Pairs closer than this are short channels (Brigadoi & Cooper 2015: ~8 mm)."""

_EVENT_COLUMNS = {
    "onset": {"Description": "Trial start on the session clock", "Units": "s"},
    "duration": {"Description": "Trial duration (start to target or timeout)", "Units": "s"},
    "trial_type": {"Description": "Condition as MODALITY/DELAY (delay in seconds)"},
    "run": {"Description": "Trial number; links the trial to beh/*_run-NN_beh.mcap"},
    "modality": {"Description": "Assistance modality",
                 "Levels": {"egocentric": "first-person camera only",
                            "haptic": "egocentric view with torso vibrotactile cues",
                            "exocentric": "DAVS third-person viewpoint"}},
    "delay_s": {"Description": "One-way communication delay of the trial", "Units": "s"},
}


def _optodes(raw: mne.io.BaseRaw) -> pd.DataFrame:
    """One row per source and detector: name, type, x, y, z (m, head frame)."""
    rows: dict[str, tuple[str, np.ndarray]] = {}
    for ch in raw.info["chs"]:
        src, det = ch["ch_name"].split()[0].split("_")
        rows.setdefault(src, ("source", ch["loc"][3:6]))
        rows.setdefault(det, ("detector", ch["loc"][6:9]))
    key = sorted(rows, key=lambda n: (n[0] != "S", int(n[1:])))
    return pd.DataFrame({"name": key, "type": [rows[n][0] for n in key],
                         "x": [rows[n][1][0] for n in key], "y": [rows[n][1][1] for n in key],
                         "z": [rows[n][1][2] for n in key]})


def write_bids_sidecars(raw: mne.io.BaseRaw, snirf: Path) -> list[Path]:
    """Write the fNIRS-BIDS sidecars of ``snirf`` (``_nirs.json``, ``_channels.tsv``,
    ``_optodes.tsv``, ``_coordsystem.json``) from the recording it holds.

    Returns the paths written.
    """
    snirf = Path(snirf)
    stem = snirf.name.removesuffix("_nirs.snirf")
    folder = snirf.parent
    names = [ch.split()[0] for ch in raw.ch_names]
    wavelengths = [int(round(float(ch.split()[1]))) for ch in raw.ch_names]
    dist = mne.preprocessing.nirs.source_detector_distances(raw.info)
    optodes = _optodes(raw)
    sidecar = {
        "TaskName": TASK,
        "TaskDescription": "ROV teleoperation through a cluttered flooded facility under "
                           "a communication delay (simulated)",
        "SamplingFrequency": float(raw.info["sfreq"]),
        "NIRSChannelCount": len(raw.ch_names),
        "NIRSSourceOptodeCount": int((optodes["type"] == "source").sum()),
        "NIRSDetectorOptodeCount": int((optodes["type"] == "detector").sum()),
        "ShortChannelCount": int((dist < SHORT_CHANNEL_MAX_M).sum()),
        "RecordingDuration": float(raw.times[-1] + 1.0 / raw.info["sfreq"]),
        "PowerLineFrequency": "n/a",
        "Manufacturer": "n/a (simulated: nirsflow sim.physio)",
        "SoftwareVersions": f"mne {mne.__version__}",
        "SourceType": "LED",
        "RecordingType": "continuous",
        "NIRSPlacementScheme": "prefrontal cortex (APFC, LDLPFC, RDLPFC)",
        "CapManufacturer": "n/a",
        "CapManufacturersModelName": "n/a",
        "HardwareFilters": "n/a",
    }
    channels = pd.DataFrame({
        "name": raw.ch_names, "type": "NIRSCWAMPLITUDE",
        "source": [n.split("_")[0] for n in names], "detector": [n.split("_")[1] for n in names],
        "wavelength_nominal": wavelengths, "units": "V",
        "short_channel": np.where(dist < SHORT_CHANNEL_MAX_M, "true", "false"),
    })
    coordsystem = {
        "NIRSCoordinateSystem": "Other",
        "NIRSCoordinateUnits": "m",
        "NIRSCoordinateSystemDescription": "MNE head frame (RAS; origin between the "
                                           "preauricular points, +x towards RPA, +y towards "
                                           "the nasion)",
    }
    sub = stem.split("_task-")[0]  # optodes and coordsystem take no task entity
    paths = [folder / f"{stem}_nirs.json", folder / f"{stem}_channels.tsv",
             folder / f"{sub}_optodes.tsv", folder / f"{stem}_events.json",
             folder / f"{sub}_coordsystem.json"]
    atomic_write_text(paths[0], json.dumps(sidecar, indent=2) + "\n")
    atomic_write_text(paths[1], events_tsv(channels))
    atomic_write_text(paths[2], optodes.to_csv(sep="\t", index=False, lineterminator="\n",
                                               float_format="%.6f"))
    atomic_write_text(paths[3], json.dumps(_EVENT_COLUMNS, indent=2) + "\n")
    atomic_write_text(paths[4], json.dumps(coordsystem, indent=2) + "\n")
    return paths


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
