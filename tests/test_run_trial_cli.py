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
    # a 2 s delay: a long trial (move and wait), so the kill falls inside it
    proc = subprocess.Popen(
        _cli("--modality", "egocentric", "--delay", "2.0", "--seed", "3", "--facility", "default",
             "--no-progress", "--out", str(out)),
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 300
        first, parts = None, []
        while time.monotonic() < deadline:  # the scene, then a few flushed chunks (one per sim second)
            parts = sorted(tmp_path.glob(".killed.mcap.*.mcap"))  # written under a temp name (issue 14)
            size = parts[0].stat().st_size if parts else 0
            if first is None and size > 0:
                first = size
            if first is not None and size > first + 20_000:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the trial ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not out.exists()  # renamed into place only once complete (issue 14)
    log = read_trial_log(parts[0])  # the partial log stays readable under its temp name
    assert log.truncated
    t = log.state.t
    assert len(t) > 90  # more than a second of 90 Hz state survived
    assert t[0] == 0.0 and np.allclose(np.diff(t), 1 / 90, atol=1e-6)  # no hole up to the cut
    assert log.trial["delay"] == 2.0
    assert list(log.sync["event"])[0] == "trial_start"


# --- --render and the trial video --------------------------------------------------------


def test_render_logs_both_screens_as_jpeg_at_10_hz_and_the_video_shows_them(tmp_path, monkeypatch):
    import io

    import av
    from jsonschema import Draft202012Validator
    from mcap.reader import make_reader
    from PIL import Image

    from cli.nirsflow_cmd import main as nirsflow_main
    from nirsflow.io.schemas import SCHEMAS
    from nirsflow.io.trial_log import iter_trial_images
    from sim.camera import RovCamera

    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    toml = tmp_path / "trial.toml"
    toml.write_text('facility = "small"\ntimeout_s = 2.0\n')
    out = tmp_path / "r.mcap"
    assert main(["--modality", "exocentric", "--delay", "0.5", "--seed", "4", "--config", str(toml),
                 "--render", "--no-progress", "--out", str(out)]) == 0
    frames = list(iter_trial_images(out))
    by = {c: [(t, j) for topic, t, j in frames if topic == f"/camera/{c}/image"] for c in ("ego", "exo")}
    for cam in ("ego", "exo"):
        t = np.array([t for t, _ in by[cam]]) / 1e9
        assert len(t) >= 15 and np.allclose(np.diff(t), 0.1, atol=1e-9)  # 10 Hz, every frame
        img = np.asarray(Image.open(io.BytesIO(by[cam][0][1])))
        assert img.shape == (240, 320, 3) and img.std() > 5  # a picture, not a blank
    validator = Draft202012Validator(SCHEMAS["foxglove.CompressedImage"])
    with open(out, "rb") as f:
        for _, _, m in make_reader(f).iter_messages(topics=["/camera/ego/image", "/camera/exo/image"]):
            import json

            msg = json.loads(m.data)
            validator.validate(msg)
            assert msg["format"] == "jpeg"
    # the ego frame is the ROV camera's frame of the pose the station had (telemetry 0.25 s late):
    # MuJoCo's render of that logged pose, JPEG-compressed
    log = read_trial_log(out)
    t0, jpeg = by["ego"][5]
    k = np.flatnonzero(log.state.t <= t0 / 1e9 - 0.25 + 1e-9)[-1]
    with RovCamera(_small_facility(4)) as cam:
        truth = cam.render(log.state.position[k], log.state.orientation[k]).rgb.astype(float)
    got = np.asarray(Image.open(io.BytesIO(jpeg)), dtype=float)
    assert np.abs(got - truth).mean() < 4.0  # JPEG q85 error
    # the video: one frame per screen time, ego | exo side by side over the suit strip
    video = tmp_path / "r.mp4"
    assert nirsflow_main(["render-video", str(out), "--out", str(video), "--no-progress"]) == 0
    with av.open(str(video)) as c:
        decoded = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(decoded) == len(by["ego"])
    assert decoded[0].shape == (360, 640, 3)
    exo0 = np.asarray(Image.open(io.BytesIO(by["exo"][-1][1])), dtype=float)
    assert np.abs(decoded[-1][:240, 320:].astype(float) - exo0).mean() < 12.0  # H.264 over JPEG
    # a second run refuses to replace it without --force (the output policy)
    assert nirsflow_main(["render-video", str(out), "--out", str(video), "--no-progress"]) == 2
    assert nirsflow_main(["render-video", str(out), "--out", str(video), "--no-progress", "--force"]) == 0


def _small_facility(seed: int):
    from sim.trial_config import resolve_facility
    from sim.world import build_facility

    return build_facility(resolve_facility("small"), seed)


@pytest.mark.parametrize("timeout_s, status", [(120.0, "target reached"), (3.0, "timed out")])
def test_progress_bar_ends_full_with_the_outcome_and_the_label_reads_plainly(
        tmp_path, capsys, caplog, timeout_s, status):
    """Issue 16, point 3: the bar ends at the trial's length (not "120/600 20 %") with
    its outcome, and the per-trial line reads "participant 07, run 1: ..."."""
    import logging

    from sim.trial import TrialConfig, TrialSpec, run_trial

    fac = tmp_path / "tiny.toml"
    fac.write_text(TINY_TOML)
    spec = TrialSpec("07", 7, 1, "egocentric", 0.2, 5)
    with caplog.at_level(logging.INFO, logger="sim.trial"):
        summary = run_trial(spec, config=TrialConfig(facility=str(fac), timeout_s=timeout_s),
                            out=tmp_path / "t.mcap", progress=True)
    assert summary.complete == (status == "target reached")
    # the bar's last state; a log line may follow it on stderr (a root handler an earlier
    # command in the same process left behind: cli._common.configure_logging)
    bars = [ln for ln in capsys.readouterr().err.replace("\r", "\n").splitlines()
            if ln.count("|") >= 2]
    assert bars, "no progress bar on stderr"
    last = bars[-1]
    done, total = last.split("|")[2].split()[0].split("/")
    assert done == total and "100%" in last and status in last, last
    assert any(r.getMessage().startswith("participant 07, run 1: egocentric, delay 0.2 s: ")
               for r in caplog.records), [r.getMessage() for r in caplog.records]
