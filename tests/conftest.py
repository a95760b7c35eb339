"""Shared fixtures: where the real recordings are, and small helpers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]
REAL_FNIRS = Path(os.environ.get("NIRSFLOW_REAL_FNIRS", ROOT.parent / "shared" / "data" / "real-fnirs"))


@pytest.fixture(scope="session")
def real_fnirs() -> Path:
    """The folder of real device recordings (read-only; never copied into the project)."""
    if not REAL_FNIRS.is_dir():
        pytest.fail(f"real recordings not found at {REAL_FNIRS}; set NIRSFLOW_REAL_FNIRS")
    return REAL_FNIRS
