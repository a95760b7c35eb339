"""Bring a device's fNIRS recording into a study folder, aligned to the session (issue 15, point 4).

``nirsflow import-nirs RECORDING --study DIR --participant 07``:

1. **The session's trials** come from ``sub-07/nirs/sub-07_task-teleop_events.tsv``
   as ``run-session`` wrote it (onsets on the session clock — the MCAP logs'
   clock); after an import the file keeps them in a ``session_onset`` column, so
   a second import reads the same numbers.
2. **The recording's marks** are its annotations (SNIRF ``stim`` groups, NIRx
   triggers, read by MNE through :func:`nirsflow.io.raw.read_raw`): a trial
   start is a mark named ``1`` (the LSL trigger code of ``trial_start`` on the
   ``nirsflow-triggers`` stream) or ``trial_start`` (the string stream's tag).
3. **Alignment**: one offset ``recording = session + offset``. Each trial-start
   mark, paired with the first trial, proposes an offset; the offset that puts a
   mark within ``tolerance`` of every trial's onset is taken (extra marks —
   the practice, aborted attempts — are allowed), then refined as the mean of
   the matched pairs. No trial-start marks, a trial with no mark, or marks
   whose spacing does not match the session's beyond ``tolerance`` are errors
   naming the recording and the run.
4. **Output**: the recording as ``sub-07/nirs/sub-07_task-teleop_nirs.snirf``
   (copied; a NIRx folder converted with MNE-NIRS's SNIRF writer) and
   ``events.tsv`` with onsets on the recording's clock, both written to a
   temporary name and renamed; an existing SNIRF is replaced only with
   ``force``.

nirsflow side only: no simulator imports.
"""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import UserError
from ._atomic import atomic_path, atomic_write_text

__all__ = ["TRIAL_START_MARKS", "Alignment", "align_marks", "import_nirs"]

logger = logging.getLogger(__name__)

TRIAL_START_MARKS = ("1", "trial_start", "1.0")
"""Annotation names taken as trial-start marks (LSL trigger code 1, or the tag's name)."""

TASK = "teleop"


@dataclass(frozen=True)
class Alignment:
    """``recording_s = session_s + offset_s``, and how well the marks agree."""

    offset_s: float
    residual_max_s: float
    matched: int
    marks: int


def align_marks(session_onsets: np.ndarray, marks: np.ndarray, *, tolerance_s: float,
                source: str | os.PathLike = "recording", runs=None) -> Alignment:
    """The offset that maps the session's trial onsets onto trial-start marks (see module docstring)."""
    onsets = np.asarray(session_onsets, float)
    marks = np.sort(np.asarray(marks, float))
    runs = list(range(1, len(onsets) + 1)) if runs is None else list(runs)
    if marks.size == 0:
        raise UserError("the recording has no trial-start markers (trigger 1 / trial_start)",
                        path=source, hint="record the nirsflow-triggers LSL stream with the device "
                        "(or its trigger input), then import again")
    if onsets.size == 0:
        raise UserError("the session has no finished trials to align", path=source)
    best = None
    for m in marks:
        offset = m - onsets[0]
        nearest = np.abs(marks[None, :] - (onsets[:, None] + offset)).min(axis=1)
        n_ok = int((nearest <= tolerance_s).sum())
        if best is None or n_ok > best[0] or (n_ok == best[0] and nearest.max() < best[2]):
            best = (n_ok, offset, nearest.max(), nearest)
    n_ok, offset, _, nearest = best
    if n_ok < onsets.size:
        bad = [runs[i] for i in np.flatnonzero(nearest > tolerance_s)]
        if n_ok <= 1:
            raise UserError(f"the recording's trial-start markers do not match the session's trials "
                            f"({marks.size} markers, {onsets.size} trials; no common offset)",
                            path=source, hint="check that this recording is this participant's "
                            "session, and that the trigger stream was recorded throughout")
        raise UserError(f"no trial-start marker for run(s) {', '.join(map(str, bad))} "
                        f"(markers disagree with the session by more than {1e3 * tolerance_s:.0f} ms)",
                        path=source, hint="the recording may have stopped or dropped triggers; "
                        "check the device's trigger log")
    idx = np.abs(marks[None, :] - (onsets[:, None] + offset)).argmin(axis=1)
    offset = float(np.mean(marks[idx] - onsets))
    resid = np.abs(marks[idx] - (onsets + offset))
    return Alignment(offset_s=offset, residual_max_s=float(resid.max()), matched=int(onsets.size),
                     marks=int(marks.size))


