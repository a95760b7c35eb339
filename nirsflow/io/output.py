"""One output policy for every command: where a command may write, and one writer at a time.

The rule (README, "Where commands write"):

- A command writes only into a path that is **new**, **empty** (an empty
  folder or a 0-byte file), or a **previous result of the same command**,
  recognised by the marker it wrote there (``.nirsflow-output.json`` inside
  an output folder; for a single output file, a recogniser the command gives,
  e.g. the MCAP header of a trial log). Anything else is refused before any
  work starts.
- A previous result is replaced only with ``force=True`` (``--force``);
  ``resume=True`` (``run-study``) completes one in place instead.
- No output inside an input, and no input inside an output.
- One writer per output: an exclusive OS lock (:func:`fcntl.flock`) on the
  lock file ``.NAME.lock`` beside the output, released by the kernel when the
  process dies, so a killed run never leaves a stale lock; a second writer is
  refused at once.
- Destinations that are read-only or lack room for the expected size are
  refused up front (:func:`check_space`).

Every refusal is a :class:`nirsflow.errors.UserError` (one line, exit 2).

Use::

    with claim_output(args.out, command="analyse-study", kind="dir",
                      force=args.force, inputs=[args.study]) as claim:
        ...                       # the long work
        with atomic_dir(claim.path) as tmp:
            ...                   # write the results
            write_marker(tmp, "analyse-study")
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ..errors import UserError
from ._atomic import atomic_write_text

__all__ = ["MARKER", "OutputClaim", "OutputLock", "check_output", "check_space",
           "claim_output", "lock_output", "read_marker", "remove_stale_temps", "write_marker"]

MARKER = ".nirsflow-output.json"
"""Name of the marker a command writes into the output folder it made."""

OutputKind = Literal["dir", "file"]


@dataclass(frozen=True)
class OutputClaim:
    """An output path a command may write, held under its lock.

    Attributes
    ----------
    path : Path
        The output.
    command : str
        The command that claims it.
    previous : bool
        A previous result of this command is there (it is being resumed or,
        with ``force``, replaced).
    marker : dict or None
        The marker found in a previous output folder.
    """

    path: Path
    command: str
    previous: bool = False
    marker: dict | None = field(default=None, repr=False)


def read_marker(folder: str | os.PathLike) -> dict | None:
    """The marker a command left in ``folder``, or None (none, or not ours)."""
    p = Path(folder) / MARKER
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return data if isinstance(data, dict) and isinstance(data.get("command"), str) else None


def write_marker(folder: str | os.PathLike, command: str, **extra: object) -> None:
    """Mark ``folder`` as made by ``command`` (deterministic content: no time stamp)."""
    body = {"command": command, "nirsflow_output": 1, **extra}
    atomic_write_text(Path(folder) / MARKER, json.dumps(body, indent=2, sort_keys=True) + "\n")


def _inside(a: Path, b: Path) -> bool:
    """Whether ``a`` is ``b`` or lies inside it (both resolved)."""
    return a == b or b in a.parents


def _refuse(path: Path, command: str, what: str, hint: str) -> UserError:
    return UserError(f"{command} will not write here: {what}", path=path, hint=hint)


def check_output(
    path: str | os.PathLike,
    *,
    command: str,
    kind: OutputKind,
    force: bool = False,
    resume: bool = False,
    inputs: Iterable[str | os.PathLike | tuple[str, str | os.PathLike]] = (),
    recognise: Callable[[Path], bool] | None = None,
) -> OutputClaim:
    """Apply the output policy to ``path`` (see the module docstring); nothing is written.

    Parameters
    ----------
    path : path
        The output (a folder for ``kind="dir"``, a file for ``kind="file"``).
    command : str
        The command's name, as written into and read from the marker.
    force : bool
        Allow replacing a previous result of ``command``.
    resume : bool
        Allow completing a previous result of ``command`` in place.
    inputs : paths, or (label, path) pairs
        The command's inputs; the output may not lie inside one nor contain
        one. The label (e.g. ``"study folder"``) names the input in messages.
    recognise : callable, optional
        For ``kind="file"``: whether an existing file is a previous result of
        ``command`` (its own header, say). Without it no existing file is.

    Raises
    ------
    UserError
        The path holds something else, is the wrong kind, lies inside an
        input (or holds one), or is a previous result and neither ``force``
        nor ``resume`` is given.
    """
    path = Path(path)
    res = path.resolve()
    for inp in inputs:
        label, inp = inp if isinstance(inp, tuple) else ("input", inp)
        i = Path(inp).resolve()
        if _inside(res, i):
            raise _refuse(path, command, f"it lies inside the {label} {inp}",
                          f"give an output path outside the {label}")
        if _inside(i, res):
            raise _refuse(path, command, f"the output would replace the {label} {inp}",
                          f"give an output path that does not hold the {label}")
    if not path.exists() and not path.is_symlink():
        for parent in res.parents:  # the first existing ancestor must be a folder
            if parent.exists():
                if not parent.is_dir():
                    raise _refuse(path, command, f"{parent} is a file, not a folder",
                                  "give an output path under a folder")
                break
        return OutputClaim(path, command)
    if kind == "dir":
        if not path.is_dir():
            raise _refuse(path, command, "it is a file, and the output is a folder",
                          "give a new or empty folder")
        entries = [p.name for p in path.iterdir()]
        if not entries:
            return OutputClaim(path, command)
        marker = read_marker(path)
        if marker is None or marker["command"] != command:
            made = "" if marker is None else f" (made by {marker['command']})"
            raise _refuse(path, command, f"the folder is not empty and not a previous "
                          f"{command} result{made}", "give a new or empty folder")
        if not (force or resume):
            raise _refuse(path, command, f"it holds a previous {command} result",
                          "add --force to replace it, or give a new folder")
        return OutputClaim(path, command, previous=True, marker=marker)
    if path.is_dir():
        raise _refuse(path, command, "it is a folder, and the output is a file",
                      "give a file name")
    if not path.is_file():
        raise _refuse(path, command, "it is not a regular file", "give a new file name")
    if path.stat().st_size == 0:
        return OutputClaim(path, command)
    if recognise is None or not recognise(path):
        raise _refuse(path, command, f"the file exists and is not a previous {command} result",
                      "give a new file name")
    if not force:
        raise _refuse(path, command, f"it holds a previous {command} result",
                      "add --force to replace it, or give a new file name")
    return OutputClaim(path, command, previous=True)


def _existing_ancestor(path: Path) -> Path:
    p = path.resolve()
    while not p.exists():
        p = p.parent
    return p


def check_space(path: str | os.PathLike, expected_bytes: int, *, command: str) -> None:
    """Refuse a read-only destination, or one with less free space than ``expected_bytes``.

    Raises
    ------
    UserError
        The nearest existing folder of ``path`` is not writable, or its file
        system has less than ``expected_bytes`` (plus 1 %) free.
    """
    path = Path(path)
    base = _existing_ancestor(path if not path.is_file() else path.parent)
    if not base.is_dir():
        base = base.parent
    if not os.access(base, os.W_OK | os.X_OK):
        raise UserError(f"{command} cannot write here: {base} is read-only", path=path,
                        hint="choose an output on a writable disk")
    try:
        free = shutil.disk_usage(base).free
    except OSError:
        return
    if expected_bytes > 0 and free < expected_bytes * 1.01:
        raise UserError(f"{command} needs about {_mib(expected_bytes)} but the disk has "
                        f"{_mib(free)} free", path=path,
                        hint="free some space or choose an output on another disk")


def _mib(n: float) -> str:
    return f"{n / 2**20:.1f} MiB"


class OutputLock:
    """An exclusive :func:`fcntl.flock` on ``.NAME.lock`` beside ``path``.

    The lock file is removed when the lock is released; a kernel lock dies
    with its process, so a killed run never blocks the next one. After taking
    the lock the file is checked to still be the one at the lock path (another
    process may have removed it in between), else the lock is taken again.
    """

    def __init__(self, path: str | os.PathLike, *, command: str) -> None:
        self.path = Path(path)
        self.command = command
        self.lock_path = self.path.parent / f".{self.path.name}.lock"
        self._fd: int | None = None

    def acquire(self) -> None:
        self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                holder = _read_pid(fd)
                os.close(fd)
                if err.errno in (errno.EWOULDBLOCK, errno.EACCES):
                    who = f" (process {holder})" if holder else ""
                    raise UserError(f"another {self.command} is writing here{who}",
                                    path=self.path,
                                    hint="wait for it to finish or give another output") from None
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                self._fd = fd
                return
            os.close(fd)  # the file was removed by its previous holder: lock the new one

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.lock_path)
        os.close(self._fd)  # closing releases the flock
        self._fd = None

    def __enter__(self) -> OutputLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _read_pid(fd: int) -> str:
    try:
        return os.pread(fd, 32, 0).decode().strip()
    except OSError:
        return ""


@contextlib.contextmanager
def lock_output(path: str | os.PathLike, *, command: str) -> Iterator[OutputLock]:
    """Hold the single-writer lock of ``path`` (see :class:`OutputLock`)."""
    lock = OutputLock(path, command=command)
    try:
        lock.acquire()
    except PermissionError as err:
        raise UserError(f"{command} cannot write here ({err.strerror})", path=path,
                        hint="choose an output on a writable disk") from None
    try:
        yield lock
    finally:
        lock.release()


@contextlib.contextmanager
def claim_output(
    path: str | os.PathLike,
    *,
    command: str,
    kind: OutputKind,
    force: bool = False,
    resume: bool = False,
    inputs: Iterable[str | os.PathLike | tuple[str, str | os.PathLike]] = (),
    recognise: Callable[[Path], bool] | None = None,
    expected_bytes: int = 0,
) -> Iterator[OutputClaim]:
    """Check ``path`` against the output policy, check room, and hold its lock.

    The policy is checked again once the lock is held (another writer may
    have finished in between). See :func:`check_output` for the parameters.
    """
    inputs = list(inputs)
    kw = dict(command=command, kind=kind, force=force, resume=resume, inputs=inputs,
              recognise=recognise)
    check_output(path, **kw)
    check_space(path, expected_bytes, command=command)
    with lock_output(path, command=command):
        claim = check_output(path, **kw)
        remove_stale_temps(path)
        yield claim


def remove_stale_temps(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary folders a killed writer of ``path`` left beside it.

    Call only while holding ``path``'s lock: then every ``.NAME.*`` folder
    (:func:`nirsflow.io.atomic_dir`'s build and ``.old`` folders) is stale.
    Temporary files are kept: a killed ``run-trial``'s partial log stays
    readable under its temporary name.
    """
    path = Path(path)
    removed = []
    for p in path.parent.glob(f".{glob_escape(path.name)}.*"):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def glob_escape(name: str) -> str:
    """``name`` with glob metacharacters escaped."""
    import glob

    return glob.escape(name)
