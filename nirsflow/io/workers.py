"""Worker processes that never outlive the command that started them.

A process-pool worker whose parent is killed (SIGKILL gives the parent no
chance to stop its pool) would live on and could write beside a resumed run.
:func:`die_with_parent`, called in the pool's initializer, makes the worker
exit with its parent: the kernel's ``PR_SET_PDEATHSIG`` (Linux ``prctl(2)``)
sends it SIGKILL when the parent dies, and a watchdog thread that polls
``os.getppid()`` covers the cases prctl does not (other systems; a parent
thread, not the process, that started the worker exiting).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading

__all__ = ["die_with_parent", "init_worker"]

_PR_SET_PDEATHSIG = 1
_WATCHDOG_S = 0.5


def _prctl_pdeathsig(parent: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        ok = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
    if ok and os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)
    return ok


def _watch(parent: int) -> None:
    ev = threading.Event()
    while not ev.wait(_WATCHDOG_S):
        if os.getppid() != parent:
            os._exit(1)


def die_with_parent() -> None:
    """Make this process exit when its parent process dies (call in a worker initializer)."""
    parent = os.getppid()
    _prctl_pdeathsig(parent)
    threading.Thread(target=_watch, args=(parent,), name="die-with-parent", daemon=True).start()


def init_worker(*initializers_and_args) -> None:
    """Pool initializer: :func:`die_with_parent`, then ``fn(*args)`` for each ``(fn, args)`` given."""
    die_with_parent()
    for fn, args in initializers_and_args:
        fn(*args)
