"""What every command shares: argument parsing that fails in one line, logging
set-up, and the translation of :class:`nirsflow.errors.UserError` into one line
on stderr with exit status 2 (no traceback)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence

from nirsflow.errors import UserError

EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_verbosity(parser: argparse.ArgumentParser) -> None:
    """``-v``/``-q`` options shared by every command."""
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")


def configure_logging(verbose: int = 0, quiet: bool = False) -> None:
    """Send library logs to stderr; MNE's own chatter is kept at WARNING."""
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)
    import mne

    mne.set_log_level("DEBUG" if verbose > 1 else "WARNING")


def run_command(fn: Callable[[argparse.Namespace], int | None], args: argparse.Namespace) -> int:
    """Run ``fn(args)``; a :class:`UserError` becomes one line on stderr and exit 2."""
    configure_logging(getattr(args, "verbose", 0), getattr(args, "quiet", False))
    try:
        rc = fn(args)
    except UserError as err:
        print(f"error: {err.one_line()}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0 if rc is None else int(rc)


def main_for(
    build_parser: Callable[[], argparse.ArgumentParser],
    fn: Callable[[argparse.Namespace], int | None],
    argv: Sequence[str] | None = None,
) -> int:
    """Parse ``argv`` with ``build_parser()`` and run ``fn`` through :func:`run_command`."""
    args = build_parser().parse_args(argv)
    return run_command(fn, args)
