"""Tests for the run-trial command: bad arguments, a full run, a run killed mid-way."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli.run_trial import main
from nirsflow.io.trial_log import read_trial_log

ROOT = Path(__file__).resolve().parents[1]

TINY_TOML = """
name = "tiny"
[[sections]]
kind = "corridor"
length = 5.0
turn = "left"
[[sections]]
kind = "narrow"
length = 2.0
clearance = 0.3
"""


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "cli.run_trial", *args]


@pytest.mark.parametrize(
    "argv",
    [
        ["--delay", "0.5", "--seed", "1", "--out", "x.mcap"],  # no modality
        ["--modality", "telepathic", "--delay", "0.5", "--seed", "1", "--out", "x.mcap"],
        ["--modality", "haptic", "--delay", "half", "--seed", "1", "--out", "x.mcap"],
        ["--modality", "haptic", "--delay", "-1", "--seed", "1", "--out", "x.mcap"],
        ["--modality", "haptic", "--delay", "0.5", "--seed", "-3", "--out", "x.mcap"],
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err


@pytest.mark.parametrize(
    "extra",
    [
        ["--facility", "no-such-facility.toml"],
        ["--facility", "no-such-preset"],
        ["--out-suffix-check"],
    ],
)
def test_bad_inputs_are_user_errors(tmp_path, extra, capsys):
    out = tmp_path / "t.mcap"
    args = ["--modality", "egocentric", "--delay", "0", "--seed", "1", "--out", str(out)]
    if extra == ["--out-suffix-check"]:
        args[-1] = str(tmp_path / "t.txt")
    else:
        args += extra
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error:")
    assert not out.exists() and not (tmp_path / "t.txt").exists()


def test_full_run_prints_a_one_line_summary(tmp_path):
    fac = tmp_path / "tiny.toml"
    fac.write_text(TINY_TOML)
    out = tmp_path / "run.mcap"
    proc = subprocess.run(
        _cli("--modality", "exocentric", "--delay", "0.2", "--seed", "5", "--participant", "07",
             "--facility", str(fac), "--out", str(out)),
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    assert "collision rate" in lines[0] and "RMSE" in lines[0] and "time" in lines[0]
    log = read_trial_log(out)
    assert not log.truncated
    assert log.trial["participant"] == "07" and log.trial["modality"] == "exocentric"
    assert list(log.sync["event"])[-1] == "target_reached"


def test_killed_run_leaves_a_readable_log(tmp_path):
    out = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        _cli("--modality", "egocentric", "--delay", "0.5", "--seed", "3", "--facility", "default",
             "--no-progress", "--out", str(out)),
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:  # wait for a few flushed chunks (one per sim second)
            if out.exists() and out.stat().st_size > 60_000:
                break
            time.sleep(0.2)
        time.sleep(1.0)
        assert proc.poll() is None, "the trial ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = read_trial_log(out)
    assert log.truncated
    t = log.state.t
    assert len(t) > 90  # more than a second of 90 Hz state survived
    assert t[0] == 0.0 and np.allclose(np.diff(t), 1 / 90, atol=1e-6)  # no hole up to the cut
    assert log.trial["delay"] == 0.5
    assert list(log.sync["event"])[0] == "trial_start"
