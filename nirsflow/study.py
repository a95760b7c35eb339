"""Analyse a study folder into the paper's results (sections IV-B, IV-C, IV-D, V).

Per participant, in parallel (``concurrent.futures``): read the SNIRF →
preprocess (SCI → wavelet → band-pass → MBLL, :func:`nirsflow.preprocess.preprocess`)
→ first-level GLM (:func:`nirsflow.glm.fit_glm`) → SCI-weighted ROI betas
(:func:`nirsflow.roi.roi_betas`), and the behavioural measures of every trial
log (:func:`nirsflow.behaviour.trial_metrics`). Then the group level: the tidy
``measures`` table → :func:`nirsflow.stats.run_tests` → tables, figures and an
HTML report. Everything is written into a temporary folder that replaces
``RESULTS`` only once complete (:func:`nirsflow.io.atomic_dir`).

Outputs (under ``RESULTS/``)::

    tables/      measures.csv, tests.csv, Table I, RMSE table, Table II (CSV, Markdown, LaTeX),
                 trials.csv (behaviour of every trial)
    figures/     Fig. 4, 5, 6 (PNG, PDF)
    participants/sub-XX/  qc.csv, glm.csv, roi_betas.csv, preprocess.json
    report.html  config.json (the resolved configuration, its hash, the software version)
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from . import __version__
from .behaviour import BEHAVIOUR_MEASURES, consensus_centerline, trial_metrics
from .behaviour._metrics import traversal_positions
from .config import AnalysisConfig, config_hash
from .config.behaviour import BehaviourConfig
from .errors import UserError
from .io import atomic_dir, atomic_write_text
from .io.study_folder import MODALITIES, Participant, Study, discover_study, parse_condition
from .io.trial_log import read_trial_log

logger = logging.getLogger(__name__)

__all__ = ["ParticipantResult", "analyse_participant", "analyse_study", "assemble_measures",
           "participant_trials", "study_trials"]

_CHROMA_MEASURE = {"hbo": "hbo_beta", "hbr": "hbr_beta"}
MEASURE_ORDER = (*BEHAVIOUR_MEASURES, *_CHROMA_MEASURE.values())
"""Measures of ``measures.csv``, in table order."""


@dataclass(frozen=True)
class ParticipantResult:
    """What one participant's fNIRS analysis gives (picklable: tables and dicts only).

    Attributes
    ----------
    id : str
    qc : DataFrame
        The preprocessing QC table, one row per source–detector pair.
    glm : DataFrame
        Channel betas: ch_name, chroma, condition, beta, se, t, p, dof, method.
    roi : DataFrame
        ROI betas: roi, condition, chroma, beta, n_channels, weight_sum.
    summary : dict
        The preprocessing summary (JSON-serialisable).
    """

    id: str
    qc: pd.DataFrame
    glm: pd.DataFrame
    roi: pd.DataFrame
    summary: dict




def _route_key(log) -> bytes:
    return np.round(np.asarray(log.route["centerline"], float), 6).tobytes()


def _check_log_condition(log, row) -> None:
    """The log's own ``trial`` metadata must agree with the events file."""
    mod, delay = log.trial.get("modality"), log.trial.get("delay")
    if mod is not None and str(mod).lower() != row.modality:
        raise UserError(f"trial log is {mod} but the events file says {row.modality} "
                        f"for run {row.run}", path=log.path)
    if delay is not None and not np.isclose(float(delay), row.delay):
        raise UserError(f"trial log has delay {delay} s but the events file says "
                        f"{row.delay:g} s for run {row.run}", path=log.path)


def participant_trials(participant: Participant, *, centerlines: dict | None = None,
                       keep_paths: bool = False
                       ) -> tuple[pd.DataFrame, dict[bytes, list[np.ndarray]]]:
    """Behaviour of each trial log of one participant, and its paths by route.

    Returns one row per trial log (participant, run, modality, delay,
    truncated and the measures of :func:`nirsflow.behaviour.trial_metrics`)
    and, if ``keep_paths``, the traversal positions of its complete trials by
    route. ``centerlines`` maps a route key to the polyline to take RMSE from
    (the consensus option); other routes use their own centerline.
    """
    rows, paths = [], {}
    for row in participant.events.itertuples(index=False):
        path = participant.logs.get(row.run)
        if path is None:
            continue
        log = read_trial_log(path)
        _check_log_condition(log, row)
        key = _route_key(log)
        ref = None if centerlines is None else centerlines.get(key)
        m = trial_metrics(log, centerline=ref)
        rows.append({"participant": participant.id, "run": int(row.run),
                     "modality": row.modality, "delay": float(row.delay),
                     "truncated": log.truncated, **m})
        if keep_paths and m["complete"]:
            paths.setdefault(key, []).append(traversal_positions(log))
    cols = ["participant", "run", "modality", "delay", "truncated"]
    return pd.DataFrame(rows, columns=None if rows else cols), paths