def _session_events(events_path: Path) -> pd.DataFrame:
    if not events_path.is_file():
        raise UserError("the participant has no session events", path=events_path,
                        hint="run run-session for this participant first")
    ev = pd.read_csv(events_path, sep="\t", na_values=["n/a"])
    need = {"onset", "duration", "trial_type", "run"}
    if not need <= set(ev.columns):
        raise UserError(f"events file lacks {sorted(need - set(ev.columns))}", path=events_path)
    if "session_onset" in ev.columns:
        ev["onset"] = ev["session_onset"]
    ev = ev.drop(columns=["session_onset"], errors="ignore")
    trials = ev[~ev["trial_type"].astype(str).str.lower().isin(("baseline", "rest"))]
    return trials.reset_index(drop=True)


def _trial_start_marks(raw) -> np.ndarray:
    ann = raw.annotations
    keep = [str(d).strip() in TRIAL_START_MARKS for d in ann.description]
    # annotation onsets are seconds from the recording's first sample
    return np.asarray(ann.onset, float)[np.asarray(keep, bool)]


def import_nirs(recording: str | os.PathLike, study: str | os.PathLike, participant: int, *,
                tolerance_s: float | None = None, force: bool = False) -> tuple[Path, Path, Alignment]:
    """Place ``recording`` into ``study`` for ``participant`` (1-based) and align its events.

    Returns (snirf path, events path, alignment).
    """
    from .raw import read_raw

    recording, study = Path(recording), Path(study)
    if not recording.exists():
        raise UserError("recording not found", path=recording)
    pid = f"sub-{int(participant):02d}"
    sub = study / pid
    if not sub.is_dir():
        raise UserError(f"the study folder has no {pid}", path=study,
                        hint="run run-session for this participant first, or check --participant")
    nirs = sub / "nirs"
    snirf = nirs / f"{pid}_task-{TASK}_nirs.snirf"
    events_path = nirs / f"{pid}_task-{TASK}_events.tsv"
    if snirf.exists() and not force:
        raise UserError("the participant already has a recording", path=snirf,
                        hint="give --force to replace it")
    if snirf.exists() and snirf.resolve() == recording.resolve():
        raise UserError("the recording is already the study's file", path=recording)
    trials = _session_events(events_path)
    raw = read_raw(recording)
    tol = max(0.02, 1.0 / float(raw.info["sfreq"])) if tolerance_s is None else float(tolerance_s)
    marks = _trial_start_marks(raw)
    onsets = trials["onset"].to_numpy(float)
    alignment = align_marks(onsets, marks, tolerance_s=tol, source=recording,
                            runs=trials["run"].tolist())
    duration = raw.n_times / float(raw.info["sfreq"])
    last = float((onsets + trials["duration"].to_numpy(float)).max() + alignment.offset_s)
    if alignment.offset_s + onsets.min() < 0 or last > duration + tol:
        raise UserError(f"the session's trials fall outside the recording ({duration:.1f} s)",
                        path=recording, hint="the recording must span the whole session")
    out = trials.copy()
    out["session_onset"] = out["onset"]
    out["onset"] = (out["onset"] + alignment.offset_s).round(4)
    with atomic_path(snirf) as tmp:
        if recording.is_dir():  # a NIRx folder: converted
            from mne_nirs.io import write_raw_snirf

            write_raw_snirf(raw, str(tmp))
        else:
            shutil.copyfile(recording, tmp)
    atomic_write_text(events_path, out.to_csv(sep="\t", index=False, na_rep="n/a", lineterminator="\n"))
    logger.info("%s: %d trials aligned, offset %.4f s, worst residual %.1f ms (%d markers)",
                pid, alignment.matched, alignment.offset_s, 1e3 * alignment.residual_max_s,
                alignment.marks)
    return snirf, events_path, alignment
