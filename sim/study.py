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
import hashlib
import json
import logging
import math
import os
import re
import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any, Literal

import pandas as pd
import tomli_w
from pydantic import Field, field_validator, model_validator
from tqdm.auto import tqdm

from nirsflow.config import StrictModel, load_toml
from nirsflow.errors import UserError
from nirsflow.io import atomic_dir, atomic_write_text
from nirsflow.io.output import claim_output, write_marker
from nirsflow.io.workers import die_with_parent

from .physio.config import MODALITIES, PhysioConfig
from .physio.montage import make_montage, roi_map, roi_toml
from .physio.session import TrialRecord, condition_label, simulate_session
from .physio.tlx import tlx_json, tlx_tsv
from .physio.writer import (
    BIDSIGNORE,
    PARTICIPANTS_JSON,
    TASK,
    groundtruth_paths,
    write_groundtruth,
    write_session,
)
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

    @field_validator("modalities")
    @classmethod
    def _modalities(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if not v:
            raise ValueError(f"list at least one modality ({', '.join(MODALITIES)})")
        unknown = [m for m in v if m not in MODALITIES]
        if unknown:
            raise ValueError(f"unknown modality {unknown[0]!r}; use {', '.join(MODALITIES)}")
        if len(set(v)) != len(v):
            raise ValueError("a modality is listed twice")
        return v

    @field_validator("delays_s")
    @classmethod
    def _delays(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if not v:
            raise ValueError("list at least one delay, s (e.g. [0.0, 0.5])")
        bad = [d for d in v if not (math.isfinite(d) and 0.0 <= d <= MAX_DELAY_S)]
        if bad:
            raise ValueError(f"delay {bad[0]} s is not a number in [0, {MAX_DELAY_S:g}] s")
        if len(set(v)) != len(v):
            raise ValueError("a delay is listed twice")
        return v


class ProtocolConfig(StrictModel):
    """``[protocol]``: the session around the trials (paper IV-B), seconds."""

    baseline_s: float = Field(30.0, ge=0.0, le=3600.0, allow_inf_nan=False)
    rest_s: float = Field(120.0, ge=0.0, le=3600.0, allow_inf_nan=False)
    end_rest_s: float = Field(30.0, ge=0.0, le=3600.0, allow_inf_nan=False)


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


MAX_DELAY_S = 10.0
"""Largest condition delay a study may use, s (``run-trial --delay`` has the same bound)."""
MAX_TIMEOUT_S = 3600.0
"""Largest ``[trial] timeout_s``: longer trials would run for hours without a word."""
MAX_PHYSICS_HZ = 5000
"""Largest ``[trial] physics_hz``: beyond it a trial would take hours of CPU."""
MB_PER_PARTICIPANT = 40
"""Disk room checked per participant still to simulate, MiB (12 logs + SNIRF, with margin)."""


def load_study(path: str | os.PathLike) -> StudyConfig:
    """Read and validate a study TOML (one-line :class:`UserError` on bad input).

    Besides the keys' own bounds, the facility must resolve (a preset name or
    a facility TOML) and ``[trial] timeout_s`` may not exceed
    :data:`MAX_TIMEOUT_S`; every message names the file and key.
    """
    config = load_toml(path, StudyConfig)
    check_study_config(config, source=path)
    return config


def check_study_config(config: StudyConfig, *, source: str | os.PathLike | None = None) -> None:
    """The checks pydantic cannot make alone: the facility resolves, bounds that would hang."""
    from .trial_config import resolve_facility
    from .world.config import PRESETS

    where = "" if source is None else f"{source}: "
    facility = config.trial.facility
    if isinstance(facility, str) and facility not in PRESETS and not facility.endswith(".toml"):
        raise UserError(f"{where}invalid configuration: 'trial.facility': unknown facility "
                        f"{facility!r}", hint=f"use one of {', '.join(PRESETS)} or a facility "
                        "TOML path")
    try:
        resolve_facility(facility)
    except UserError as err:
        raise UserError(f"{where}invalid configuration: 'trial.facility': {err.one_line()}",
                        hint="use a preset name or an existing facility TOML") from None
    if config.trial.physics_hz > MAX_PHYSICS_HZ:
        raise UserError(f"{where}invalid configuration: 'trial.physics_hz': "
                        f"{config.trial.physics_hz} Hz is more than {MAX_PHYSICS_HZ} Hz",
                        hint="the vehicle model is stable at the default 360 Hz")
    if config.trial.timeout_s > MAX_TIMEOUT_S:
        raise UserError(f"{where}invalid configuration: 'trial.timeout_s': "
                        f"{config.trial.timeout_s:g} s is more than {MAX_TIMEOUT_S:g} s",
                        hint="give a timeout of at most an hour")


def study_hash(config: StudyConfig) -> str:
    """Hash of the resolved config a study folder is bound to (all but ``study.participants``,
    which a resumed run may raise to add participants)."""
    data = config.model_dump(mode="json")
    data["study"].pop("participants", None)
    blob = json.dumps(data, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, dict):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: d}


def config_differences(old: dict, new: dict) -> list[str]:
    """Dotted keys whose values differ between two config dumps (``study.participants`` aside)."""
    a, b = _flat(old), _flat(new)
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k) and k != "study.participants")
    return keys


