"""``run-session`` killed for real (SIGKILL) after trial 5 and started again (issue 15, Checks: resume).

The session runs as its own process (``python -m cli.run_session``, the
synthetic operator on the simulated clock: the protocol's unattended dry run),
is killed with SIGKILL as soon as trial 6 has started — trial 5's final log is
there, trial 6's log is a hidden partial — and the same command is run again.
The folder must then hold every trial's log byte-equal to an uninterrupted
session's (the reference is run in this process with the same command line),
the same ``events.tsv``, and the killed attempt kept under ``aborted/``
marked ``interrupted``.

Kept short as tests/test_session_cli.py keeps it: the ``small`` facility,
camera stations only, trials cut at 1 s of simulated time (still long enough that
the kill lands inside trial 6), no practice, no LSL.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import tomli_w

from cli.run_session import main
from sim.session import session_paths

ROOT = Path(__file__).resolve().parents[1]
STUDY = {
    "study": {"seed": 11, "participants": 2, "modalities": ["egocentric", "haptic"],
              "delays_s": [0.0, 0.1, 0.2, 0.3, 0.5, 1.0]},
    "protocol": {"baseline_s": 5.0, "rest_s": 5.0, "end_rest_s": 5.0},
    "trial": {"facility": "small", "timeout_s": 1.0},
}
PARTICIPANT = 2


def _argv(toml: Path, out: Path) -> list[str]:
    return [str(toml), "--participant", f"{PARTICIPANT:02d}", "--out", str(out), "--input", "synthetic",
            "--no-lsl", "--no-practice", "-q"]


def _logs(out: Path) -> dict[str, bytes]:
    beh = session_paths(out, PARTICIPANT).beh
    return {p.name: p.read_bytes() for p in sorted(beh.glob("*_beh.mcap"))}


def _kill_when_trial_6_starts(cmd: list[str], paths, timeout_s: float = 120.0) -> None:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        t_end = time.monotonic() + timeout_s
        while not paths.partial(6).is_file():
            if proc.poll() is not None:
                pytest.fail(f"run-session ended (rc {proc.returncode}) before trial 6: "
                            f"{proc.stderr.read().decode()[-500:]}")
            if time.monotonic() > t_end:
                pytest.fail("trial 6 did not start in time")
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


def test_sigkilled_session_resumes_to_the_uninterrupted_folder(tmp_path):
    toml = tmp_path / "study.toml"
    toml.write_text(tomli_w.dumps(STUDY))

    whole = tmp_path / "whole"
    assert main(_argv(toml, whole)) == 0
    reference = _logs(whole)
    assert len(reference) == 12

    killed = tmp_path / "killed"
    paths = session_paths(killed, PARTICIPANT)
    _kill_when_trial_6_starts([sys.executable, "-m", "cli.run_session", *_argv(toml, killed)], paths)
    # the kill landed after trial 5 and inside trial 6: five finished logs, one partial
    assert sorted(_logs(killed)) == sorted(reference)[:5]
    assert paths.partial(6).is_file()
    assert all(_logs(killed)[name] == reference[name] for name in _logs(killed))

    rc = subprocess.run([sys.executable, "-m", "cli.run_session", *_argv(toml, killed)], cwd=ROOT,
                        env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")),
                        capture_output=True, text=True, timeout=300)
    assert rc.returncode == 0, rc.stderr[-800:]
    assert "sub-02: 12 of 12 trials done" in rc.stdout

    resumed = _logs(killed)
    assert sorted(resumed) == sorted(reference)
    for name, data in reference.items():
        assert resumed[name] == data, f"{name} differs from the uninterrupted session's"
    assert paths.events_tsv.read_bytes() == session_paths(whole, PARTICIPANT).events_tsv.read_bytes()
    assert not paths.partial(6).exists()
    record = json.loads(paths.session_json.read_text())
    assert [(a["run"], a["status"]) for a in record["attempts"]] == [(6, "interrupted")]
    assert (paths.sub / record["attempts"][0]["log"]).is_file()
    assert [s["status"] for s in record["steps"]] == ["done"] * len(record["steps"])
