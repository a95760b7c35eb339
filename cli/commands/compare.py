"""``nirsflow compare RESULTS [RESULTS ...] --paper PAPER.toml [--out comparison.md [--force]]``."""

from __future__ import annotations

import argparse
import logging
import sys

HELP = ("set analysed study results beside a paper's values, claim by claim "
        "(direction, significance, size; bootstrap and across-seed stability)")

logger = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", nargs="+", metavar="RESULTS",
                        help="analyse-study --out folder(s) (or folders holding measures.csv and "
                             "tests.csv); several: the same study run with different seeds")
    parser.add_argument("--paper", required=True, metavar="TOML",
                        help="paper-values file (e.g. studies/subsea-davs/paper_values.toml)")
    parser.add_argument("--out", metavar="FILE.md", help="write the markdown here (else stdout)")
    parser.add_argument("--force", action="store_true",
                        help="replace an earlier 'nirsflow compare' file (never other files)")
    parser.add_argument("--calibrated", action="append", default=[], metavar="MEASURE",
                        help="a measure whose modality effects the simulator sets by hand "
                             "(its claims are counted apart); repeatable")
    parser.add_argument("--bootstrap", type=int, default=200, metavar="N",
                        help="participant-bootstrap replicates per verdict (0: none; default 200)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")


def run(args: argparse.Namespace) -> int:
    from nirsflow.compare import compare
    from nirsflow.errors import UserError
    from nirsflow.io import atomic_write_text
    from nirsflow.io.output import claim_output

    if args.bootstrap < 0:
        raise UserError(f"--bootstrap must be >= 0, got {args.bootstrap}")

    def comparison() -> str:
        return compare(args.results, args.paper, calibrated=args.calibrated,
                       n_boot=args.bootstrap, seed=args.seed, progress=sys.stderr.isatty())

    if not args.out:
        sys.stdout.write(comparison())
        return 0
    inputs = [("results", r) for r in args.results] + [("paper values", args.paper)]
    with claim_output(args.out, command="compare", kind="file", force=args.force,
                      inputs=inputs, recognise=_is_comparison):
        atomic_write_text(args.out, comparison())
    logger.info("wrote %s", args.out)
    return 0


def _is_comparison(path) -> bool:
    """An earlier ``nirsflow compare`` file: its first line is the comparison's title."""
    from nirsflow.compare.render import TITLE

    with open(path, encoding="utf-8", errors="replace") as f:
        return f.readline().rstrip("\n") == TITLE
