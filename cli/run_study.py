"""``run-study STUDY.toml --out DIR``: simulate a whole study (participants in parallel).

Thin wrapper over :func:`sim.study.run_study`; see ``docs/simulator-physio.md``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from cli._common import OneLineParser, add_verbosity, main_for


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="run-study",
        description="Simulate a study: synthetic participants, closed-loop trials (MCAP) and "
        "fNIRS sessions (SNIRF), in the BIDS-style layout analyse-study reads. Resumable.",
    )
    p.add_argument("study", help="study TOML (e.g. studies/quick/study.toml)")
    p.add_argument("--out", required=True, help="study folder to write (kept and completed)")
    p.add_argument("--workers", type=int, default=1, help="participants simulated at once")
    p.add_argument("--participants", type=int, default=None,
                   help="simulate only the first N participants")
    p.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="run on the Dask scheduler at ADDRESS (e.g. tcp://127.0.0.1:8786)")
    add_verbosity(p)
    return p


def run(args: argparse.Namespace) -> int:
    from sim.study import load_study, run_study

    config = load_study(args.study)
    done = run_study(config, args.out, workers=args.workers, participants=args.participants,
                     dask_address=args.dask, progress=not args.quiet)
    print(f"{len(done)} participants in {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return main_for(build_parser, run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