def _check_resume(config: StudyConfig, out: Path, marker: dict) -> None:
    """A resumed study folder must have been made under the same resolved config."""
    if marker.get("config_hash") == study_hash(config):
        return
    old_toml = out / "study.toml"
    try:
        import tomllib

        old = tomllib.loads(old_toml.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        old = {}
    new = json.loads(json.dumps(config.model_dump(mode="json", exclude_none=True)))
    keys = config_differences(old, new) or ["(the recorded config hash)"]
    shown = ", ".join(keys[:6]) + (f" and {len(keys) - 6} more" if len(keys) > 6 else "")
    raise UserError(f"the study folder was made under another configuration (differs in "
                    f"{shown})", path=out,
                    hint="resume with the config in its study.toml, or give a new --out")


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
        previous_delay: float | None = None  # carry-over into caution (sim.operator.traits)
        for run, (modality, delay) in enumerate(participant_order(config.study, index), start=1):
            clock += proto.baseline_s
            spec = TrialSpec(
                participant=f"{index:02d}", participant_index=index, run=run,
                modality=modality, delay_s=delay, study_seed=config.study.seed,
                session_onset_s=clock, previous_delay_s=previous_delay,
            )
            previous_delay = delay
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
                log_path=str(beh) if beh.is_file() else None,  # demands from the log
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
        for _, row in session.tlx.iterrows():  # synthetic NASA-TLX of each run (sim.physio.tlx)
            atomic_write_text(sub / "beh" / f"{pid}_task-{TASK}_run-{int(row['run']):02d}_beh.tsv",
                              tlx_tsv(row))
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
    atomic_write_text(out / "participants.json", json.dumps(PARTICIPANTS_JSON, indent=2) + "\n")
    atomic_write_text(out / ".bidsignore", BIDSIGNORE)  # passes the BIDS validator
    atomic_write_text(out / "study.toml",
                      tomli_w.dumps(config.model_dump(mode="json", exclude_none=True)))
    atomic_write_text(out / "rois.toml", roi_toml(roi_map(make_montage(config.physio.montage))))
    atomic_write_text(out / f"task-{TASK}_beh.json", tlx_json())  # the TLX columns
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
    dask_security: dict[str, str] | None = None,
    dask_timeout_s: float = 10.0,
    progress: bool = False,
    trial_runner: TrialRunner | None = None,
    inputs: Sequence[Any] = (),
) -> list[str]:
    """Simulate a study into ``out`` (resumable; see the module docstring).

    ``out`` follows the output policy (:mod:`nirsflow.io.output`): it must be
    new, empty, or a study folder ``run-study`` made (its marker records the
    config hash, :func:`study_hash`); a folder made under another config is
    refused, naming the keys that differ. It is locked for the whole run, so a
    second writer is refused. Participants already complete on disk stay in
    ``participants.tsv`` and the ground-truth tables even when ``participants``
    selects fewer.

    Parameters
    ----------
    config : StudyConfig
    out : path
        The study folder (created if missing; complete participants are kept).
    workers : int, default=1
        Participants simulated at once (processes); 1 runs in this process.
        Worker processes exit when this process dies
        (:func:`nirsflow.io.workers.die_with_parent`).
    participants : int or sequence of int, optional
        The first N participants, or these participant numbers (default: all of
        ``config.study.participants``).
    dask_address : str, optional
        Run on the Dask scheduler at this address (``tcp://HOST:PORT`` or
        ``tls://HOST:PORT``) instead of local processes
        (``distributed.Client(address).get_executor()``); the workers must see
        ``out`` on a shared file system. See docs/outputs.md, "Dask safety":
        plain ``tcp://`` carries pickled tasks unauthenticated.
    dask_security : dict, optional
        ``{"ca": PATH, "cert": PATH, "key": PATH}`` for a ``tls://`` scheduler
        (``distributed.security.Security``, encryption required).
    dask_timeout_s : float, default=10
        How long to try to reach the scheduler.
    progress : bool, default=False
        Show a tqdm bar over participants.
    trial_runner : callable, optional
        Replaces ``sim.trial.run_trial`` (same signature and summary fields),
        for instance to replay recorded trials.
    inputs : sequence
        Inputs ``out`` may not lie in (paths or ``(label, path)``), e.g. the study TOML.

    Returns
    -------
    list of str
        The participant ids now complete in ``out``.
    """
    if workers < 1:
        raise UserError(f"--workers must be ≥ 1, got {workers}")
    out = Path(out)
    check_study_config(config)
    indices = _selected(config, participants)
    security = _dask_security(dask_address, dask_security)
    todo_guess = [i for i in indices if not (out.is_dir() and is_complete(out, i))]
    client = None if dask_address is None else _dask_client(dask_address, security,
                                                             dask_timeout_s)
    try:
        return _run_claimed(config, out, indices, todo_guess, client, workers=workers,
                            progress=progress, trial_runner=trial_runner, inputs=inputs)
    finally:
        if client is not None:
            client.close()


