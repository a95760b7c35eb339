"""analyse-study end to end on a small study folder built here (issue 4, points 6 and 7).

The study: 4 participants × 12 conditions (3 modalities × 4 delays). SNIRF raw
intensity from injected HbO/HbR responses (canonical double-gamma HRF ⊗ trial
boxcars, amplitudes known per condition) with cardiac pulsation, a shared
superficial Mayer wave and white noise, through the inverse MBLL; one poorly
coupled pair. Trial logs written with our writer, with known completion
times, lateral offsets and collision intervals.
"""

from __future__ import annotations

import datetime
import itertools
import shutil

import mne
import numpy as np
import pandas as pd
import pytest
from mne_nirs.io import write_raw_snirf
from numpy.testing import assert_allclose
from scipy.stats import gamma

from cli.analyse_study import main as cli_main
from nirsflow.config import AnalysisConfig
from nirsflow.config.behaviour import BehaviourConfig
from nirsflow.io.study_folder import discover_study
from nirsflow.mbll import concentration_to_od
from nirsflow.study import analyse_participant, analyse_study, assemble_measures, study_trials
from sim.trial_log_writer import TrialLogWriter

SFREQ = 10.0
MODS = ("egocentric", "haptic", "exocentric")
DELAYS = (0.0, 0.2, 0.5, 1.0)
CONDS = list(itertools.product(MODS, DELAYS))
N_SUB = 4
BASE = {"egocentric": 1.0, "haptic": 0.6, "exocentric": 0.3}  # HbO amplitude, µM
T_EXTRA = {"egocentric": 2.0, "haptic": 1.0, "exocentric": 0.0}
OFF = {"egocentric": 0.1, "haptic": 0.05, "exocentric": 0.0}
LENGTH = 5.0
ONSET0, PERIOD, DUR = 30.0, 30.0, 12.0
PAIRS = [(1, 1), (2, 1), (3, 2), (4, 3), (5, 1)]  # S5_D1 is a short channel
SRC = {1: (0.0, 0.08, 0.05), 2: (0.06, 0.08, 0.05), 3: (-0.06, 0.06, 0.06),
       4: (0.06, 0.02, 0.07), 5: (0.03, 0.085, 0.05)}
DET = {1: (0.03, 0.09, 0.04), 2: (-0.06, 0.03, 0.08), 3: (0.09, 0.03, 0.05)}
ROIS = '[rois]\nAPFC = ["S1_D1", "S2_D1"]\nLDLPFC = ["S3_D2"]\nRDLPFC = ["S4_D3"]\n'


def truth(sub: int, mod: str, delay: float) -> dict:
    """The injected behaviour of a trial (one trial per condition)."""
    t = 8.0 + 4.0 * delay + T_EXTRA[mod] + 0.5 * sub
    coll = 0.5 + 1.0 * delay  # s, a multiple of the 0.1 s sampling
    return {"completion_time_s": t, "average_speed_m_s": LENGTH / t,
            "collision_rate_pct": 100 * coll / t, "rmse_m": OFF[mod] + 0.2 * delay,
            "collision_s": coll}


def _hrf(sfreq: float) -> np.ndarray:
    """SPM-style double gamma (peak ~5 s, undershoot ~15 s, ratio 1/6), peak 1."""
    t = np.arange(0, 30, 1 / sfreq)
    h = gamma.pdf(t, 6) - gamma.pdf(t, 16) / 6
    return h / h.max()


def _order(sub: int) -> list[tuple[str, float]]:
    return [CONDS[(k + 5 * sub) % len(CONDS)] for k in range(len(CONDS))]


