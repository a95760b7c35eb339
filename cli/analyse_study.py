"""``analyse-study STUDY --out RESULTS``: a study folder → the paper's tables, figures, report.

Discovers participants and runs, runs the fNIRS pipeline (SCI → wavelet →
band-pass → MBLL → GLM → ROI) and the behavioural measures per participant in
parallel, then the group statistics, tables, figures and an HTML report. See
``docs/analysis.md``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ._common import OneLineParser, add_force, add_verbosity, main_for


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="analyse-study", description=__doc__.splitlines()[0])
    parser.add_argument("study", help="study folder (sub-*/nirs, sub-*/beh, rois.toml)")
    parser.add_argument("--out", required=True, metavar="RESULTS",
                        help="results folder: new, empty, or (with --force) an earlier "
                             "analyse-study result, replaced only once the new one is complete")
    parser.add_argument("--workers", type=int, default=1, metavar="N",
                        help="participants analysed in parallel (default 1)")
    parser.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="run the participants on a Dask scheduler (tcp://HOST:PORT) "
                             "instead of local processes")
    parser.add_argument("--config", metavar="TOML",
                        help="analysis config ([preprocess], [glm], [roi], [stats]); "
                             "defaults are the paper's")
    parser.add_argument("--allow-incomplete", action="store_true",
                        help="exclude participants with a cut, missing or mismatched trial log "
                             "(or an incomplete design) from every measure and test, and name "
                             "them in the report and measures.csv, instead of stopping")
    add_force(parser)
    add_verbosity(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    from nirsflow.config import AnalysisConfig, load_toml
    from nirsflow.errors import UserError
    from nirsflow.io.output import claim_output
    from nirsflow.io.study_folder import discover_study
    from nirsflow.study import analyse_study

    config = AnalysisConfig()
    if args.config:
        config = load_toml(args.config, AnalysisConfig)
        roi_map = config.roi.map
        if roi_map is not None and not roi_map.is_absolute():  # relative to the config file
            roi = config.roi.model_copy(update={"map": Path(args.config).parent / roi_map})
            config = config.model_copy(update={"roi": roi})
    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}",
                        hint="give a number of processes, e.g. --workers 2")
    study = discover_study(args.study, roi_map=config.roi.map)  # bad input first, one line
    inputs = [("study folder", args.study)] + ([("config", args.config)] if args.config else [])
    if config.roi.map is not None:
        inputs.append(("ROI map", config.roi.map))
    with claim_output(args.out, command="analyse-study", kind="dir", force=args.force,
                      inputs=inputs, expected_bytes=(5 + 2 * len(study.participants)) * 2**20):
        out = analyse_study(study, args.out, config=config, workers=args.workers,
                            progress=not args.quiet, allow_incomplete=args.allow_incomplete,
                            dask_address=args.dask)
    print(f"written: {out}/ (report.html, tables/, figures/, participants/, config.json)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return main_for(build_parser, run, argv)


if __name__ == "__main__":
    sys.exit(main())