def _run_claimed(config: StudyConfig, out: Path, indices: list[int], todo_guess: list[int],
                 client: Any, *, workers: int, progress: bool,
                 trial_runner: TrialRunner | None, inputs: Sequence[Any]) -> list[str]:
    with claim_output(out, command="run-study", kind="dir", resume=True, inputs=inputs,
                      expected_bytes=len(todo_guess) * MB_PER_PARTICIPANT * 2**20) as claim:
        if claim.previous:
            _check_resume(config, out, claim.marker or {})
        else:
            out.mkdir(parents=True, exist_ok=True)
            write_marker(out, "run-study", config_hash=study_hash(config))
        tables = sorted(set(indices) | set(_present(out)))
        write_study_files(config, out, tables)
        todo = [i for i in indices if not is_complete(out, i)]
        logger.info("%d of %d participants to simulate", len(todo), len(indices))
        _simulate(config, out, todo, len(indices), workers=workers, client=client,
                  progress=progress, trial_runner=trial_runner)
        _collect_groundtruth(out, sorted(set(indices) | set(_present(out))))
    return [participant_id(i) for i in indices]


def _present(out: Path) -> list[int]:
    """Numbers of the participants complete in ``out``."""
    found = []
    for p in out.glob("sub-*"):
        m = re.fullmatch(r"sub-(\d+)", p.name)
        if m and p.is_dir() and is_complete(out, int(m.group(1))):
            found.append(int(m.group(1)))
    return sorted(found)


def _simulate(config: StudyConfig, out: Path, todo: list[int], n_total: int, *, workers: int,
              client: Any, progress: bool, trial_runner: TrialRunner | None) -> None:
    bar = tqdm(total=n_total, initial=n_total - len(todo), desc="participants",
               unit="participant", disable=not progress)
    try:
        if client is not None:
            executor: cf.Executor | None = client.get_executor()
        elif workers > 1 and len(todo) > 1:
            executor = cf.ProcessPoolExecutor(max_workers=min(workers, len(todo)),
                                              initializer=die_with_parent)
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


_DASK_ADDRESS = re.compile(r"(?:(tcp|tls)://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})")


def _dask_security(address: str | None, files: dict[str, str] | None) -> Any:
    """Check a ``--dask`` address (and TLS files) before anything is written."""
    if address is None:
        if files:
            raise UserError("--dask-tls-* options need a --dask tls://HOST:PORT address")
        return None
    m = _DASK_ADDRESS.fullmatch(address.strip())
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise UserError(f"--dask: malformed scheduler address {address!r}",
                        hint="give tcp://HOST:PORT or tls://HOST:PORT, e.g. tcp://127.0.0.1:8786")
    tls = m.group(1) == "tls"
    if tls and not files:
        raise UserError(f"--dask {address}: a tls:// scheduler needs certificates",
                        hint="give --dask-tls-ca, --dask-tls-cert and --dask-tls-key")
    if not files:
        return None
    if not tls:
        raise UserError(f"--dask {address}: certificates are given but the address is not tls://",
                        hint="use tls://HOST:PORT")
    missing = [k for k in ("ca", "cert", "key") if not files.get(k)]
    if missing:
        raise UserError(f"--dask {address}: --dask-tls-{missing[0]} is missing",
                        hint="give --dask-tls-ca, --dask-tls-cert and --dask-tls-key")
    for k in ("ca", "cert", "key"):
        if not Path(files[k]).is_file():
            raise UserError("TLS file not found", path=files[k], hint=f"check --dask-tls-{k}")
    from distributed.security import Security

    return Security(tls_ca_file=files["ca"], tls_client_cert=files["cert"],
                    tls_client_key=files["key"], require_encryption=True)


def _dask_client(address: str, security: Any, timeout_s: float):
    from distributed import Client

    try:
        return Client(address, security=security, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError, TypeError) as err:
        reason = " ".join(str(err).split())[:160] or type(err).__name__
        raise UserError(f"cannot reach the Dask scheduler at {address} ({reason})",
                        hint="start the scheduler (dask scheduler --host 127.0.0.1) or check "
                             "--dask") from None
