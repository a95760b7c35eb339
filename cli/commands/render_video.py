"""``nirsflow render-video LOG.mcap --out trial.mp4``: a trial log as a video.

Ego and exo screens side by side, the suit's intensities as a torso diagram,
the delay and the time as text (:mod:`nirsflow.report.trial_video`); needs
a log recorded with ``run-trial --render``. The video is written under a
temporary name and renamed into place when complete; an existing file is
replaced only with ``--force``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from nirsflow.errors import UserError

from .._common import add_force

HELP = "render a trial log (run-trial --render) into an mp4 video"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="trial log (.mcap) recorded with run-trial --render")
    parser.add_argument("--out", required=True, type=Path, help="output video (.mp4)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_force(parser)


def _is_mp4(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(12)[4:8] == b"ftyp"


def run(args: argparse.Namespace) -> int:
    from nirsflow.io import atomic_path
    from nirsflow.io.output import claim_output
    from nirsflow.report.trial_video import render_trial_video

    if args.out.suffix != ".mp4":
        raise UserError("output must end in .mp4", path=args.out)
    if not args.log.is_file():
        raise UserError("trial log not found", path=args.log, hint="check the path")
    with claim_output(args.out, command="render-video", kind="file", force=args.force,
                      inputs=[("trial log", args.log)], recognise=_is_mp4), \
            atomic_path(args.out) as tmp:
        n = render_trial_video(args.log, tmp, progress=not args.no_progress)
    print(f"{args.out}: {n} frames")
    return 0
