"""Shared fixtures: where the real recordings and the seed paper are, and small helpers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]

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
