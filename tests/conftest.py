"""Shared fixtures: where the real recordings and the seed paper are, and small helpers."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _no_root_log_handler_left_behind():
    """Drop the root stderr handler a command's ``main()`` installs during a test.

    ``cli._common.configure_logging`` (``logging.basicConfig(force=True)``) gives the
    root logger a ``StreamHandler`` on the ``sys.stderr`` of that moment: inside a
    test, pytest's capture stream, closed once the test ends. Left in place, every
    later log record in the same worker fails on it and logging prints a
    "--- Logging error ---" traceback into whichever test is running then (it once
    broke the progress-bar test of ``test_run_trial_cli.py``). pytest's own capture
    handlers are subclasses and are left alone.
    """
    root = logging.getLogger()
    before = set(root.handlers)
    yield
    for handler in list(root.handlers):
        if type(handler) is logging.StreamHandler and handler not in before:
            root.removeHandler(handler)


#: Real device recordings, kept in the repository (origin and licence of each
#: file in ``tests/data/real-fnirs/README.md``); ``NIRSFLOW_REAL_FNIRS`` may
#: point to another copy of the same layout.
REAL_FNIRS = Path(os.environ.get("NIRSFLOW_REAL_FNIRS", ROOT / "tests" / "data" / "real-fnirs"))

#: The seed paper (Xu et al.), which the project may not redistribute: it is
#: looked for beside the clone, at ``../shared/seed/`` (where CI has it), or at
#: ``NIRSFLOW_SEED_PAPER``. Tests that need it skip when it is absent.
SEED_PAPER = Path(os.environ.get(
    "NIRSFLOW_SEED_PAPER", ROOT.parent / "shared" / "seed" / "000_7a7189ef3d8d99e7.txt"))


@pytest.fixture(scope="session")
def real_fnirs() -> Path:
    """The folder of real device recordings (read-only: tests copy before they change one)."""
    if not REAL_FNIRS.is_dir():
        pytest.fail(f"real recordings not found at {REAL_FNIRS}; unset NIRSFLOW_REAL_FNIRS "
                    "to use the copy in tests/data/real-fnirs")
    return REAL_FNIRS


@pytest.fixture(scope="session")
def seed_paper() -> Path:
    """The seed paper's text; the test is skipped (one line) when it is absent."""
    if not SEED_PAPER.is_file():
        pytest.skip(f"seed paper not found at {SEED_PAPER} (not redistributable; "
                    "set NIRSFLOW_SEED_PAPER)")
    return SEED_PAPER