def analyse_participant(participant: Participant, roi_map: dict, config: AnalysisConfig
                        ) -> ParticipantResult:
    """The fNIRS pipeline of one participant: SNIRF → preprocess → GLM → ROI betas."""
    from .glm import fit_glm, preprocess_config_for
    from .io.raw import read_raw
    from .preprocess import preprocess
    from .roi import roi_betas

    raw = read_raw(participant.snirf)
    pre = preprocess(raw, preprocess_config_for(config.glm, config.preprocess))
    events = participant.events[["onset", "duration"]].assign(
        trial_type=[f"{m}/{d:g}" for m, d in zip(participant.events.modality,
                                                   participant.events.delay)])
    glm_df = fit_glm(pre.haemo, events, config.glm).to_dataframe()
    roi_df = roi_betas(glm_df, pre.qc, roi_map, weighting=config.roi.weighting)
    return ParticipantResult(id=participant.id, qc=pre.qc, glm=glm_df, roi=roi_df,
                             summary=pre.summary)


def assemble_measures(trials: pd.DataFrame, roi: pd.DataFrame) -> pd.DataFrame:
    """The tidy ``measures`` table every group test is computed from.

    Parameters
    ----------
    trials : DataFrame
        Behaviour per trial (participant, modality, delay, complete and the
        measures of :data:`BEHAVIOUR_MEASURES`).
    roi : DataFrame
        ROI betas with a ``participant`` column (roi, condition, chroma, beta).

    Returns
    -------
    DataFrame
        Columns participant, modality, delay (s), measure, roi ("" for
        behaviour), value; one row per cell (repeated trials of a condition
        averaged; completion time and speed over complete trials only), rows
        with no finite value left out; sorted by measure, roi, participant,
        modality (paper order), delay.
    """
    parts = []
    if len(trials):
        long = trials.melt(id_vars=["participant", "modality", "delay"],
                           value_vars=list(BEHAVIOUR_MEASURES), var_name="measure")
        parts.append(long.groupby(["participant", "modality", "delay", "measure"],
                                  as_index=False)["value"].mean().assign(roi=""))
    if len(roi):
        r = roi[roi["chroma"].isin(list(_CHROMA_MEASURE))].copy()
        cond = [parse_condition(c) for c in r["condition"]]
        r["modality"] = [c[0] for c in cond]
        r["delay"] = [c[1] for c in cond]
        r["measure"] = r["chroma"].map(_CHROMA_MEASURE)
        parts.append(r.rename(columns={"beta": "value"})[
            ["participant", "modality", "delay", "measure", "roi", "value"]])
    cols = ["participant", "modality", "delay", "measure", "roi", "value"]
    if not parts:
        return pd.DataFrame(columns=cols)
    df = pd.concat(parts, ignore_index=True)[cols]
    df = df[np.isfinite(df["value"].astype(float))]
    order = {"measure": {m: i for i, m in enumerate(MEASURE_ORDER)},
             "modality": {m: i for i, m in enumerate(MODALITIES)}}
    df = df.sort_values(["measure", "roi", "participant", "modality", "delay"],
                        key=lambda s: s.map(order[s.name]) if s.name in order else s,
                        kind="stable")
    return df.reset_index(drop=True)


_BLAS_LIMIT = None  # kept alive in each worker: threadpoolctl restores the limits when it is dropped


def _limit_blas(n_threads: int) -> None:
    """Worker initialiser: at most ``n_threads`` BLAS/OpenMP threads in this process.

    ``workers`` processes each running BLAS on every core oversubscribe the
    machine; on 2 cores with 2 workers the AR-IRLS GLM runs ~1.8× faster with
    one thread per worker.
    """
    global _BLAS_LIMIT
    from threadpoolctl import threadpool_limits

    _BLAS_LIMIT = threadpool_limits(limits=n_threads)


