"""``nirsflow``: work on one recording (``qc``, ``preprocess``, ``glm``) or compare results (``compare``).

Each subcommand lives in ``cli/commands/<name>.py`` and defines ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Sequence

from ._common import OneLineParser, add_verbosity, run_command

SUBCOMMANDS = ("qc", "preprocess", "glm", "compare", "render-video", "import-nirs")


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="nirsflow", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name in SUBCOMMANDS:
        if importlib.util.find_spec(f"cli.commands.{name.replace('-', '_')}") is None:
            continue  # only while a subcommand is being built
        mod = importlib.import_module(f"cli.commands.{name.replace('-', '_')}")
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        add_verbosity(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_command(args._run, args)


if __name__ == "__main__":
    sys.exit(main())
