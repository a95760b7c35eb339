"""The study protocol and its runner (paper IV-A, IV-B).

A study is N participants × the 3 modalities × 4 delays, each participant
doing the 12 conditions in one continuous fNIRS session:

    [baseline fixation, trial, rest] × 12, the last rest shortened to ``end_rest_s``

in the order of a balanced Latin square (Williams 1949: each condition
appears once in every position and follows every other condition once
across 12 rows; participant p takes row (p − 1) mod 12 — with 30
participants rows 1-6 are used three times and 7-12 twice, as in any
30-person study of 12 conditions). Each trial runs in the closed loop
(``sim.trial.run_trial``) on the session clock, so a trial's onset depends on
the durations of the trials before it: the trials of one participant run in
order, participants run in parallel (``concurrent.futures`` or a Dask cluster).

Output (DESIGN.md, "The data a study leaves")::

    OUT/dataset_description.json  participants.tsv  study.toml  rois.toml
    OUT/sub-XX/nirs/sub-XX_task-teleop_nirs.snirf, sub-XX_task-teleop_events.tsv
    OUT/sub-XX/beh/sub-XX_task-teleop_run-RR_beh.mcap
    OUT/derivatives/groundtruth/  sub-XX_recruitment.tsv, sub-XX_physio.json,
                                  sub-XX_trials.tsv, recruitment.tsv, trials.tsv

Resumable: a participant's ground truth is written first, then its
``sub-XX`` folder is built aside and renamed into place, so ``sub-XX``
exists only once complete; a rerun skips complete participants and redoes
the rest, which gives the same bytes as an uninterrupted run.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, Literal

import pandas as pd
import tomli_w
from pydantic import Field, model_validator
from tqdm.auto import tqdm

from nirsflow.config import StrictModel, load_toml
from nirsflow.errors import UserError
from nirsflow.io import atomic_dir, atomic_write_text

from .physio.config import MODALITIES, PhysioConfig
from .physio.montage import make_montage, roi_map, roi_toml
from .physio.session import TrialRecord, condition_label, simulate_session
from .physio.writer import TASK, groundtruth_paths, write_groundtruth, write_session
from .trial_config import TrialConfig

logger = logging.getLogger(__name__)

TrialRunner = Callable[..., Any]


class DesignConfig(StrictModel):
    """``[study]``: who does what, in which order."""

    name: str = "study"
    seed: int = Field(2026, ge=0)
    participants: int = Field(30, ge=1, le=999)
    modalities: tuple[str, ...] = MODALITIES
    delays_s: tuple[float, ...] = (0.0, 0.2, 0.5, 1.0)
    order: Literal["balanced-latin-square", "fixed"] = "balanced-latin-square"


class ProtocolConfig(StrictModel):
    """``[protocol]``: the session around the trials (paper IV-B), seconds."""

    baseline_s: float = Field(30.0, ge=0.0)
    rest_s: float = Field(120.0, ge=0.0)
    end_rest_s: float = Field(30.0, ge=0.0)


class StudyConfig(StrictModel):
    """A whole study TOML: ``[study]``, ``[protocol]``, ``[trial]``, ``[physio]``.

    ``[trial]`` is the trial simulator's own :class:`sim.trial_config.TrialConfig`.
    """

    study: DesignConfig = DesignConfig()
    protocol: ProtocolConfig = ProtocolConfig()
    trial: TrialConfig = TrialConfig()
    physio: PhysioConfig = PhysioConfig()

    @model_validator(mode="after")
    def _modalities_known(self) -> StudyConfig:
        missing = set(self.study.modalities) - set(self.physio.workload.spatial_load_per_s)
        if missing:
            raise ValueError(f"physio.workload.spatial_load_per_s lacks {sorted(missing)}")
        return self


def load_study(path: str | os.PathLike) -> StudyConfig:
    """Read and validate a study TOML (one-line :class:`UserError` on bad input)."""
    return load_toml(path, StudyConfig)


def conditions(design: DesignConfig) -> list[tuple[str, float]]:
    """The design's conditions, modality-major: [(egocentric, 0.0), (egocentric, 0.2), …]."""
    return [(m, d) for m in design.modalities for d in design.delays_s]


