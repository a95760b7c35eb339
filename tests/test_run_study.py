"""run-study (sim.study): protocol, layout, resumability, parallel and Dask execution.

The closed-loop trial simulator is replaced by a seeded stand-in with
run_trial's signature (``trial_runner``), so that these tests exercise the
protocol and the files in seconds; it records the spec it was given.
"""

from __future__ import annotations

import hashlib
import tomllib
from collections import Counter
from pathlib import Path

import mne
import numpy as np
import pandas as pd
import pytest

from cli.run_study import main
from nirsflow.io.trial_log import read_trial_log
from sim.study import (
    StudyConfig,
    balanced_latin_square,
    load_study,
    participant_order,
    run_study,
)
from sim.trial_metrics import TrialSummary

ROOT = Path(__file__).resolve().parents[1]


def fake_run_trial(spec, *, config, out, progress=False):
    """Seeded stand-in for sim.trial.run_trial: an MCAP log with the spec as its trial
    metadata and no messages (the physiology then takes its demands from the counts)."""
    from sim.trial_log_writer import TrialLogWriter

    rng = np.random.default_rng(
        np.random.SeedSequence([spec.study_seed, spec.participant_index, spec.run]))
    duration = round(20.0 + 8.0 * spec.delay_s + rng.uniform(0.0, 4.0), 3)
    trial = {"participant": spec.participant, "run": spec.run, "modality": spec.modality,
             "delay": spec.delay_s, "session_onset_s": spec.session_onset_s}
    route = {"centerline": [[0, 0, 0], [1, 0, 0]], "target": {"center": [1, 0, 0], "radius": 0.5}}
    t0 = int(round(spec.session_onset_s * 1e9))
    with TrialLogWriter(out, trial=trial, route=route) as w:
        for k in range(int(duration) + 1):  # 1 Hz state over the trial
            w.state(t0 + k * 1_000_000_000, position=[k / duration, 0, 0],
                    orientation=[0, 0, 0, 1], linear_velocity=[1 / duration, 0, 0],
                    angular_velocity=[0, 0, 0], in_collision=False, min_clearance=0.5)
    return TrialSummary(True, False, duration, duration, float(rng.uniform(0, 0.2)), 0.2,
                        int(rng.integers(0, 3)), int(rng.integers(0, 5)),
                        int(rng.integers(5, 30)), 0.4)


def small_config(participants=3) -> StudyConfig:
    return StudyConfig.model_validate({
        "study": {"name": "test", "seed": 5, "participants": participants},
        "protocol": {"baseline_s": 5.0, "rest_s": 10.0, "end_rest_s": 10.0},
        "trial": {"facility": "small"},
    })


def digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    run_study(small_config(), out, trial_runner=fake_run_trial)
    return out, digest(out)


def test_balanced_latin_square_is_williams():
    rows = balanced_latin_square(12)
    assert len(rows) == 12
    for row in rows:
        assert sorted(row) == list(range(12))
    for pos in range(12):
        assert sorted(r[pos] for r in rows) == list(range(12))
    pairs = Counter((r[i], r[i + 1]) for r in rows for i in range(11))
    assert len(pairs) == 12 * 11 and set(pairs.values()) == {1}  # each ordered pair once
    odd = balanced_latin_square(3)
    assert len(odd) == 6 and set(Counter((r[i], r[i + 1]) for r in odd for i in range(2)).values()) == {2}


def test_layout_and_contents(reference):
    out, files = reference
    cfg = small_config()
    for name in ("dataset_description.json", "participants.tsv", "study.toml", "rois.toml",
                 "derivatives/groundtruth/recruitment.tsv", "derivatives/groundtruth/trials.tsv"):
        assert name in files, name
    assert load_study(out / "study.toml") == cfg  # the config that made it, resolved
    rois = tomllib.loads((out / "rois.toml").read_text())["rois"]
    assert set(rois) == {"APFC", "LDLPFC", "RDLPFC"}
    parts = pd.read_csv(out / "participants.tsv", sep="\t")
    assert list(parts["participant_id"]) == ["sub-01", "sub-02", "sub-03"]
    for i in (1, 2, 3):
        pid = f"sub-{i:02d}"
        events = pd.read_csv(out / pid / "nirs" / f"{pid}_task-teleop_events.tsv", sep="\t")
        order = participant_order(cfg.study, i)
        assert list(events["trial_type"]) == [f"{m}/{d:.1f}" for m, d in order]
        assert list(events["run"]) == list(range(1, 13))
        raw = mne.io.read_raw_snirf(out / pid / "nirs" / f"{pid}_task-teleop_nirs.snirf",
                                    verbose="error")
        np.testing.assert_allclose(raw.annotations.onset, events["onset"])
        # the session clock: each trial started where the protocol says, and the
        # trial simulator was told so (session_onset_s)
        clock = 0.0
        for run, row in events.iterrows():
            clock += cfg.protocol.baseline_s
            beh = out / pid / "beh" / f"{pid}_task-teleop_run-{run + 1:02d}_beh.mcap"
            spec = read_trial_log(beh).trial
            assert spec["session_onset_s"] == pytest.approx(clock)
            assert row["onset"] == pytest.approx(clock, abs=1e-3)
            assert (spec["modality"], spec["delay"]) == order[run]
            clock += row["duration"] + cfg.protocol.rest_s
        assert raw.times[-1] == pytest.approx(clock - cfg.protocol.rest_s
                                              + cfg.protocol.end_rest_s, abs=0.2)
    truth = pd.read_csv(out / "derivatives/groundtruth/recruitment.tsv", sep="\t")
    assert len(truth) == 3 * 12 * 3
    trials = pd.read_csv(out / "derivatives/groundtruth/trials.tsv", sep="\t")
    assert len(trials) == 36 and {"duration_s", "n_corrections"} <= set(trials.columns)


