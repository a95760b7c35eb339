"""What every command shares: argument parsing that fails in one line, logging
set-up, and the translation of :class:`nirsflow.errors.UserError` into one line
on stderr with exit status 2 (no traceback)."""

from __future__ import annotations

import argparse
import contextlib
import errno
import logging
import struct
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from nirsflow.errors import UserError

EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line and exit with status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_force(parser: argparse.ArgumentParser) -> None:
    """``--force``: replace a previous result of the same command (never other files)."""
    parser.add_argument("--force", action="store_true",
                        help="replace a previous result of this command at the output "
                             "(never anything else)")


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def is_nirsflow_mcap(path: Path) -> bool:
    """Whether ``path`` is an MCAP file whose header names nirsflow as the writing library.

    The MCAP header record (opcode 0x01) follows the magic: a record length
    (uint64), then ``profile`` and ``library`` as uint32-prefixed strings
    (MCAP specification, "Header"); the trial-log writer sets ``library`` to
    ``nirsflow <version>``. That is the marker ``run-trial --force`` trusts.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(512)
    except OSError:
        return False
    if not head.startswith(_MCAP_MAGIC) or len(head) < 22 or head[8] != 0x01:
        return False
    try:
        at = 17
        (n_prof,) = struct.unpack_from("<I", head, at)
        at += 4 + n_prof
        (n_lib,) = struct.unpack_from("<I", head, at)
        library = head[at + 4: at + 4 + n_lib].decode("utf-8")
    except (struct.error, UnicodeDecodeError):
        return False
    return library.startswith("nirsflow")


@contextlib.contextmanager
def trial_output(out: Path, *, force: bool, inputs: Sequence[object] = ()) -> Iterator[Path]:
    """The output policy for one trial log: claim and lock ``out``, yield a temporary name.

    The log is written under the temporary name beside ``out`` and renamed
    into place once complete, so a killed run never damages an existing file
    (its partial log stays readable under the temporary name). An existing
    ``out`` is replaced only with ``--force`` and only if it is a nirsflow trial
    log (:func:`is_nirsflow_mcap`).
    """
    from nirsflow.io import atomic_path
    from nirsflow.io.output import claim_output

    with claim_output(out, command="run-trial", kind="file", force=force,
                      inputs=[i for i in inputs if i is not None],
                      recognise=is_nirsflow_mcap, expected_bytes=20 * 2**20):
        with atomic_path(out) as tmp:
            yield tmp


def add_verbosity(parser: argparse.ArgumentParser) -> None:
    """``-v``/``-q`` options shared by every command."""
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")


#: Loggers that speak once per file, fit or trial: quiet (WARNING) unless ``-v``.
PER_ITEM_LOGGERS = ("nirsflow.glm", "nirsflow.preprocess", "nirsflow.io.raw", "nirsflow.quality",
                    "nirsflow.motion", "nirsflow.mbll", "nirsflow.roi", "sim.trial")


def configure_logging(verbose: int = 0, quiet: bool = False) -> None:
    """Send library logs to stderr; MNE's own chatter is kept at WARNING.

    Default: INFO from the commands' stages, WARNING from the per-file /
    per-fit / per-trial loggers (:data:`PER_ITEM_LOGGERS`); ``-v`` shows their
    INFO lines too, ``-vv`` everything at DEBUG; ``-q`` warnings and errors only.
    """
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)
    for name in PER_ITEM_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING if verbose == 0 else logging.NOTSET)
    import mne

    mne.set_log_level("DEBUG" if verbose > 1 else "WARNING")


def run_command(fn: Callable[[argparse.Namespace], int | None], args: argparse.Namespace) -> int:
    """Run ``fn(args)``; a :class:`UserError` becomes one line on stderr and exit 2."""
    from tqdm.contrib.logging import logging_redirect_tqdm

    configure_logging(getattr(args, "verbose", 0), getattr(args, "quiet", False))
    try:
        with logging_redirect_tqdm():  # log lines print above the progress bars, not into them
            rc = fn(args)
    except UserError as err:
        print(f"error: {err.one_line()}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as err:  # disk full, read-only, permission: one line, nothing half written
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0 if rc is None else int(rc)


_OS_HINTS = {
    errno.ENOSPC: "the disk is full; free some space or write to another disk",
    errno.EDQUOT: "the disk quota is exceeded; free some space or write to another disk",
    errno.EROFS: "the file system is read-only; write to another disk",
    errno.EACCES: "permission denied; write somewhere you may write",
    errno.EPERM: "permission denied; write somewhere you may write",
}


def os_error_line(err: OSError) -> str:
    """An :class:`OSError` as ``PATH: WHAT; FIX`` (one line)."""
    where = err.filename if err.filename is not None else "(unknown file)"
    what = err.strerror or str(err)
    hint = _OS_HINTS.get(err.errno, "check the path and the disk; nothing was half written")
    return " ".join(f"{where}: {what}; {hint}".split())


def main_for(
    build_parser: Callable[[], argparse.ArgumentParser],
    fn: Callable[[argparse.Namespace], int | None],
    argv: Sequence[str] | None = None,
) -> int:
    """Parse ``argv`` with ``build_parser()`` and run ``fn`` through :func:`run_command`."""
    args = build_parser().parse_args(argv)
    return run_command(fn, args)
