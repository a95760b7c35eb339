"""Issue 14, points 1, 2 and 5: the output policy, single-writer locks, kills and OS faults.

Every case checks the exit status, that stderr is one line naming the path,
and that nothing outside the command's own output changed (sha256 of every
file under the test folder before and after). Commands run in-process except
where a real process boundary is the point (a lock held by another process,
SIGKILL).
"""

from __future__ import annotations

import errno
import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest
from test_run_study import digest, fake_run_trial, small_config

from cli._common import is_nirsflow_mcap
from cli.analyse_study import main as analyse_main
from cli.nirsflow_cmd import main as nirsflow_main
from cli.run_study import main as study_main
from cli.run_trial import main as trial_main
from nirsflow.errors import UserError
from nirsflow.io.output import MARKER, check_output, claim_output, read_marker, write_marker
from sim.study import run_study
from sim.trial_log_writer import TrialLogWriter

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent


def tree(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` (the 'nothing else changed' check)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def one_line(capsys, *names) -> str:
    """The error is one line (log warnings of the readers aside) naming ``names``."""
    err = capsys.readouterr().err.strip()
    lines = [ln for ln in err.splitlines() if not ln.startswith("WARNING ")]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for n in names:
        assert str(n) in lines[0], (n, lines[0])
    return lines[0]


def study_toml(path: Path, **study) -> Path:
    extra = "".join(f"{k} = {v}\n" for k, v in study.items())
    path.write_text('[study]\nname = "t"\nseed = 5\nparticipants = 2\n' + extra
                    + "[protocol]\nbaseline_s = 5.0\nrest_s = 10.0\nend_rest_s = 10.0\n"
                    + '[trial]\nfacility = "small"\n')
    return path


def mini_study(root: Path) -> Path:
    """Enough of a study folder for discovery (the refusals come before any reading of data)."""
    for sub in ("sub-01", "sub-02"):
        (root / sub / "nirs").mkdir(parents=True)
        (root / sub / "nirs" / f"{sub}_task-teleop_nirs.snirf").write_bytes(b"x")
        (root / sub / "nirs" / f"{sub}_task-teleop_events.tsv").write_text(
            "onset\tduration\ttrial_type\n10\t5\tegocentric/0.0\n")
    (root / "rois.toml").write_text('[rois]\nAPFC = ["S1_D1"]\n')
    return root


@pytest.fixture
def fake_runner(monkeypatch):
    import sim.study

    monkeypatch.setattr(sim.study, "_default_runner", lambda: fake_run_trial)


# --- 1. one output policy ---------------------------------------------------------------

def test_policy_new_empty_own_and_foreign(tmp_path):
    new = check_output(tmp_path / "a" / "b", command="x", kind="dir")
    assert not new.previous
    (tmp_path / "empty").mkdir()
    assert not check_output(tmp_path / "empty", command="x", kind="dir").previous
    own = tmp_path / "own"
    own.mkdir()
    write_marker(own, "x")
    with pytest.raises(UserError, match="add --force"):
        check_output(own, command="x", kind="dir")
    assert check_output(own, command="x", kind="dir", force=True).previous
    with pytest.raises(UserError, match="made by x"):  # another command's result
        check_output(own, command="y", kind="dir", force=True)
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "thesis.tex").write_text("years of work")
    with pytest.raises(UserError, match="not empty"):
        check_output(tmp_path / "theirs", command="x", kind="dir", force=True)
    f = tmp_path / "f.csv"
    f.write_text("a,b\n")
    with pytest.raises(UserError, match="not a previous"):
        check_output(f, command="x", kind="file", force=True, recognise=lambda p: False)
    with pytest.raises(UserError, match="lies inside the study folder"):
        check_output(tmp_path / "theirs" / "out", command="x", kind="dir",
                     inputs=[("study folder", tmp_path / "theirs")])
    with pytest.raises(UserError, match="would replace the study folder"):
        check_output(tmp_path, command="x", kind="dir", inputs=[("study folder", own)])


def test_analyse_study_refuses_foreign_folder_and_output_inside_the_study(tmp_path, capsys):
    study = mini_study(tmp_path / "STUDY")
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "notes.txt").write_text("keep me")
    before = tree(tmp_path)
    assert analyse_main([str(study), "--out", str(theirs), "-q"]) == 2
    one_line(capsys, theirs, "not empty")
    assert analyse_main([str(study), "--out", str(theirs), "--force", "-q"]) == 2
    one_line(capsys, theirs)
    assert analyse_main([str(study), "--out", str(study / "sub-01"), "--force", "-q"]) == 2
    one_line(capsys, study / "sub-01", "inside the study folder")
    assert tree(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["STUDY", "theirs"]  # no lock left


def test_run_study_refuses_a_bids_dataset_and_a_file(tmp_path, capsys, fake_runner):
    toml = study_toml(tmp_path / "s.toml")
    bids = tmp_path / "bids"
    (bids / "sub-01" / "nirs").mkdir(parents=True)
    (bids / "dataset_description.json").write_text('{"Name": "real", "BIDSVersion": "1.9.0"}')
    (bids / "participants.tsv").write_text("participant_id\nsub-01\n")
    (bids / "sub-01" / "nirs" / "sub-01_task-x_nirs.snirf").write_bytes(b"real data")
    (tmp_path / "file.txt").write_text("a file")
    before = tree(tmp_path)
    assert study_main([str(toml), "--out", str(bids), "-q"]) == 2
    one_line(capsys, bids, "not empty")
    assert study_main([str(toml), "--out", str(tmp_path / "file.txt"), "-q"]) == 2
    one_line(capsys, tmp_path / "file.txt", "is a file")
    assert study_main([str(toml), "--out", str(tmp_path / "s.toml" / "x"), "-q"]) == 2
    one_line(capsys, "s.toml")
    assert tree(tmp_path) == before


def test_run_trial_refuses_foreign_files_and_replaces_its_own_only_with_force(tmp_path, capsys):
    foreign = tmp_path / "other.mcap"
    foreign.write_bytes(b"\x89MCAP0\r\n" + b"\x01" + b"\0" * 40)  # an MCAP by another tool
    own = tmp_path / "own.mcap"
    with TrialLogWriter(own, trial={"modality": "haptic"}, route={
            "centerline": [[0, 0, 0], [1, 0, 0]], "target": {"center": [1, 0, 0], "radius": 0.5}}):
        pass
    assert is_nirsflow_mcap(own) and not is_nirsflow_mcap(foreign)
    before = tree(tmp_path)
    base = ["--modality", "haptic", "--delay", "0", "--seed", "1", "--no-progress", "-q"]
    assert trial_main([*base, "--out", str(foreign), "--force"]) == 2
    one_line(capsys, foreign, "not a previous run-trial result")
    assert trial_main([*base, "--out", str(own)]) == 2
    one_line(capsys, own, "--force")
    assert tree(tmp_path) == before


def test_glm_and_preprocess_refuse_existing_outputs(real_fnirs, tmp_path, capsys):
    rec = real_fnirs / "snirf" / "snirfsamples_Simple_Probe.snirf"
    table = tmp_path / "betas.csv"
    table.write_text("my,own,table\n1,2,3\n")
    folder = tmp_path / "pre"
    folder.mkdir()
    (folder / "keep.txt").write_text("x")
    before = tree(tmp_path)
    assert nirsflow_main(["glm", str(rec), "--out", str(table), "--force", "-q"]) == 2
    one_line(capsys, table, "not a previous glm result")
    assert nirsflow_main(["preprocess", str(rec), "--out", str(folder), "--force", "-q"]) == 2
    one_line(capsys, folder, "not empty")
    assert tree(tmp_path) == before


def test_compare_refuses_foreign_files_and_replaces_its_own_only_with_force(tmp_path, capsys):
    """``nirsflow compare --out``: the output policy of nirsflow.io.output (kind "file")."""
    results = ROOT / "studies" / "quick" / "expected"
    paper = ROOT / "studies" / "subsea-davs" / "paper_values.toml"
    base = ["compare", str(results), "--paper", str(paper), "--bootstrap", "0", "-q"]
    notes = tmp_path / "notes.md"
    notes.write_text("# my own notes\n\nkeep me\n")
    before = tree(tmp_path)
    assert nirsflow_main([*base, "--out", str(notes), "--force"]) == 2
    one_line(capsys, notes, "not a previous compare result")
    assert nirsflow_main([*base, "--out", str(notes)]) == 2
    one_line(capsys, notes)
    assert tree(tmp_path) == before
    inside = results / "comparison.md"  # never write into an input
    assert nirsflow_main([*base, "--out", str(inside)]) == 2
    one_line(capsys, inside)
    assert not inside.exists()

    own = tmp_path / "comparison.md"
    assert nirsflow_main([*base, "--out", str(own)]) == 0
    first = hashlib.sha256(own.read_bytes()).hexdigest()
    assert own.read_text().splitlines()[0] == "# Simulated study beside the paper"
    capsys.readouterr()
    assert nirsflow_main([*base, "--out", str(own)]) == 2
    one_line(capsys, own, "--force")
    assert hashlib.sha256(own.read_bytes()).hexdigest() == first
    own.write_text(own.read_text() + "\nstale line\n")  # an earlier, different comparison
    assert nirsflow_main([*base, "--out", str(own), "--force"]) == 0
    assert hashlib.sha256(own.read_bytes()).hexdigest() == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["comparison.md", "notes.md"]
    assert tree(tmp_path)["notes.md"] == before["notes.md"]


def test_preprocess_writes_its_marker_and_replaces_only_with_force(real_fnirs, tmp_path, capsys):
    rec = real_fnirs / "nirx" / "nirsport1_15_3_recording_w_saturation"
    out = tmp_path / "pre"
    assert nirsflow_main(["preprocess", str(rec), "--out", str(out), "-q"]) == 0
    assert read_marker(out)["command"] == "preprocess"
    first = tree(out)
    capsys.readouterr()
    assert nirsflow_main(["preprocess", str(rec), "--out", str(out), "-q"]) == 2
    one_line(capsys, out, "--force")
    assert nirsflow_main(["preprocess", str(rec), "--out", str(out), "--force", "-q"]) == 0
    assert set(tree(out)) == set(first) and MARKER in first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pre"]  # no temp, no lock left


# --- 2. single writer -------------------------------------------------------------------

HOLDER = textwrap.dedent("""
    import sys, time
    from nirsflow.io.output import lock_output
    with lock_output(sys.argv[1], command="run-study"):
        print("locked", flush=True)
        time.sleep(60)
""")


def test_second_writer_is_refused_and_a_killed_holder_frees_the_lock(tmp_path, capsys, fake_runner):
    toml = study_toml(tmp_path / "s.toml")
    out = tmp_path / "study"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE,
                              text=True, cwd=ROOT)
    try:
        assert holder.stdout.readline().strip() == "locked"
        before = tree(tmp_path)
        assert study_main([str(toml), "--out", str(out), "--participants", "1", "-q"]) == 2
        line = one_line(capsys, out, "another run-study is writing here")
        assert f"process {holder.pid}" in line
        assert tree(tmp_path) == before and not out.exists()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=10)
    # the kernel dropped the lock with its process: the next run goes ahead, and its folder
    # equals one made with no second writer around, byte for byte
    assert study_main([str(toml), "--out", str(out), "--participants", "1", "-q"]) == 0
    assert (out / "sub-01").is_dir()
    assert not (tmp_path / ".study.lock").exists()
    ref = tmp_path / "ref"
    assert study_main([str(toml), "--out", str(ref), "--participants", "1", "-q"]) == 0
    assert digest(out) == digest(ref)


def test_lock_is_exclusive_within_one_process_too(tmp_path):
    with claim_output(tmp_path / "o", command="x", kind="dir"):
        with pytest.raises(UserError, match="another x is writing here"):
            with claim_output(tmp_path / "o", command="x", kind="dir"):
                pass


def test_killed_run_trial_leaves_the_existing_log_untouched(tmp_path):
    out = tmp_path / "trial.mcap"
    with TrialLogWriter(out, trial={"modality": "haptic"}, route={
            "centerline": [[0, 0, 0], [1, 0, 0]], "target": {"center": [1, 0, 0], "radius": 0.5}}):
        pass
    before = tree(tmp_path)
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli.run_trial", "--modality", "egocentric", "--delay", "0",
         "--seed", "3", "--facility", "small", "--no-progress", "--force", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not list(tmp_path.glob(".trial.mcap.*.mcap")):
            time.sleep(0.05)  # the temporary log appears once the trial starts writing
        assert proc.poll() is None, "the trial ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    after = tree(tmp_path)
    assert {k: v for k, v in after.items() if k in before} == before  # the old log: same bytes
    partial = [k for k in after if k not in before]
    assert all(k.startswith(".trial.mcap.") for k in partial) and partial


SLOW_STUDY = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, sys.argv[2])
    from test_run_study import fake_run_trial, small_config
    from sim.study import run_study

    def slow(spec, **kw):
        time.sleep(0.25)
        return fake_run_trial(spec, **kw)

    run_study(small_config(participants=2), sys.argv[1], workers=2, trial_runner=slow)
""")


def _workers_of(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _alive(p: psutil.Process) -> bool:
    try:
        return p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _lock_freed(lock: Path, wait_s: float = 10.0) -> bool:
    """Whether the lock can be taken within ``wait_s`` (a dying process releases it on exit)."""
    import fcntl

    deadline = time.monotonic() + wait_s
    with open(lock, "a") as f:
        while True:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                fcntl.flock(f, fcntl.LOCK_UN)
                return True
            except OSError:
                if time.monotonic() > deadline:
                    return False
                time.sleep(0.05)


def test_killed_run_study_leaves_no_worker_and_resumes_to_the_same_bytes(tmp_path):
    ref = tmp_path / "ref"
    run_study(small_config(participants=2), ref, trial_runner=fake_run_trial)
    out = tmp_path / "study"
    proc = subprocess.Popen([sys.executable, "-c", SLOW_STUDY, str(out), str(TESTS)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers: list[psutil.Process] = []
        while time.monotonic() < deadline:
            workers = [w for w in _workers_of(proc.pid) if _alive(w)]
            if len(workers) >= 2 and list(out.glob(".sub-0*/beh/*_run-02_beh.mcap")):
                break
            time.sleep(0.05)
        assert len(workers) >= 2, "the pool did not start"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.05)
        assert not any(_alive(w) for w in workers), "workers outlived their killed parent"
        assert _lock_freed(tmp_path / ".study.lock"), "a process still holds the study's lock"
    finally:
        if proc.poll() is None:
            proc.kill()
        for w in _workers_of(proc.pid):
            w.kill()
    assert not (out / "sub-02").exists() or not (out / "sub-01").exists()  # it was cut short
    run_study(small_config(participants=2), out, trial_runner=fake_run_trial)  # resume
    assert digest(out) == digest(ref)


# --- 5. faults become one line ------------------------------------------------------------

def test_disk_full_up_front_and_mid_run_is_one_line_nothing_half_written(
        tmp_path, capsys, monkeypatch, fake_runner):
    import shutil as _shutil

    import sim.study

    toml = study_toml(tmp_path / "s.toml")
    out = tmp_path / "study"
    real = _shutil.disk_usage
    monkeypatch.setattr("nirsflow.io.output.shutil.disk_usage",
                        lambda p: real(p)._replace(free=10 * 2**20))
    assert study_main([str(toml), "--out", str(out), "-q"]) == 2
    one_line(capsys, out, "MiB free")
    assert not out.exists()
    monkeypatch.setattr("nirsflow.io.output.shutil.disk_usage", real)

    def full(session, sub):
        raise OSError(errno.ENOSPC, "No space left on device", str(sub / "nirs" / "x.snirf"))

    monkeypatch.setattr(sim.study, "write_session", full)
    assert study_main([str(toml), "--out", str(out), "--participants", "1", "-q"]) == 2
    one_line(capsys, "x.snirf", "disk is full")
    assert not (out / "sub-01").exists() and not list(out.glob(".sub-*"))


def test_read_only_destination_is_refused_up_front(tmp_path, capsys, monkeypatch, fake_runner):
    toml = study_toml(tmp_path / "s.toml")
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr("nirsflow.io.output.os.access",
                        lambda p, mode: False if Path(p) == ro else real(p, mode))
    assert study_main([str(toml), "--out", str(ro / "study"), "-q"]) == 2
    one_line(capsys, "read-only")
    assert list(ro.iterdir()) == []


def test_analyse_study_checks_free_space_before_any_work(tmp_path, capsys, monkeypatch):
    import shutil as _shutil

    study = mini_study(tmp_path / "STUDY")
    real = _shutil.disk_usage
    monkeypatch.setattr("nirsflow.io.output.shutil.disk_usage",
                        lambda p: real(p)._replace(free=2**20))
    before = tree(tmp_path)
    assert analyse_main([str(study), "--out", str(tmp_path / "R"), "-q"]) == 2
    one_line(capsys, tmp_path / "R", "MiB free")  # the SNIRF stand-ins were never read
    assert tree(tmp_path) == before


def test_second_run_trial_on_one_file_is_refused(tmp_path, capsys):
    from nirsflow.io.output import lock_output

    out = tmp_path / "t.mcap"
    base = ["--modality", "haptic", "--delay", "0", "--seed", "1", "--no-progress", "-q"]
    with lock_output(out, command="run-trial"):
        assert trial_main([*base, "--out", str(out)]) == 2
    one_line(capsys, out, "another run-trial is writing here")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_stale_temporary_folders_are_removed_under_the_lock(tmp_path):
    out = tmp_path / "results"
    for stale in (".results.old.ab12", ".results.k3j2"):
        (tmp_path / stale / "x").mkdir(parents=True)
    (tmp_path / ".results.zz.mcap").write_text("a partial log: kept")
    (tmp_path / ".results-other.k3j2").mkdir()  # another output's: kept
    with claim_output(out, command="x", kind="dir"):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == [".results-other.k3j2",
                                                          ".results.zz.mcap"]
