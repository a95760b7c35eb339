"""analyse-study on a design that is not the paper's (issue 16, point 5).

A 2 × 3 within-subject study under other names — ``display`` (monitor,
headset) × ``load`` (low, medium, high) — built here from synthetic data
(SNIRF from injected HbO responses through the inverse MBLL, trial logs with
known completion times), declared in ``STUDY/study.toml [design]``. The
statistics are checked against pingouin and scipy on the written
``measures.csv``; tables, figures and the report must speak the design's
names. A one-factor design goes through the statistics and the tables.
The same run checks the console (point 3): one bar per stage, no per-fit
lines, the final path only; and run-trial's summary names the outcome.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import itertools
import logging
from dataclasses import dataclass
from pathlib import Path

import mne
import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from mne_nirs.io import write_raw_snirf
from numpy.testing import assert_allclose
from scipy import stats as sps
from scipy.stats import gamma

from cli.analyse_study import main as cli_main
from nirsflow.config import AnalysisConfig, DesignConfig
from nirsflow.errors import UserError
from nirsflow.io.study_folder import discover_study
from nirsflow.mbll import concentration_to_od
from nirsflow.report.tables import table1, table2
from nirsflow.stats import run_tests
from sim.trial_log_writer import TrialLogWriter

DISPLAYS = ("monitor", "headset")
LOADS = ("low", "medium", "high")
CELLS = list(itertools.product(DISPLAYS, LOADS))
N_SUB = 6
SFREQ = 5.0
ONSET0, PERIOD, DUR = 20.0, 24.0, 10.0
AMP = {"monitor": 0.4, "headset": 1.2}  # HbO µM; × (1 + load index)
T_EXTRA = {"monitor": 3.0, "headset": 0.0}
LENGTH = 4.0
PAIRS = [(1, 1), (2, 1), (3, 2)]
SRC = {1: (0.0, 0.08, 0.05), 2: (0.06, 0.08, 0.05), 3: (-0.06, 0.06, 0.06)}
DET = {1: (0.03, 0.09, 0.04), 2: (-0.06, 0.03, 0.08)}
STUDY_TOML = """[design]
factors = [
    { name = "display", levels = ["monitor", "headset"] },
    { name = "load", levels = ["low", "medium", "high"] },
]
"""
DESIGN = DesignConfig.model_validate({"factors": [
    {"name": "display", "levels": list(DISPLAYS)}, {"name": "load", "levels": list(LOADS)}]})


def completion_time(sub: int, display: str, load: str) -> float:
    return 6.0 + 2.0 * LOADS.index(load) + T_EXTRA[display] + 0.3 * sub


def _order(sub: int) -> list[tuple[str, str]]:
    return [CELLS[(k + sub) % len(CELLS)] for k in range(len(CELLS))]


def _write_snirf(path, sub: int, rng: np.random.Generator) -> None:
    n = int((ONSET0 + PERIOD * len(CELLS) + 10) * SFREQ)
    t = np.arange(n) / SFREQ
    th = np.arange(0, 30, 1 / SFREQ)
    h = gamma.pdf(th, 6) - gamma.pdf(th, 16) / 6
    h /= h.max()
    hbo = np.zeros(n)
    for k, (disp, load) in enumerate(_order(sub)):
        box = ((t >= ONSET0 + k * PERIOD) & (t < ONSET0 + k * PERIOD + DUR)).astype(float)
        amp = 1e-6 * AMP[disp] * (1 + LOADS.index(load)) * rng.uniform(0.8, 1.2)
        hbo += amp * np.convolve(box, h)[:n] / SFREQ / DUR * 4
    cardiac = 0.01 * np.sin(2 * np.pi * 1.1 * t + rng.uniform(0, 6))
    names, od = [], []
    for s, d in PAIRS:
        dist = np.linalg.norm(np.subtract(SRC[s], DET[d]))
        od_pair = concentration_to_od(hbo, -0.3 * hbo, wavelengths_nm=[760, 850],
                                      distance_m=dist, ppf=6.0)
        for i, wl in enumerate((760, 850)):
            names.append(f"S{s}_D{d} {wl}")
            od.append(od_pair[i] + cardiac + rng.normal(0, 0.001, n))
    info = mne.create_info(names, SFREQ, "fnirs_cw_amplitude")
    for ch in info["chs"]:
        sd, wl = ch["ch_name"].split()
        s, d = (int(x) for x in sd[1:].split("_D"))
        S, D = np.array(SRC[s]), np.array(DET[d])
        ch["loc"][:3], ch["loc"][3:6], ch["loc"][6:9], ch["loc"][9] = (S + D) / 2, S, D, float(wl)
    raw = mne.io.RawArray(np.exp(-np.array(od)), info, verbose="error")
    raw.set_meas_date(datetime.datetime(2026, 1, 1, tzinfo=datetime.UTC))
    raw.info["subject_info"] = {"his_id": path.name.split("_")[0]}
    write_raw_snirf(raw, str(path))


def _write_log(path, sub: int, run: int, display: str, load: str, onset: float) -> None:
    tc = completion_time(sub, display, load)
    n = int(round(tc * 10))
    route = {"centerline": [[0, 0, -1], [LENGTH, 0, -1]],
             "target": {"center": [LENGTH, 0, -1], "radius": 0.5}}
    trial = {"participant": f"sub-{sub:02d}", "display": display, "load": load, "run": run}
    t0 = int(round(onset * 1e9))
    with TrialLogWriter(path, trial=trial, route=route) as w:
        w.sync(t0, "trial_start")
        for k in range(n + 1):
            w.state(t0 + k * 100_000_000, position=[LENGTH * k / n, 0.05, -1],
                    orientation=[0, 0, 0, 1], linear_velocity=[LENGTH / tc, 0, 0],
                    angular_velocity=[0, 0, 0], in_collision=False, min_clearance=0.5)
        w.sync(t0 + n * 100_000_000, "target_reached")


def _make_study(root) -> None:
    root.mkdir()
    (root / "rois.toml").write_text('[rois]\nAPFC = ["S1_D1", "S2_D1"]\nLDLPFC = ["S3_D2"]\n')
    (root / "study.toml").write_text(STUDY_TOML)
    for sub, seed in zip(range(1, N_SUB + 1), np.random.SeedSequence(16).spawn(N_SUB)):
        sid = f"sub-{sub:02d}"
        (root / sid / "nirs").mkdir(parents=True)
        (root / sid / "beh").mkdir()
        _write_snirf(root / sid / "nirs" / f"{sid}_task-x_nirs.snirf", sub,
                     np.random.default_rng(seed))
        rows = ["onset\tduration\ttrial_type\trun", f"0.0\t{ONSET0 - 5}\tbaseline\tn/a"]
        for k, (disp, load) in enumerate(_order(sub)):
            onset = ONSET0 + k * PERIOD
            rows.append(f"{onset}\t{DUR}\t{disp}/{load}\t{k + 1}")
            _write_log(root / sid / "beh" / f"{sid}_task-x_run-{k + 1:02d}_beh.mcap",
                       sub, k + 1, disp, load, onset)
        (root / sid / "nirs" / f"{sid}_task-x_events.tsv").write_text("\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("design") / "STUDY"
    _make_study(root)
    return root


@dataclass
class _Run:
    out: Path
    stdout: str
    stderr: str


@pytest.fixture(scope="module")
def run(study, tmp_path_factory):
    """``analyse-study STUDY --out R`` as a user types it, its console captured."""
    out = tmp_path_factory.mktemp("out") / "R"
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        assert cli_main([str(study), "--out", str(out)]) == 0
    return _Run(out, so.getvalue(), se.getvalue())


@pytest.fixture(scope="module")
def results(run):
    return run.out


def _csv(results, name):
    return pd.read_csv(results / "tables" / name, keep_default_na=False, na_values=[""])


def test_study_toml_names_the_design(study):
    s = discover_study(study)
    assert s.design == DESIGN
    ev = s.participants[0].events
    assert list(ev.columns) == ["onset", "duration", "trial_type", "display", "load", "run"]
    assert set(zip(ev.display, ev.load)) == set(CELLS)


def test_measures_are_in_the_designs_columns(results):
    m = _csv(results, "measures.csv")
    assert list(m.columns) == ["participant", "display", "load", "measure", "roi", "value"]
    ct = m[m.measure == "completion_time_s"]
    assert len(ct) == N_SUB * len(CELLS)
    for row in ct.itertuples():
        sub = int(row.participant.split("-")[1])
        assert_allclose(row.value, completion_time(sub, row.display, row.load), atol=1e-9)
    # HbO follows the injected amplitudes: headset > monitor in every load, APFC
    hbo = m[(m.measure == "hbo_beta") & (m.roi == "APFC")]
    means = hbo.groupby(["display", "load"])["value"].mean()
    for load in LOADS:
        assert means[("headset", load)] > means[("monitor", load)]


def test_two_way_rm_anova_equals_pingouin(results):
    m, t = _csv(results, "measures.csv"), _csv(results, "tests.csv")
    assert list(t.columns[:4]) == ["measure", "roi", "load", "test"]
    sub = m[(m.measure == "hbo_beta") & (m.roi == "APFC")]
    ref = pg.rm_anova(data=sub, dv="value", within=["display", "load"], subject="participant",
                      correction=True)
    got = t[(t.measure == "hbo_beta") & (t.roi == "APFC") & t.test.str.startswith("rm_anova")]
    assert list(got.test) == ["rm_anova:display", "rm_anova:load", "rm_anova:display*load"]
    for name, src in zip(got.test, ("display", "load", "display * load")):
        r = ref[ref.Source == src].iloc[0]
        assert_allclose(got.loc[got.test == name, "statistic"].item(), r["F"], rtol=1e-9)


def test_pairwise_at_each_load_equals_scipy(results):
    m, t = _csv(results, "measures.csv"), _csv(results, "tests.csv")
    sub = m[(m.measure == "hbo_beta") & (m.roi == "APFC")]  # no tied differences
    for load in LOADS:
        w = sub[sub.load == load].pivot(index="participant", columns="display", values="value")
        ref = sps.wilcoxon(w["monitor"], w["headset"], method="asymptotic")
        row = t[(t.measure == "hbo_beta") & (t.roi == "APFC") & (t.load == load)
                & (t.test == "wilcoxon")].iloc[0]
        assert (row.a, row.b) == ("monitor", "headset")
        assert_allclose(row.p, ref.pvalue, rtol=1e-9)
        assert row.p_adj == row.p  # one pair per load: BH leaves it as it is
    # two display levels: no omnibus test, but the 2 × 3 RM-ANOVA is there
    assert not t.test.isin(["friedman", "rm_anova_oneway"]).any()


def test_tables_figures_and_report_speak_the_designs_names(results):
    t1 = _csv(results, "table1_behaviour.csv")
    assert list(t1.columns[:2]) == ["Load", "Display"]
    assert list(t1.Display[:2]) == ["Monitor", "Headset"]
    assert list(dict.fromkeys(t1.Load)) == ["Low", "Medium", "High"]
    t2 = _csv(results, "table2_hbo.csv")
    assert "Load" in t2.columns
    assert {p.name for p in (results / "figures").glob("*.png")} == {
        "fig4_rmse.png", "fig5_heatmap.png", "fig6_boxplots.png"}
    html = (results / "report.html").read_text()
    assert "display (monitor, headset) × load (low, medium, high)" in html
    assert "across load and display" in html  # Table I's caption in the design's words
    assert "participant 01" in html


def test_events_outside_the_design_are_one_line_errors(study, tmp_path, capsys):
    import shutil
    bad = tmp_path / "S"
    shutil.copytree(study, bad)
    ev = bad / "sub-01" / "nirs" / "sub-01_task-x_events.tsv"
    ev.write_text(ev.read_text().replace("headset/low", "headset/extreme"))
    with pytest.raises(UserError, match="load 'extreme' is not a level"):
        discover_study(bad)
    assert cli_main([str(bad), "--out", str(tmp_path / "R")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "DISPLAY/LOAD" in err and "[design]" in err


def test_one_factor_design_statistics_and_tables():
    design = DesignConfig.model_validate({"factors": [{"name": "cue", "levels": [
        "none", "audio", "visual"]}]})
    rng = np.random.default_rng(3)
    rows = [{"participant": f"p{k}", "cue": cue, "measure": "hbo_beta", "roi": "APFC",
             "value": rng.normal() + (2.0 if cue == "visual" else 0.0)}
            for k in range(10) for cue in ("none", "audio", "visual")]
    m = pd.DataFrame(rows)
    t = run_tests(m, design=design)
    assert "delay" not in t.columns and t.test.iloc[0] == "rm_anova:cue"
    wide = m.pivot(index="participant", columns="cue", values="value")
    fr = t[t.test == "friedman"].iloc[0]
    assert_allclose(fr.p, sps.friedmanchisquare(wide["none"], wide["audio"],
                                                wide["visual"]).pvalue, rtol=1e-9)
    ref = pg.rm_anova(data=m, dv="value", within="cue", subject="participant")
    assert_allclose(t[t.test == "rm_anova:cue"].statistic.item(), ref["F"].item(), rtol=1e-9)
    t2 = table2(t, design=design)
    assert list(t2.columns) == ["Region of Interest (ROI)", "Main effect",
                                "Significant pairwise contrasts (BH-FDR)", "Effect size (r)"]
    assert any("Visual" in c for c in t2["Significant pairwise contrasts (BH-FDR)"])
    assert table1(m, design=design) is None


def test_design_validation_is_one_line():
    for bad, match in (({"factors": []}, "at least 1"),
                       ({"factors": [{"name": "x", "levels": ["a"]}]}, "at least two"),
                       ({"factors": [{"name": "roi", "levels": ["a", "b"]}]}, "column"),
                       ({"factors": [{"name": "x", "levels": ["a", 1]}]}, "levels")):
        with pytest.raises(Exception, match=match):
            AnalysisConfig.model_validate({"design": bad})


def test_console_is_quiet_and_names_final_paths_only(run):
    """One bar per stage, stage lines above them, no per-fit lines, the final path only."""
    lines = [ln for ln in run.stderr.replace("\r", "\n").splitlines() if ln.strip()]
    assert not [ln for ln in lines if ln.startswith(("INFO nirsflow.glm", "INFO nirsflow.preprocess",
                                                     "INFO nirsflow.io.raw"))]
    infos = [ln for ln in lines if ln.startswith("INFO ")]
    assert infos == [f"INFO nirsflow.study: group statistics: {n} tests on {m} values "
                     "(display (monitor, headset) × load (low, medium, high))"
                     for n, m in [_counts(run.out)]]
    for stage in ("behaviour (trial logs)", "fNIRS (preprocess, GLM, ROI betas)"):
        done = [ln for ln in lines if ln.startswith(stage) and f"{N_SUB}/{N_SUB}" in ln]
        assert done, (stage, lines)
    assert "Warning:" not in run.stderr  # no Python warnings (packaging, deprecation, ...)
    assert run.stdout.strip().splitlines() == [
        f"written: {run.out}/ (report.html, tables/, figures/, participants/, config.json)"]
    assert f".{run.out.name}." not in run.stderr + run.stdout  # no temporary folder named


def _counts(out: Path) -> tuple[int, int]:
    return (len(pd.read_csv(out / "tables" / "tests.csv")),
            len(pd.read_csv(out / "tables" / "measures.csv")))


def test_per_item_detail_only_at_verbose():
    from cli._common import PER_ITEM_LOGGERS, configure_logging

    try:
        configure_logging(0)
        assert all(logging.getLogger(n).getEffectiveLevel() == logging.WARNING
                   for n in PER_ITEM_LOGGERS)
        assert logging.getLogger("nirsflow.study").getEffectiveLevel() == logging.INFO
        configure_logging(1)
        assert logging.getLogger("nirsflow.glm").getEffectiveLevel() == logging.INFO
        configure_logging(2)
        assert logging.getLogger("nirsflow.glm").getEffectiveLevel() == logging.DEBUG
    finally:
        configure_logging(0)
        logging.getLogger().setLevel(logging.WARNING)


@pytest.mark.parametrize("complete", [True, False])
def test_run_trial_summary_says_target_reached_or_timed_out(complete, tmp_path, monkeypatch, capsys):
    """run-trial's last line names the outcome (the trial itself is a stand-in here)."""
    import sim.trial
    from cli.run_trial import main as run_trial_main
    from sim.trial_metrics import TrialSummary

    def fake_run_trial(spec, *, config, out, progress, **_):
        Path(out).write_bytes(b"")
        return TrialSummary(complete=complete, timed_out=not complete,
                            completion_time_s=102.4 if complete else None,
                            duration_s=102.4 if complete else 150.0, collision_rate_pct=0.5,
                            rmse_m=0.2, n_collisions=1, n_near_misses=0, n_corrections=3,
                            mean_clearance_m=0.8)

    monkeypatch.setattr(sim.trial, "run_trial", fake_run_trial)
    out = tmp_path / "t.mcap"
    assert run_trial_main(["--modality", "haptic", "--delay", "0.5", "--seed", "1",
                           "--out", str(out), "--no-progress"]) == 0
    (line,) = capsys.readouterr().out.strip().splitlines()
    want = "target reached; time 102.4 s" if complete else (
        "timed out after 150 s, target not reached; timed out after 150.0 s")
    assert line.startswith(f"{out}: {want}"), line
