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
                 trials.csv (behaviour of every trial), order_tests.csv (run order as a
                 covariate: linear mixed model, nirsflow.stats.order_tests)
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

from . import __version__
from .behaviour import BEHAVIOUR_MEASURES, consensus_centerline, trial_metrics
from .behaviour._metrics import traversal_positions
from .config import AnalysisConfig, config_hash
from .config.behaviour import BehaviourConfig, Ros2BagConfig
from .config.design import PAPER_DESIGN, DesignConfig
from .errors import UserError
from .io import atomic_dir, atomic_write_text
from .io.events import check_events_in_recording
from .io.output import write_marker
from .io.ros2_bag import read_behaviour_log
from .io.study_check import note_exclusions, screen_study
from .io.study_folder import Participant, Study, discover_study, parse_condition
from .parallel import executor_for, map_ordered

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


def _check_log_condition(log, row, design: DesignConfig = PAPER_DESIGN) -> None:
    """The log's own ``trial`` metadata must agree with the events file.

    Each design factor the metadata names (``modality``, ``delay`` in the
    simulator's logs) is compared; factors it does not name are not checked.
    """
    for f in design.factors:
        logged, said = log.trial.get(f.name), getattr(row, f.name)
        if logged is None:
            continue
        if f.numeric:
            try:
                same = bool(np.isclose(float(logged), float(said)))
            except (TypeError, ValueError):
                same = False
            unit = f" {f.unit}" if f.unit else ""
            if not same:
                raise UserError(f"trial log has {f.name} {logged}{unit} but the events file says "
                                f"{f.fmt(said)} for run {row.run}", path=log.path)
        elif str(logged).lower() != str(said).lower():
            if f.name == "modality":
                msg = f"trial log is {logged} but the events file says {said} for run {row.run}"
            else:
                msg = (f"trial log has {f.name} {logged} but the events file says {said} "
                       f"for run {row.run}")
            raise UserError(msg, path=log.path)


def participant_trials(participant: Participant, *, centerlines: dict | None = None,
                       keep_paths: bool = False, ros2: Ros2BagConfig | None = None,
                       design: DesignConfig = PAPER_DESIGN
                       ) -> tuple[pd.DataFrame, dict[bytes, list[np.ndarray]]]:
    """Behaviour of each trial log of one participant, and its paths by route.

    Returns one row per trial log (participant, run, the design's factors —
    modality, delay for the paper's —, truncated and the measures of :func:`nirsflow.behaviour.trial_metrics`)
    and, if ``keep_paths``, the traversal positions of its complete trials by
    route. ``centerlines`` maps a route key to the polyline to take RMSE from
    (the consensus option); other routes use their own centerline. A log
    recorded as a ROS 2 bag is read through the ``ros2`` topic map
    (:func:`nirsflow.io.ros2_bag.read_behaviour_log`).
    """
    rows, paths = [], {}
    for row in participant.events.itertuples(index=False):
        path = participant.logs.get(row.run)
        if path is None:
            continue
        log = read_behaviour_log(path, ros2)
        _check_log_condition(log, row, design)
        key = _route_key(log)
        ref = None if centerlines is None else centerlines.get(key)
        m = trial_metrics(log, centerline=ref)
        cell = {f.name: float(getattr(row, f.name)) if f.numeric else getattr(row, f.name)
                for f in design.factors}
        rows.append({"participant": participant.id, "run": int(row.run), **cell,
                     "truncated": log.truncated, **m})
        if keep_paths and m["complete"]:
            paths.setdefault(key, []).append(traversal_positions(log))
    cols = ["participant", "run", *design.names, "truncated"]
    return pd.DataFrame(rows, columns=None if rows else cols), paths


def analyse_participant(participant: Participant, roi_map: dict, config: AnalysisConfig
                        ) -> ParticipantResult:
    """The fNIRS pipeline of one participant: SNIRF → preprocess → GLM → ROI betas."""
    from .glm import fit_glm, preprocess_config_for
    from .io.raw import read_raw
    from .preprocess import preprocess
    from .roi import roi_betas

    raw = read_raw(participant.snirf)
    check_events_in_recording(participant.events, raw.times[-1] + 1 / raw.info["sfreq"],
                              participant.events_path, recording=participant.snirf)
    pre = preprocess(raw, preprocess_config_for(config.glm, config.preprocess))
    design = config.design
    cells = zip(*(participant.events[n] for n in design.names))
    events = participant.events[["onset", "duration"]].assign(
        trial_type=[design.trial_type(c) for c in cells])
    glm_df = fit_glm(pre.haemo, events, config.glm).to_dataframe()
    roi_df = roi_betas(glm_df, pre.qc, roi_map, weighting=config.roi.weighting)
    return ParticipantResult(id=participant.id, qc=pre.qc, glm=glm_df, roi=roi_df,
                             summary=pre.summary)


