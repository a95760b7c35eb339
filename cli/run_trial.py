"""``run-trial``: fly one simulated trial and write its MCAP log.

    run-trial --modality haptic --delay 0.5 --seed 2026 --participant 01 --out trial.mcap

Prints a progress bar over simulated seconds and a one-line summary
(completion time, collision rate, RMSE). Bad arguments: one line, exit 2.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from nirsflow.errors import UserError
from nirsflow.vocabulary import MODALITIES

from ._common import OneLineParser, add_force, add_verbosity, main_for, trial_output


def _delay(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= 10.0):
        raise argparse.ArgumentTypeError(f"delay must be between 0 and 10 s, got {text}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="run-trial", description=__doc__.splitlines()[0])
    parser.add_argument("--modality", required=True, choices=MODALITIES)
    parser.add_argument("--delay", required=True, type=_delay, help="condition delay D, s")
    parser.add_argument("--seed", required=True, type=_non_negative_int, help="study seed")
    parser.add_argument("--participant", default="01", help="participant label (default 01)")
    parser.add_argument(
        "--participant-index", type=_non_negative_int, default=None,
        help="index used in the seeds (default: the label's number, else 0)",
    )
    parser.add_argument("--run", type=_non_negative_int, default=1, help="run number (default 1)")
    parser.add_argument(
        "--facility", default=None,
        help="facility TOML or preset name (default: the trial config's, 'default')",
    )
    parser.add_argument("--config", type=Path, default=None, help="TrialConfig TOML")
    parser.add_argument("--out", required=True, type=Path, help="output .mcap file")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--render", action="store_true",
        help="also log the screens as JPEG: /camera/ego/image (ROV camera) and, exocentric, "
             "/camera/exo/image (the map's render at the DAVS pose), 10 Hz",
    )
    add_force(parser)
    add_verbosity(parser)
    return parser


def _run(args: argparse.Namespace) -> int:
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's import chatter (MUJOCO_GL)
    from nirsflow.config import load_toml
    from sim.trial import TrialConfig, TrialSpec, run_trial
    from sim.trial_config import resolve_facility

    if args.out.suffix != ".mcap":
        raise UserError("output must end in .mcap", path=args.out)
    if args.out.is_dir():
        raise UserError("output is a folder", path=args.out, hint="give a file name ending in .mcap")
    if not args.out.parent.exists():
        raise UserError("output folder does not exist", path=args.out.parent)
    cfg = TrialConfig() if args.config is None else load_toml(args.config, TrialConfig)
    if args.facility is not None:
        facility = args.facility
        if facility.endswith(".toml") and not Path(facility).is_file():
            raise UserError("facility file not found", path=facility)
        cfg = cfg.model_copy(update={"facility": resolve_facility(facility)})
    index = args.participant_index
    if index is None:
        index = int(args.participant) if args.participant.isdigit() else 0
    spec = TrialSpec(
        participant=args.participant,
        participant_index=index,
        run=args.run,
        modality=args.modality,
        delay_s=args.delay,
        study_seed=args.seed,
    )
    facility_toml = args.facility if args.facility and args.facility.endswith(".toml") else None
    with trial_output(args.out, force=args.force, inputs=[args.config, facility_toml]) as tmp:
        summary = run_trial(spec, config=cfg, out=tmp, progress=not args.no_progress, render=args.render)
    status = ("target reached" if summary.complete
              else f"timed out after {summary.duration_s:.0f} s, target not reached")
    print(f"{args.out}: {status}; {summary.one_line()}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``run-trial`` console script."""
    return main_for(build_parser, _run, argv)


if __name__ == "__main__":
    sys.exit(main())