def _map(fn, items: Sequence, *, workers: int, desc: str, progress: bool) -> list:
    """``[fn(x) for x in items]``, over ``workers`` processes, results in input order.

    Each worker process gets ``max(1, cores // workers)`` BLAS threads.
    """
    bar = tqdm(total=len(items), desc=desc, unit="participant", disable=not progress)
    try:
        if workers <= 1 or len(items) <= 1:
            out = []
            for x in items:
                out.append(fn(x))
                bar.update()
            return out
        results: dict[int, object] = {}
        n = min(workers, len(items))
        blas = max(1, (os.cpu_count() or 1) // n)
        with cf.ProcessPoolExecutor(max_workers=n, initializer=_limit_blas, initargs=(blas,)) as pool:
            futures = {pool.submit(fn, x): i for i, x in enumerate(items)}
            for fut in cf.as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update()
        return [results[i] for i in range(len(items))]
    finally:
        bar.close()


def study_trials(study: Study, *, config: BehaviourConfig | None = None, workers: int = 1,
                 progress: bool = False) -> pd.DataFrame:
    """Behaviour of every trial log of a study (one row per trial, participant order).

    With ``config.rmse_reference == "consensus"``, RMSE is taken from the
    consensus centerline of each route (the median of the complete trials'
    resampled paths, :func:`nirsflow.behaviour.consensus_centerline`).
    """
    cfg = BehaviourConfig() if config is None else config
    consensus = cfg.rmse_reference == "consensus"
    ps = list(study.participants)
    done = _map(partial(participant_trials, keep_paths=consensus), ps, workers=workers,
                desc="behaviour", progress=progress)
    if consensus:
        paths: dict[bytes, list[np.ndarray]] = {}
        for _, by_route in done:
            for key, pp in by_route.items():
                paths.setdefault(key, []).extend(pp)
        centerlines = {k: consensus_centerline(v, n_points=cfg.consensus_points)
                       for k, v in paths.items()}
        done = _map(partial(participant_trials, centerlines=centerlines), ps, workers=workers,
                    desc="behaviour (consensus RMSE)", progress=progress)
    return pd.concat([d[0] for d in done], ignore_index=True)


def _write_participant(r: ParticipantResult, folder: Path) -> None:
    folder.mkdir(parents=True)
    r.qc.to_csv(folder / "qc.csv", index=False)
    r.glm.to_csv(folder / "glm.csv", index=False)
    r.roi.to_csv(folder / "roi_betas.csv", index=False)
    (folder / "preprocess.json").write_text(
        json.dumps(r.summary, indent=2, sort_keys=True, default=str) + "\n")


def analyse_study(study: Study | str | os.PathLike, out: str | os.PathLike, *,
                  config: AnalysisConfig | None = None, workers: int = 1,
                  progress: bool = False) -> Path:
    """Analyse a study folder into ``out`` (replaced only once complete).

    Parameters
    ----------
    study : Study or path
        A study from :func:`nirsflow.io.discover_study`, or its folder
        (discovered with the configuration's ROI map, ``[roi] map``).
    out : path
        The results folder; an earlier one is replaced only when the new one
        is complete, and left untouched if the analysis fails.
    config : AnalysisConfig, optional
        Every parameter; the defaults are the paper's.
    workers : int, default=1
        Participants analysed in parallel (processes).
    progress : bool, default=False
        Show a progress bar over participants.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    UserError
        Bad input: no participants, an events file naming an unknown
        condition, an unreadable recording or trial log, a log whose condition
        disagrees with the events file.
    """
    from .report import write_figures, write_tables
    from .report.html import write_report
    from .stats import run_tests

    config = AnalysisConfig() if config is None else config
    if not isinstance(study, Study):
        study = discover_study(study, roi_map=config.roi.map)
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    beh_cfg = config.behaviour
    out = Path(out)
    root = study.root.resolve()
    if out.resolve() == root or out.resolve() in root.parents:
        raise UserError("the results folder would replace the study folder", path=out,
                        hint="give --out a folder outside the study")

    # behaviour first: cheap, and a bad log fails the run before the long fNIRS work
    trials = study_trials(study, config=beh_cfg, workers=workers, progress=progress)
    results = _map(partial(analyse_participant, roi_map=study.roi_map, config=config),
                   list(study.participants), workers=workers, desc="fNIRS", progress=progress)
    roi = pd.concat([r.roi.assign(participant=r.id) for r in results], ignore_index=True)
    measures = assemble_measures(trials, roi)
    if measures.empty:
        raise UserError("no measure could be computed from the study", path=study.root)
    tests = run_tests(measures, config.stats)

    with atomic_dir(out) as tmp:
        write_tables(measures, tests, tmp / "tables", config=config.stats)
        trials.to_csv(tmp / "tables" / "trials.csv", index=False)
        write_figures(measures, tests, tmp / "figures", config=config.stats)
        for r in results:
            _write_participant(r, tmp / "participants" / r.id)
        atomic_write_text(tmp / "config.json", json.dumps({
            "analysis": config.model_dump(mode="json"),
            "config_hash": config_hash(config),
            "nirsflow_version": __version__,
            "study": str(study.root),
            "roi_map": {k: list(v) for k, v in study.roi_map.items()},
        }, indent=2, sort_keys=True) + "\n")
        write_report(tmp, study=study, results=results, trials=trials, measures=measures,
                     tests=tests, config=config)
    logger.info("results written to %s", out)
    return out