def assemble_measures(trials: pd.DataFrame, roi: pd.DataFrame,
                      design: DesignConfig = PAPER_DESIGN) -> pd.DataFrame:
    """The tidy ``measures`` table every group test is computed from.

    Parameters
    ----------
    trials : DataFrame
        Behaviour per trial (participant, the design's factors, complete and
        the measures of :data:`BEHAVIOUR_MEASURES`).
    roi : DataFrame
        ROI betas with a ``participant`` column (roi, condition, chroma, beta);
        ``condition`` is the cell's ``trial_type``.
    design : DesignConfig, default the paper's
        The factors (columns ``modality``, ``delay`` below for the paper's).

    Returns
    -------
    DataFrame
        Columns participant, modality, delay (s), measure, roi ("" for
        behaviour), value; one row per cell (repeated trials of a condition
        averaged; completion time and speed over complete trials only), rows
        with no finite value left out; sorted by measure, roi, participant,
        modality (paper order), delay.
    """
    names = design.names
    parts = []
    if len(trials):
        long = trials.melt(id_vars=["participant", *names],
                           value_vars=list(BEHAVIOUR_MEASURES), var_name="measure")
        parts.append(long.groupby(["participant", *names, "measure"],
                                  as_index=False)["value"].mean().assign(roi=""))
    if len(roi):
        r = roi[roi["chroma"].isin(list(_CHROMA_MEASURE))].copy()
        cond = [parse_condition(c, design) for c in r["condition"]]
        for i, n in enumerate(names):
            r[n] = [c[i] for c in cond]
        r["measure"] = r["chroma"].map(_CHROMA_MEASURE)
        parts.append(r.rename(columns={"beta": "value"})[
            ["participant", *names, "measure", "roi", "value"]])
    cols = ["participant", *names, "measure", "roi", "value"]
    if not parts:
        return pd.DataFrame(columns=cols)
    df = pd.concat(parts, ignore_index=True)[cols]
    df = df[np.isfinite(df["value"].astype(float))]
    order = {"measure": {m: i for i, m in enumerate(MEASURE_ORDER)}}
    order |= {f.name: {lv: i for i, lv in enumerate(f.levels)}
              for f in design.factors if not f.numeric}
    df = df.sort_values(["measure", "roi", "participant", *names],
                        key=lambda s: s.map(order[s.name]) if s.name in order else s,
                        kind="stable")
    return df.reset_index(drop=True)


def _map(fn, items: Sequence, *, workers: int = 1, desc: str, progress: bool,
         executor: cf.Executor | None = None) -> list:
    """``[fn(x) for x in items]`` on ``executor``, or on the one :func:`executor_for`
    gives for ``workers`` (serial, or processes with a BLAS-thread cap); input order."""
    if executor is not None:
        return map_ordered(fn, items, executor, desc=desc, progress=progress)
    with executor_for(len(items), workers=workers) as ex:
        return map_ordered(fn, items, ex, desc=desc, progress=progress)