def _write_snirf(path, sub: int, rng: np.random.Generator) -> None:
    n = int((ONSET0 + PERIOD * len(CONDS) + 10) * SFREQ)
    t = np.arange(n) / SFREQ
    scale = rng.uniform(0.8, 1.2)
    hbo = np.zeros(n)
    h = _hrf(SFREQ)
    for k, (mod, delay) in enumerate(_order(sub)):
        box = ((t >= ONSET0 + k * PERIOD) & (t < ONSET0 + k * PERIOD + DUR)).astype(float)
        amp = 1e-6 * BASE[mod] * (1 + delay) * scale
        hbo += amp * np.convolve(box, h)[:n] / SFREQ / DUR * 4
    mayer = 0.004 * np.sin(2 * np.pi * 0.1 * t + rng.uniform(0, 6))
    cardiac = 0.01 * np.sin(2 * np.pi * 1.1 * t + rng.uniform(0, 6))
    names, od = [], []
    for s, d in PAIRS:
        short = s == 5
        dist = 0.008 if short else np.linalg.norm(np.subtract(SRC[s], DET[d]))
        signal = np.zeros(n) if short else hbo
        od_pair = concentration_to_od(signal, -0.3 * signal, wavelengths_nm=[760, 850],
                                      distance_m=dist, ppf=6.0)
        bad = sub == 1 and (s, d) == (4, 3)  # poorly coupled: no pulsation, more noise
        for i, wl in enumerate((760, 850)):
            names.append(f"S{s}_D{d} {wl}")
            noise = rng.normal(0, 0.03 if bad else 0.001, n)
            od.append(od_pair[i] + noise + (0 if bad else cardiac + mayer))
    info = mne.create_info(names, SFREQ, "fnirs_cw_amplitude")
    for ch in info["chs"]:
        sd, wl = ch["ch_name"].split()
        s, d = (int(x) for x in sd[1:].split("_D"))
        S = np.array(SRC[s])
        D = S + [0.008, 0, 0] if s == 5 else np.array(DET[d])
        ch["loc"][:3], ch["loc"][3:6], ch["loc"][6:9], ch["loc"][9] = (S + D) / 2, S, D, float(wl)
    raw = mne.io.RawArray(np.exp(-np.array(od)), info, verbose="error")
    raw.set_meas_date(datetime.datetime(2026, 1, 1, tzinfo=datetime.UTC))
    raw.info["subject_info"] = {"his_id": f"sub-{sub:02d}"}
    write_raw_snirf(raw, str(path))


def _write_log(path, sub: int, run: int, mod: str, delay: float, onset: float) -> None:
    tr = truth(sub, mod, delay)
    n = int(round(tr["completion_time_s"] * 10))
    route = {"centerline": [[0, 0, -1], [LENGTH, 0, -1]],
             "target": {"center": [LENGTH, 0, -1], "radius": 0.5}}
    trial = {"participant": f"sub-{sub:02d}", "modality": mod, "delay": delay, "run": run}
    t0 = int(round(onset * 1e9))
    n_coll = int(round(tr["collision_s"] * 10))
    with TrialLogWriter(path, trial=trial, route=route) as w:
        w.sync(t0, "trial_start")
        for k in range(n + 1):
            w.state(t0 + k * 100_000_000, position=[LENGTH * k / n, tr["rmse_m"], -1],
                    orientation=[0, 0, 0, 1], linear_velocity=[LENGTH / n * 10, 0, 0],
                    angular_velocity=[0, 0, 0], in_collision=10 <= k < 10 + n_coll,
                    min_clearance=0.3)
        w.sync(t0 + n * 100_000_000, "target_reached")


def _make_study(root) -> None:
    root.mkdir()
    (root / "rois.toml").write_text(ROIS)
    (root / "dataset_description.json").write_text('{"Name": "test", "BIDSVersion": "1.9.0"}')
    ss = np.random.SeedSequence(2026)
    for sub, seed in zip(range(1, N_SUB + 1), ss.spawn(N_SUB)):
        sid = f"sub-{sub:02d}"
        (root / sid / "nirs").mkdir(parents=True)
        (root / sid / "beh").mkdir()
        _write_snirf(root / sid / "nirs" / f"{sid}_task-teleop_nirs.snirf", sub,
                     np.random.default_rng(seed))
        rows = ["onset\tduration\ttrial_type\trun", f"0.0\t{ONSET0 - 5}\tbaseline\tn/a"]
        for k, (mod, delay) in enumerate(_order(sub)):
            onset = ONSET0 + k * PERIOD
            rows.append(f"{onset}\t{DUR}\t{mod}/{delay}\t{k + 1}")
            _write_log(root / sid / "beh" / f"{sid}_task-teleop_run-{k + 1:02d}_beh.mcap",
                       sub, k + 1, mod, delay, onset)
        (root / sid / "nirs" / f"{sid}_task-teleop_events.tsv").write_text("\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study") / "STUDY"
    _make_study(root)
    return root


