"""Atomic writers leave either the complete new output or the old one, never a mix."""

from __future__ import annotations

import os
import stat

import pytest

from nirsflow.io import atomic_dir, atomic_path, atomic_write_text


def test_atomic_write_text_replaces_and_uses_umask_mode(tmp_path):
    dest = tmp_path / "a" / "x.txt"
    atomic_write_text(dest, "one")
    atomic_write_text(dest, "two")
    assert dest.read_text() == "two"
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(dest.stat().st_mode) == 0o666 & ~mask
    assert [p.name for p in dest.parent.iterdir()] == ["x.txt"]


def test_atomic_path_failure_keeps_old_file_and_leaves_no_temp(tmp_path):
    dest = tmp_path / "x.csv"
    dest.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(dest) as tmp:
        assert tmp.suffix == ".csv"
        tmp.write_text("half")
        raise RuntimeError("writer died")
    assert dest.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]


def test_atomic_dir_swaps_in_complete_folder_only(tmp_path):
    dest = tmp_path / "results"
    with atomic_dir(dest) as tmp:
        (tmp / "a.txt").write_text("1")
    assert (dest / "a.txt").read_text() == "1"
    with pytest.raises(ValueError), atomic_dir(dest) as tmp:
        (tmp / "b.txt").write_text("2")
        raise ValueError("analysis failed")
    assert sorted(p.name for p in dest.iterdir()) == ["a.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["results"]
    with atomic_dir(dest) as tmp:
        (tmp / "c.txt").write_text("3")
    assert sorted(p.name for p in dest.iterdir()) == ["c.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["results"]