def balanced_latin_square(n: int) -> list[list[int]]:
    """Williams' balanced Latin square: n rows (n even) or 2n rows (n odd) of 0…n−1.

    Row 0 is 0, 1, n−1, 2, n−2, …; row i adds i modulo n. For odd n the
    mirrored rows are appended so that first-order carry-over is balanced.
    """
    first = [0]
    lo, hi = 1, n - 1
    while len(first) < n:
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    rows = [[(c + i) % n for c in first] for i in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


def participant_order(design: DesignConfig, index: int) -> list[tuple[str, float]]:
    """Conditions of participant ``index`` (1-based) in session order."""
    conds = conditions(design)
    if design.order == "fixed":
        return conds
    rows = balanced_latin_square(len(conds))
    return [conds[c] for c in rows[(index - 1) % len(rows)]]


def participant_id(index: int) -> str:
    return f"sub-{index:02d}"


def _default_runner() -> TrialRunner:
    from sim.trial import run_trial

    return run_trial


def _summary_dict(summary: Any) -> dict:
    if is_dataclass(summary):
        return asdict(summary)
    if hasattr(summary, "model_dump"):
        return summary.model_dump()
    return dict(vars(summary))


def simulate_participant(
    config: StudyConfig, out: Path, index: int, trial_runner: TrialRunner | None = None
) -> str:
    """Run one participant's session: 12 trials in order, then the fNIRS recording.

    Writes the ground truth under ``out/derivatives/groundtruth`` and then the
    ``out/sub-XX`` folder, atomically. Returns the participant id.
    """
    from sim.trial import TrialSpec

    runner = trial_runner or _default_runner()
    pid = participant_id(index)
    out = Path(out)
    _remove_stale(out, pid)
    proto = config.protocol
    records: list[TrialRecord] = []
    summaries = []
    with atomic_dir(out / pid) as sub:
        clock = 0.0
        for run, (modality, delay) in enumerate(participant_order(config.study, index), start=1):
            clock += proto.baseline_s
            spec = TrialSpec(
                participant=f"{index:02d}", participant_index=index, run=run,
                modality=modality, delay_s=delay, study_seed=config.study.seed,
                session_onset_s=clock,
            )
            beh = sub / "beh" / f"{pid}_task-{TASK}_run-{run:02d}_beh.mcap"
            beh.parent.mkdir(parents=True, exist_ok=True)
            summary = runner(spec, config=config.trial, out=beh, progress=False)
            s = _summary_dict(summary)
            records.append(TrialRecord(
                run=run, modality=modality, delay_s=delay, onset_s=clock,
                duration_s=float(s["duration_s"]), n_corrections=int(s.get("n_corrections", 0)),
                n_near_misses=int(s.get("n_near_misses", 0)),
                n_collisions=int(s.get("n_collisions", 0)),
                collision_rate_pct=float(s.get("collision_rate_pct", 0.0)),
            ))
            summaries.append({"participant_id": pid, "run": run,
                              "trial_type": condition_label(modality, delay),
                              "onset_s": clock, **s})
            clock += float(s["duration_s"]) + proto.rest_s
        duration = clock - proto.rest_s + proto.end_rest_s
        session = simulate_session(
            records, duration_s=duration, participant_index=index,
            study_seed=config.study.seed, config=config.physio, participant_id=pid,
        )
        write_groundtruth(session, out)
        trials_tsv = out / "derivatives" / "groundtruth" / f"{pid}_trials.tsv"
        atomic_write_text(trials_tsv, _tsv(pd.DataFrame(summaries)))
        write_session(session, sub)
    return pid


def _tsv(df: pd.DataFrame) -> str:
    return df.to_csv(sep="\t", index=False, na_rep="n/a", lineterminator="\n",
                     float_format="%.6g")


def _remove_stale(out: Path, pid: str) -> None:
    """Remove temporary folders a killed run left for ``pid`` (``.sub-XX.*``)."""
    for stale in out.glob(f".{pid}.*"):
        shutil.rmtree(stale, ignore_errors=True)


def is_complete(out: Path, index: int) -> bool:
    """Whether participant ``index``'s outputs are all in ``out``."""
    pid = participant_id(index)
    tsv, js = groundtruth_paths(out, pid)
    trials = tsv.parent / f"{pid}_trials.tsv"
    return (out / pid).is_dir() and tsv.is_file() and js.is_file() and trials.is_file()


def _selected(config: StudyConfig, participants: int | Sequence[int] | None) -> list[int]:
    if participants is None:
        return list(range(1, config.study.participants + 1))
    if isinstance(participants, int):
        if participants < 1:
            raise UserError(f"--participants must be ≥ 1, got {participants}")
        return list(range(1, participants + 1))
    chosen = sorted(set(int(p) for p in participants))
    if not chosen or chosen[0] < 1:
        raise UserError(f"participant numbers must be ≥ 1, got {chosen}")
    return chosen


def write_study_files(config: StudyConfig, out: Path, indices: list[int]) -> None:
    """The study-level files: description, participants, the config, the ROI map."""
    out.mkdir(parents=True, exist_ok=True)
    description = {
        "Name": config.study.name, "BIDSVersion": "1.9.0", "DatasetType": "raw",
        "GeneratedBy": [{"Name": "nirsflow sim.study", "Description": "simulated study"}],
    }
    atomic_write_text(out / "dataset_description.json", json.dumps(description, indent=2) + "\n")
    rows = [{"participant_id": participant_id(i), "latin_square_row":
             (i - 1) % len(conditions(config.study)) + 1 if config.study.order != "fixed" else 1,
             "condition_order": ",".join(condition_label(m, d)
                                         for m, d in participant_order(config.study, i))}
            for i in indices]
    atomic_write_text(out / "participants.tsv", _tsv(pd.DataFrame(rows)))
    atomic_write_text(out / "study.toml",
                      tomli_w.dumps(config.model_dump(mode="json", exclude_none=True)))
    atomic_write_text(out / "rois.toml", roi_toml(roi_map(make_montage(config.physio.montage))))
    gt = out / "derivatives" / "groundtruth"
    gt_description = {**description, "DatasetType": "derivative",
                      "Name": f"{config.study.name} ground truth"}
    atomic_write_text(gt / "dataset_description.json", json.dumps(gt_description, indent=2) + "\n")


def _collect_groundtruth(out: Path, indices: list[int]) -> None:
    gt = out / "derivatives" / "groundtruth"
    for kind in ("recruitment", "trials"):
        frames = [pd.read_csv(gt / f"{participant_id(i)}_{kind}.tsv", sep="\t") for i in indices]
        atomic_write_text(gt / f"{kind}.tsv", _tsv(pd.concat(frames, ignore_index=True)))


def run_study(
    config: StudyConfig,
    out: str | os.PathLike,
    *,
    workers: int = 1,
    participants: int | Sequence[int] | None = None,
    dask_address: str | None = None,
    progress: bool = False,
    trial_runner: TrialRunner | None = None,
) -> list[str]:
    """Simulate a study into ``out`` (resumable; see the module docstring).

    Parameters
    ----------
    config : StudyConfig
    out : path
        The study folder (created if missing; complete participants are kept).
    workers : int, default=1
        Participants simulated at once (processes); 1 runs in this process.
    participants : int or sequence of int, optional
        The first N participants, or these participant numbers (default: all of
        ``config.study.participants``).
    dask_address : str, optional
        Run on the Dask scheduler at this address instead of local processes
        (``distributed.Client(address).get_executor()``); the workers must see
        ``out`` on a shared file system.
    progress : bool, default=False
        Show a tqdm bar over participants.
    trial_runner : callable, optional
        Replaces ``sim.trial.run_trial`` (same signature and summary fields),
        for instance to replay recorded trials.

    Returns
    -------
    list of str
        The participant ids now complete in ``out``.
    """
    if workers < 1:
        raise UserError(f"--workers must be ≥ 1, got {workers}")
    out = Path(out)
    indices = _selected(config, participants)
    write_study_files(config, out, indices)
    todo = [i for i in indices if not is_complete(out, i)]
    logger.info("%d of %d participants to simulate", len(todo), len(indices))
    bar = tqdm(total=len(indices), initial=len(indices) - len(todo), desc="participants",
               unit="participant", disable=not progress)
    client = None
    try:
        if dask_address is not None:
            from distributed import Client

            client = Client(dask_address)
            executor: cf.Executor | None = client.get_executor()
        elif workers > 1 and len(todo) > 1:
            executor = cf.ProcessPoolExecutor(max_workers=min(workers, len(todo)))
        else:
            executor = None
        if executor is None:
            for i in todo:
                simulate_participant(config, out, i, trial_runner)
                bar.update()
        else:
            futures = [executor.submit(simulate_participant, config, out, i, trial_runner)
                       for i in todo]
            try:
                for fut in cf.as_completed(futures):
                    fut.result()
                    bar.update()
            finally:
                for fut in futures:
                    fut.cancel()
                executor.shutdown(wait=True)
    finally:
        bar.close()
        if client is not None:
            client.close()
    _collect_groundtruth(out, indices)
    return [participant_id(i) for i in indices]