def test_rerun_after_deletion_and_kill_gives_same_bytes(reference, tmp_path):
    _, files = reference
    out = tmp_path / "study"
    run_study(small_config(), out, trial_runner=fake_run_trial)
    assert digest(out) == files  # same seed, same bytes
    # a participant deleted; another "killed" mid-way (ground truth written, folder
    # left half built aside)
    import shutil

    shutil.rmtree(out / "sub-02")
    for p in (out / "derivatives/groundtruth").glob("sub-03_*"):
        p.unlink()
    shutil.copytree(out / "sub-03", out / ".sub-03.killed")
    shutil.rmtree(out / "sub-03")
    (out / "derivatives/groundtruth/sub-03_physio.json").write_text("{}")  # stale, partial
    mtime = (out / "sub-01/nirs/sub-01_task-teleop_nirs.snirf").stat().st_mtime_ns
    run_study(small_config(), out, trial_runner=fake_run_trial)
    assert digest(out) == files
    assert (out / "sub-01/nirs/sub-01_task-teleop_nirs.snirf").stat().st_mtime_ns == mtime
    assert not list(out.glob(".sub-*"))


def test_process_pool_gives_same_bytes(reference, tmp_path):
    _, files = reference
    run_study(small_config(), tmp_path, workers=2, trial_runner=fake_run_trial)
    assert digest(tmp_path) == files


def test_dask_local_cluster_gives_same_bytes(reference, tmp_path):
    from distributed import LocalCluster

    _, files = reference
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                      host="127.0.0.1", dashboard_address=":0") as cluster:  # loopback
        run_study(small_config(), tmp_path, dask_address=cluster.scheduler_address,
                  trial_runner=fake_run_trial)
    assert digest(tmp_path) == files


def test_subset_of_participants(tmp_path):
    done = run_study(small_config(participants=5), tmp_path, participants=[2],
                     trial_runner=fake_run_trial)
    assert done == ["sub-02"]
    assert (tmp_path / "sub-02").is_dir() and not (tmp_path / "sub-01").exists()


def test_cli_runs_and_reports_bad_input(tmp_path, monkeypatch, capsys):
    import sim.study

    monkeypatch.setattr(sim.study, "_default_runner", lambda: fake_run_trial)
    toml = tmp_path / "s.toml"
    toml.write_text('[study]\nname = "cli"\nparticipants = 2\n'
                    "[protocol]\nbaseline_s = 5.0\nrest_s = 10.0\nend_rest_s = 10.0\n"
                    '[trial]\nfacility = "small"\n')
    assert main([str(toml), "--out", str(tmp_path / "o"), "--participants", "1", "-q"]) == 0
    assert (tmp_path / "o/sub-01/nirs/sub-01_task-teleop_nirs.snirf").is_file()
    assert not (tmp_path / "o/sub-02").exists()
    bad = tmp_path / "bad.toml"
    bad.write_text("[study]\nparticipantz = 3\n")
    assert main([str(bad), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "participantz" in err[0]
    assert main([str(tmp_path / "missing.toml"), "--out", str(tmp_path / "m")]) == 2
    assert not (tmp_path / "b").exists() and not (tmp_path / "m").exists()


def test_shipped_studies_validate():
    quick = load_study(ROOT / "studies/quick/study.toml")
    paper = load_study(ROOT / "studies/subsea-davs/study.toml")
    assert paper.study.participants == 30 and quick.study.participants <= 10
    assert quick.study.modalities == paper.study.modalities
    assert quick.study.delays_s == paper.study.delays_s == (0.0, 0.2, 0.5, 1.0)
    assert quick.physio == paper.physio and quick.protocol == paper.protocol


def test_each_trial_is_told_the_previous_delay(tmp_path):
    """TrialSpec.previous_delay_s is the delay of the run before in the participant's
    Latin-square order (None for run 1): the carry-over input of sim.operator.traits."""
    specs = []

    def recording_runner(spec, **kwargs):
        specs.append(spec)
        return fake_run_trial(spec, **kwargs)

    config = small_config(participants=2)
    run_study(config, tmp_path, participants=[2], trial_runner=recording_runner)
    delays = [d for _, d in participant_order(config.study, 2)]
    assert [s.run for s in specs] == list(range(1, len(delays) + 1))
    assert [s.delay_s for s in specs] == delays
    assert [s.previous_delay_s for s in specs] == [None, *delays[:-1]]
    assert len(set(delays)) > 1  # the chain is not trivially constant