def study_trials(study: Study, *, config: BehaviourConfig | None = None, workers: int = 1,
                 progress: bool = False, executor: cf.Executor | None = None) -> pd.DataFrame:
    """Behaviour of every trial log of a study (one row per trial, participant order).

    Runs on ``executor`` if given (:mod:`nirsflow.parallel`), else on ``workers`` processes.

    With ``config.rmse_reference == "consensus"``, RMSE is taken from the
    consensus centerline of each route (the median of the complete trials'
    resampled paths, :func:`nirsflow.behaviour.consensus_centerline`).
    """
    cfg = BehaviourConfig() if config is None else config
    consensus = cfg.rmse_reference == "consensus"
    ps = list(study.participants)
    done = _map(partial(participant_trials, keep_paths=consensus, ros2=cfg.ros2,
                        design=study.design), ps,
                workers=workers, executor=executor,
                desc="behaviour (trial logs)", progress=progress)
    if consensus:
        paths: dict[bytes, list[np.ndarray]] = {}
        for _, by_route in done:
            for key, pp in by_route.items():
                paths.setdefault(key, []).extend(pp)
        centerlines = {k: consensus_centerline(v, n_points=cfg.consensus_points)
                       for k, v in paths.items()}
        done = _map(partial(participant_trials, centerlines=centerlines, ros2=cfg.ros2,
                            design=study.design), ps,
                    workers=workers, executor=executor,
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
                  progress: bool = False, allow_incomplete: bool = False,
                  dask_address: str | None = None) -> Path:
    """Analyse a study folder into ``out`` (replaced only once complete).

    Damaged input (a cut, missing or mismatched trial log, an unbalanced
    design) is an error, or with ``allow_incomplete`` its participants are
    excluded and named (:func:`nirsflow.io.study_check.screen_study`).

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
        Participants analysed in parallel (processes, each with
        ``cores // workers`` BLAS threads).
    progress : bool, default=False
        Show a progress bar over participants.
    dask_address : str, optional
        Run the participants on this Dask scheduler instead (``tcp://HOST:PORT``;
        the same :mod:`nirsflow.parallel` code path as the process pool; the
        workers must see the study folder at the same path).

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
    from .report.tables import write_mixed_model_table
    from .stats import mixed_group_model, order_tests, run_tests

    config = AnalysisConfig() if config is None else config
    # the design: the config's [design] if it names one, else STUDY/study.toml's, else the paper's
    explicit = config.design if "design" in config.model_fields_set else None
    if not isinstance(study, Study):
        study = discover_study(study, roi_map=config.roi.map, design=explicit)
    elif explicit is not None and study.design != explicit:
        study = discover_study(study.root, roi_map=study.roi_map_path, design=explicit)
    config = config.model_copy(update={"design": study.design})
    study, excluded = screen_study(study, allow_incomplete=allow_incomplete)
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    beh_cfg = config.behaviour
    out = Path(out)
    root = study.root.resolve()
    if out.resolve() == root or out.resolve() in root.parents:
        raise UserError("the results folder would replace the study folder", path=out,
                        hint="give --out a folder outside the study")

    # behaviour first: cheap, and a bad log fails the run before the long fNIRS work
    # one executor for both passes (nirsflow.parallel): serial, processes, or a Dask cluster
    with executor_for(len(study.participants), workers=workers,
                      dask_address=dask_address) as executor:
        trials = study_trials(study, config=beh_cfg, progress=progress, executor=executor)
        results = _map(partial(analyse_participant, roi_map=study.roi_map, config=config),
                       list(study.participants), executor=executor,
                       desc="fNIRS (preprocess, GLM, ROI betas)", progress=progress)
    roi = pd.concat([r.roi.assign(participant=r.id) for r in results], ignore_index=True)
    measures = assemble_measures(trials, roi, study.design)
    if {"modality", "delay"} <= set(trials.columns):  # NASA-TLX per run, if the study has it
        from .subjective import tlx_measures

        tlx = tlx_measures(study, trials)
        if len(tlx):
            measures = pd.concat([measures, tlx], ignore_index=True)
    if measures.empty:
        raise UserError("no measure could be computed from the study", path=study.root)
    tests = run_tests(measures, config.stats, study.design)
    logger.info("group statistics: %d tests on %d values (%s)", len(tests), len(measures),
                study.design.describe())
    # run order as a covariate (linear mixed model; nirsflow.stats._order): paper design only
    order = order_tests(measures, trials) if study.design == PAPER_DESIGN else pd.DataFrame()
    # the mixed-effects group model of the ROI betas ([stats] mixed_model; nirsflow.stats._mixed)
    mixed = mixed_group_model(measures, study.design) if config.stats.mixed_model else None

    with atomic_dir(out) as tmp:
        write_tables(measures, tests, tmp / "tables", config=config.stats, design=study.design)
        trials.to_csv(tmp / "tables" / "trials.csv", index=False)
        from .subjective import tlx_table

        tlx_t = tlx_table(measures)  # NASA-TLX beside Table II in the report
        if tlx_t is not None:
            tlx_t.to_csv(tmp / "tables" / "table_tlx.csv", index=False)
        if len(order.columns):
            order.to_csv(tmp / "tables" / "order_tests.csv", index=False)
        if mixed is not None:
            write_mixed_model_table(mixed, tmp / "tables")
        write_figures(measures, tests, tmp / "figures", config=config.stats, design=study.design)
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
        note_exclusions(tmp, excluded)
        write_marker(tmp, "analyse-study")
    logger.debug("results written to %s", out)
    return out