@pytest.fixture(scope="module")
def results(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    a = analyse_study(study, out / "A", config=AnalysisConfig(), workers=1)
    b = analyse_study(study, out / "B", config=AnalysisConfig(), workers=2)
    return a, b


def test_outputs_exist(results):
    a, _ = results
    for rel in ("tables/measures.csv", "tables/tests.csv", "tables/trials.csv", "report.html",
                "config.json", "participants/sub-01/qc.csv", "participants/sub-01/roi_betas.csv"):
        assert (a / rel).is_file(), rel
    assert list((a / "figures").glob("*.png"))
    html = (a / "report.html").read_text()
    assert all(f"sub-0{i}" in html for i in range(1, N_SUB + 1))
    assert "<li>S4_D3: " in html  # the excluded pair, with its reason
    assert not list(a.parent.glob(".A.*"))  # no temporary folder left behind


def test_two_runs_give_byte_identical_csvs(results):
    a, b = results
    csvs = sorted(p.relative_to(a) for p in a.rglob("*.csv"))
    assert len(csvs) >= 2 + 3 * N_SUB
    assert csvs == sorted(p.relative_to(b) for p in b.rglob("*.csv"))
    for rel in csvs:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_behaviour_measures_match_the_injected_truth(results):
    m = pd.read_csv(results[0] / "tables" / "measures.csv", keep_default_na=False)
    beh = m[m.roi == ""]
    assert len(beh) == N_SUB * len(CONDS) * 4
    for row in beh.itertuples():
        sub = int(row.participant.split("-")[1])
        assert_allclose(row.value, truth(sub, row.modality, row.delay)[row.measure],
                        rtol=1e-9, atol=1e-12, err_msg=str(row))


def test_hbo_betas_follow_the_injected_amplitudes(results):
    m = pd.read_csv(results[0] / "tables" / "measures.csv", keep_default_na=False)
    for measure, sign in (("hbo_beta", 1), ("hbr_beta", -1)):
        apfc = m[(m.measure == measure) & (m.roi == "APFC")]
        assert len(apfc) == N_SUB * len(CONDS)
        mean = apfc.groupby(["modality", "delay"])["value"].mean()
        injected = [BASE[mod] * (1 + d) for mod, d in mean.index]
        assert sign * np.corrcoef(mean.to_numpy(), injected)[0, 1] > 0.9


def test_poorly_coupled_pair_is_excluded(results):
    qc = pd.read_csv(results[0] / "participants" / "sub-01" / "qc.csv")
    row = qc[qc.channel == "S4_D3"].iloc[0]
    assert not row.kept and row.sci < 0.5
    assert qc[qc.channel != "S4_D3"].kept.all()


def test_tests_cover_every_measure(results):
    tests = pd.read_csv(results[0] / "tables" / "tests.csv", keep_default_na=False)
    assert {"completion_time_s", "average_speed_m_s", "collision_rate_pct", "rmse_m",
            "hbo_beta", "hbr_beta"} <= set(tests.measure)


def test_rmse_from_the_consensus_centerline(study):
    """All paths run along x at the offsets of their conditions; the median offset of the
    12 conditions (each once per participant) is (0.10 + 0.14) / 2 = 0.12 m."""
    trials = study_trials(discover_study(study),
                          config=BehaviourConfig(rmse_reference="consensus"), workers=2)
    assert len(trials) == N_SUB * len(CONDS)
    offsets = [OFF[m] + 0.2 * d for m, d in zip(trials.modality, trials.delay)]
    assert_allclose(np.median(offsets), 0.12)
    assert_allclose(trials.rmse_m, np.abs(np.subtract(offsets, 0.12)), atol=1e-9)


def _copy(study, tmp_path):
    dst = tmp_path / "STUDY"
    shutil.copytree(study, dst)
    return dst


def test_cli_unknown_condition_exits_2_and_keeps_earlier_results(study, tmp_path, capsys):
    bad = _copy(study, tmp_path)
    ev = bad / "sub-02" / "nirs" / "sub-02_task-teleop_events.tsv"
    ev.write_text(ev.read_text().replace("haptic/0.5", "telepathic/0.5"))
    out = tmp_path / "RESULTS"
    out.mkdir()
    (out / "earlier.txt").write_text("keep me")
    assert cli_main([str(bad), "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown condition 'telepathic/0.5'" in err and len(err.splitlines()) == 1
    assert (out / "earlier.txt").read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["RESULTS", "STUDY"]


def test_cli_unreadable_log_exits_2(study, tmp_path, capsys):
    bad = _copy(study, tmp_path)
    (bad / "sub-03" / "beh" / "sub-03_task-teleop_run-04_beh.mcap").write_bytes(b"garbage" * 9)
    assert cli_main([str(bad), "--out", str(tmp_path / "R"), "-q"]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert not (tmp_path / "R").exists()


def test_results_may_not_replace_the_study(study, capsys):
    assert cli_main([str(study), "--out", str(study.parent), "-q"]) == 2
    assert "would replace the study folder" in capsys.readouterr().err
    assert (study / "rois.toml").is_file()


def test_cli_no_participants_exits_2(tmp_path, capsys):
    (tmp_path / "EMPTY").mkdir()
    assert cli_main([str(tmp_path / "EMPTY"), "--out", str(tmp_path / "R")]) == 2
    assert "no participants" in capsys.readouterr().err


def test_assemble_measures_averages_repeats_and_skips_incomplete():
    trials = pd.DataFrame({
        "participant": ["sub-01"] * 3, "modality": ["haptic"] * 3, "delay": [0.5] * 3,
        "complete": [True, True, False],
        "completion_time_s": [10.0, 20.0, np.nan], "average_speed_m_s": [1.0, 0.5, np.nan],
        "collision_rate_pct": [0.0, 10.0, 20.0], "rmse_m": [0.1, 0.2, 0.3]})
    roi = pd.DataFrame({"participant": ["sub-01"] * 2, "roi": ["APFC"] * 2,
                        "condition": ["haptic/0.5"] * 2, "chroma": ["hbr", "hbo"],
                        "beta": [-1e-7, 2e-7], "n_channels": [2, 2], "weight_sum": [1.8, 1.8]})
    m = assemble_measures(trials, roi)
    assert list(m.columns) == ["participant", "modality", "delay", "measure", "roi", "value"]
    got = dict(zip(m.measure, m.value))
    assert got == pytest.approx({"completion_time_s": 15.0, "average_speed_m_s": 0.75,
                                 "collision_rate_pct": 10.0, "rmse_m": 0.2,
                                 "hbo_beta": 2e-7, "hbr_beta": -1e-7})
    assert list(m.measure) == ["completion_time_s", "average_speed_m_s", "collision_rate_pct",
                               "rmse_m", "hbo_beta", "hbr_beta"]


def test_real_recording_goes_through_the_participant_pipeline(real_fnirs, tmp_path):
    """A real device's SNIRF (linked, not copied) in a study folder: screening, GLM and ROI
    averaging run unchanged; the GLM fits exactly the kept long pairs of the QC table."""
    nirs = tmp_path / "S" / "sub-01" / "nirs"
    nirs.mkdir(parents=True)
    (nirs / "sub-01_task-x_nirs.snirf").symlink_to(
        real_fnirs / "snirf" / "snirfsamples_neuro_run01.snirf")
    raw = mne.io.read_raw_snirf(nirs / "sub-01_task-x_nirs.snirf", verbose="error")
    kind = {"1": "egocentric/0", "2": "haptic/0.5"}
    rows = ["onset\tduration\ttrial_type"] + [
        f"{o - raw.first_time}\t{d}\t{kind[k]}"
        for o, d, k in zip(raw.annotations.onset, raw.annotations.duration,
                           raw.annotations.description)]
    (nirs / "sub-01_task-x_events.tsv").write_text("\n".join(rows) + "\n")
    (tmp_path / "S" / "rois.toml").write_text(
        '[rois]\nA = ["S1_D1", "S1_D2"]\nB = ["S2_D3", "S2_D4"]\n')
    study = discover_study(tmp_path / "S")
    r = analyse_participant(study.participants[0], roi_map=study.roi_map,
                            config=AnalysisConfig())
    kept_long = set(r.qc.channel[r.qc.kept & ~r.qc.is_short])
    assert kept_long and {c.split()[0] for c in r.glm.ch_name} == kept_long
    assert set(r.glm.condition) >= {"egocentric/0", "haptic/0.5"}
    assert len(r.roi) == 2 * 2 * 2  # ROI × condition × chroma
