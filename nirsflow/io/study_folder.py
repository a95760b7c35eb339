"""Discover the recordings, events and trial logs of a study folder.

The layout is BIDS where BIDS has a rule (fNIRS-BIDS for ``nirs/``), see
DESIGN.md, "The data a study leaves"::

    STUDY/
      rois.toml                                 the ROI map (unless the config names one)
      study.toml                                optional: [design] (factors and levels)
      dataset_description.json  participants.tsv  optional, not read
      sub-01/
        nirs/sub-01_task-teleop_nirs.snirf      one continuous session
        nirs/sub-01_task-teleop_events.tsv      onset, duration, trial_type, run
        beh/sub-01_task-teleop_run-01_beh.mcap  one MCAP log per trial (the simulator's
                                                JSON log, or a ROS 2 bag: a .mcap file
                                                or a rosbag2 folder ..._run-01_beh/)
      derivatives/                              never read here

``trial_type`` names a cell of the study's design
(:class:`nirsflow.config.DesignConfig`) by its levels in factor order, joined
by ``/``: for the paper's design ``MODALITY/DELAY`` (``exocentric/0.5``:
modality egocentric, haptic or exocentric; delay in seconds, one of the
design's delays). Rows typed ``baseline`` or ``rest`` are allowed and are not
conditions. ``run`` (an integer) links a trial to ``beh/..._run-RR_beh.mcap``.

The ROI map is ``STUDY/rois.toml`` unless the configuration names one
(``[roi] map``), read by :func:`nirsflow.roi.load_roi_map`: a ``[rois]`` table
of ROI name → source–detector pairs::

    [rois]
    APFC = ["S1_D1", "S2_D1"]
    LDLPFC = ["S3_D2"]
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..config._base import read_toml, validate_config
from ..config.design import PAPER_DESIGN, DesignConfig
from ..errors import UserError
from ..vocabulary import MODALITIES
from .events import read_events

logger = logging.getLogger(__name__)

__all__ = ["MODALITIES", "Participant", "Study", "discover_study", "parse_condition",
           "participant_label", "read_study_design", "read_study_events"]


NON_CONDITIONS = ("baseline", "rest")
"""``trial_type`` values that mark session phases, not conditions."""

_RUN = re.compile(r"_run-(\d+)_beh(?:\.mcap)?$")


def parse_condition(trial_type: str, design: DesignConfig = PAPER_DESIGN) -> tuple:
    """``"exocentric/0.5"`` → ``("exocentric", 0.5)``: the cell's level of each factor.

    Raises
    ------
    ValueError
        If a part is not a level of its factor or the number of parts is wrong.
    """
    return design.parse(trial_type)


@dataclass(frozen=True)
class Participant:
    """One participant's files.

    Attributes
    ----------
    id : str
        The BIDS folder name, e.g. ``"sub-01"``.
    snirf : Path
        The session's recording.
    events_path : Path
    events : pandas.DataFrame
        The condition trials: ``onset``, ``duration`` (s), ``trial_type``,
        one column per design factor (``modality``, ``delay`` for the
        paper's), ``run`` (int, or -1 if the file has no ``run`` column);
        baseline and rest rows removed.
    logs : dict of int to Path
        Trial log of each run found under ``beh/``.
    """

    id: str
    snirf: Path
    events_path: Path
    events: pd.DataFrame = field(repr=False)
    logs: dict[int, Path]


@dataclass(frozen=True)
class Study:
    """A study folder's participants, ROI map and design."""

    root: Path
    participants: tuple[Participant, ...]
    roi_map: dict[str, list[str]]
    roi_map_path: Path
    design: DesignConfig = PAPER_DESIGN


def read_study_design(root: str | os.PathLike) -> DesignConfig | None:
    """The ``[design]`` table of ``STUDY/study.toml``, or None if there is none.

    The simulator's ``study.toml`` has no ``[design]`` table (its study is the
    paper's design); a lab states its factors there or in the analysis config.
    """
    path = Path(root) / "study.toml"
    if not path.is_file():
        return None
    data = read_toml(path, what="study file")
    if "design" not in data:
        return None
    return validate_config(DesignConfig, data["design"], source=f"{path} [design]")


def read_study_events(path: str | os.PathLike, design: DesignConfig = PAPER_DESIGN
                      ) -> pd.DataFrame:
    """Read a study's ``events.tsv`` and parse its conditions (see module docstring)."""
    path = Path(path)
    ev = read_events(path)
    ev["trial_type"] = ev["trial_type"].astype(str).str.strip()
    ev = ev[~ev["trial_type"].str.lower().isin(NON_CONDITIONS)].reset_index(drop=True)
    try:
        parsed = [design.parse(tt) for tt in ev["trial_type"]]
    except ValueError as err:
        raise UserError(f"events file names an {err}", path=path,
                        hint=f"trial_type must be {design.grammar} with levels of "
                             f"{design.describe()} (or {' or '.join(NON_CONDITIONS)}); "
                             "other factors or levels go in [design] of the analysis config "
                             "or STUDY/study.toml") from None
    if not parsed:
        raise UserError("events file has no condition trials", path=path)
    if "run" in ev.columns:
        run = pd.to_numeric(ev["run"], errors="coerce")
        if run.isna().any() or (run != run.round()).any():
            raise UserError("events file has a non-integer run", path=path)
        run = run.astype(int)
    else:
        run = pd.Series(-1, index=ev.index)
    cells = {f.name: [p[i] for p in parsed] for i, f in enumerate(design.factors)}
    return pd.DataFrame({
        "onset": ev["onset"].astype(float), "duration": ev["duration"].astype(float),
        "trial_type": ev["trial_type"], **cells, "run": run,
    })


def _one(folder: Path, pattern: str, what: str) -> Path:
    found = sorted(folder.glob(pattern))
    if len(found) != 1:
        raise UserError(f"expected one {what} ({pattern}), found {len(found)}", path=folder,
                        hint="see docs/analysis.md for the study-folder layout")
    return found[0]


def participant_label(pid: str) -> str:
    """``sub-02`` → ``participant 02`` (the words a person reads); other ids as given."""
    return f"participant {pid[4:]}" if pid.startswith("sub-") else pid


def _participant(folder: Path, design: DesignConfig) -> Participant:
    nirs = folder / "nirs"
    if not nirs.is_dir():
        raise UserError("participant has no nirs/ folder", path=folder,
                        hint="see docs/analysis.md for the study-folder layout")
    snirf = _one(nirs, "*.snirf", "SNIRF recording")
    events_path = _one(nirs, "*_events.tsv", "events file")
    events = read_study_events(events_path, design)
    logs: dict[int, Path] = {}
    beh = folder / "beh"  # MCAP logs, or rosbag2 folders (ros2 bag record -s mcap)
    for p in sorted([*beh.glob("*_beh.mcap"), *(d for d in beh.glob("*_beh") if d.is_dir())]):
        m = _RUN.search(p.name)
        if m is None:
            logger.warning("%s: no _run-NN_ in the name; ignored", p)
            continue
        run = int(m.group(1))
        if run in logs:
            raise UserError(f"two trial logs for run {run}", path=folder / "beh")
        logs[run] = p
    runs = set(events["run"])
    if logs and runs == {-1}:
        raise UserError("events file has no run column to match the trial logs",
                        path=events_path, hint="add a run column (integer, as in _run-NN_)")
    missing = sorted(r for r in runs - set(logs) if r >= 0)
    if missing:
        logger.warning("%s (%s): no trial log for run(s) %s; their behaviour is missing",
                       participant_label(folder.name), folder.name, ", ".join(map(str, missing)))
    extra = sorted(set(logs) - runs)
    if extra:
        logger.warning("%s (%s): trial log(s) for run(s) %s not in the events file; ignored",
                       participant_label(folder.name), folder.name, ", ".join(map(str, extra)))
        logs = {r: p for r, p in logs.items() if r in runs}
    return Participant(id=folder.name, snirf=snirf, events_path=events_path, events=events,
                       logs=logs)


def discover_study(path: str | os.PathLike, *, roi_map: str | os.PathLike | None = None,
                   design: DesignConfig | None = None) -> Study:
    """Find every participant's recording, events and trial logs.

    Parameters
    ----------
    path : str or PathLike
        The study folder.
    roi_map : str or PathLike, optional
        ROI map TOML; default ``STUDY/rois.toml``.
    design : DesignConfig, optional
        The factors and levels ``trial_type`` names; default the ``[design]``
        of ``STUDY/study.toml`` if it has one, else the paper's 3 × 4.

    Returns
    -------
    Study
        Participants in the order of their folder names.

    Raises
    ------
    UserError
        No folder, no ``sub-*`` participant, a participant without exactly one
        SNIRF and one events file, an events file naming an unknown condition,
        or a missing/invalid ROI map.
    """
    root = Path(path)
    if not root.is_dir():
        raise UserError("study folder not found", path=root, hint="check the path")
    folders = sorted(p for p in root.glob("sub-*") if p.is_dir())
    if not folders:
        raise UserError("no participants (sub-* folders) in the study folder", path=root,
                        hint="see docs/analysis.md for the study-folder layout")
    if design is None:
        design = read_study_design(root) or PAPER_DESIGN
    participants = tuple(_participant(f, design) for f in folders)
    from ..roi import load_roi_map

    roi_path = Path(roi_map) if roi_map is not None else root / "rois.toml"
    if not roi_path.is_file():
        raise UserError("ROI map not found", path=roi_path,
                        hint="write rois.toml in the study folder or set [roi] map in the config")
    return Study(root=root, participants=participants, roi_map=load_roi_map(roi_path),
                 roi_map_path=roi_path, design=design)
