"""Issue 14, point 4: damaged input is never silent.

A cut, missing or mismatched trial log and an unbalanced design stop
analyse-study (exit 2, one line naming the file, nothing written) or, with
``--allow-incomplete``, the participant is excluded from every measure and
test and named in the report and measures.csv. SNIRF/NIRx length checks and
event checks name the file. The study is test_analyse_study's (injected
truth, our trial-log writer).
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pandas as pd
import pytest
from test_analyse_study import _make_study
from test_faults_outputs import one_line, tree

from cli.analyse_study import main as analyse_main
from nirsflow.errors import UserError
from nirsflow.io import read_events, read_raw
from nirsflow.io.events import check_events_in_recording
from nirsflow.io.study_check import screen_study
from nirsflow.io.study_folder import discover_study


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("fault-study") / "STUDY"
    _make_study(root)
    return root


def _copy(study, tmp_path):
    dst = tmp_path / "STUDY"
    shutil.copytree(study, dst)
    return dst


def _log(root, sub, run):
    return root / f"sub-{sub:02d}" / "beh" / f"sub-{sub:02d}_task-teleop_run-{run:02d}_beh.mcap"


def _cut(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _damage(root, kind):
    """Damage sub-04 in one way; return the file the message must name."""
    log = _log(root, 4, 3)
    if kind == "cut":
        _cut(log)
        return log
    if kind == "missing":
        log.unlink()
        return log.parent
    if kind == "mismatched":  # run 3's log swapped with run 4's (another condition)
        other = _log(root, 4, 4)
        a, b = log.read_bytes(), other.read_bytes()
        log.write_bytes(b)
        other.write_bytes(a)
        return log
    if kind == "unbalanced":  # one condition's trial (and its log) gone
        ev = root / "sub-04" / "nirs" / "sub-04_task-teleop_events.tsv"
        lines = ev.read_text().splitlines()
        ev.write_text("\n".join(ln for ln in lines if not ln.endswith("\t3")) + "\n")
        log.unlink()
        return ev
    raise ValueError(kind)


@pytest.mark.parametrize("kind, words", [
    ("cut", "cut short"), ("missing", "no trial log for run 3"),
    ("mismatched", "but the events file says"), ("unbalanced", "unbalanced design"),
])
def test_damaged_study_is_an_error_naming_the_file(study, tmp_path, capsys, kind, words):
    root = _copy(study, tmp_path)
    named = _damage(root, kind)
    before = tree(tmp_path)
    assert analyse_main([str(root), "--out", str(tmp_path / "R"), "-q"]) == 2
    one_line(capsys, named, words, "--allow-incomplete")
    assert tree(tmp_path) == before and not (tmp_path / "R").exists()
    kept, excluded = screen_study(discover_study(root), allow_incomplete=True)
    assert [p.id for p in kept.participants] == ["sub-01", "sub-02", "sub-03"]
    assert [(e.participant, e.path) for e in excluded] == [("sub-04", named)]


def test_allow_incomplete_excludes_and_names_the_participant(study, tmp_path):
    root = _copy(study, tmp_path)
    log = _damage(root, "cut")
    out = tmp_path / "R"
    assert analyse_main([str(root), "--out", str(out), "--allow-incomplete", "-q"]) == 0
    m = pd.read_csv(out / "tables" / "measures.csv", keep_default_na=False)
    sub4 = m[m["participant"] == "sub-04"]
    assert list(sub4["measure"]) == ["excluded"]  # named, and in no measure
    assert set(m["participant"]) == {"sub-01", "sub-02", "sub-03", "sub-04"}
    tests = pd.read_csv(out / "tables" / "tests.csv")
    assert tests["n"].max() == 3  # every test on the three whole participants
    trials = pd.read_csv(out / "tables" / "trials.csv")
    assert "sub-04" not in set(trials["participant"])
    report = (out / "report.html").read_text()
    assert "Excluded participants" in report and log.name in report


# --- recordings ---------------------------------------------------------------------------

def test_snirf_time_vector_shorter_than_the_data_is_an_error(real_fnirs, tmp_path):
    src = real_fnirs / "snirf" / "snirfsamples_Simple_Probe.snirf"
    bad = tmp_path / "short_time.snirf"
    shutil.copy(src, bad)
    with h5py.File(bad, "r+") as f:
        t = f["nirs/data1/time"][()]
        del f["nirs/data1/time"]
        f["nirs/data1/time"] = t[: len(t) // 2]
    with pytest.raises(UserError, match="time has .* samples but dataTimeSeries has") as err:
        read_raw(bad)
    assert str(bad) in err.value.one_line()
    read_raw(src)  # the intact file reads


def test_nirx_wavelength_file_cut_in_half_is_an_error(real_fnirs, tmp_path):
    src = real_fnirs / "nirx" / "nirsport1_15_3_recording_w_saturation"
    bad = tmp_path / "nirx"
    shutil.copytree(src, bad)
    wl1 = next(bad.glob("*.wl1"))
    lines = wl1.read_text().splitlines(keepends=True)
    wl1.write_text("".join(lines[: len(lines) // 2]))
    with pytest.raises(UserError, match="samples but its other wavelength has") as err:
        read_raw(bad)
    assert wl1.name in err.value.one_line()
    wl1.write_text("".join(lines)[:-7])  # cut mid-row
    with pytest.raises(UserError, match="middle of a row"):
        read_raw(bad)


# --- events ---------------------------------------------------------------------------------

@pytest.mark.parametrize("row, words", [
    ("10\t5\t", "trial_type missing or empty on line 3"),
    ("10\t5\t  ", "trial_type missing or empty on line 3"),
    ("10\tinf\tA", "duration is not finite on line 3"),
    ("inf\t5\tA", "onset is not finite on line 3"),
])
def test_bad_events_name_the_file_and_line(tmp_path, row, words):
    ev = tmp_path / "x_events.tsv"
    ev.write_text(f"onset\tduration\ttrial_type\n1\t2\tA\n{row}\n")
    with pytest.raises(UserError, match=words) as err:
        read_events(ev)
    assert str(ev) in err.value.one_line()


def test_events_outside_the_recording_are_an_error(tmp_path):
    ev = tmp_path / "x_events.tsv"
    ev.write_text("onset\tduration\ttrial_type\n1\t2\tA\n95\t10\tB\n")
    events = read_events(ev)
    check_events_in_recording(events, 120.0, ev)
    with pytest.raises(UserError, match="'B' .* outside the 100 s recording") as err:
        check_events_in_recording(events, 100.0, ev, recording="rec.snirf")
    assert str(ev) in err.value.one_line() and "rec.snirf" in err.value.one_line()
    assert np.isfinite(events["duration"]).all()


@pytest.mark.parametrize("line, key", [
    ("pmax_s = 1e6", "pmax_s"),       # would make the AR order search run for hours
    ("max_iter = 100000000", "max_iter"),
    ("hac_lag_s = 1e9", "hac_lag_s"),
])
def test_glm_bounds_that_would_hang_are_one_line(real_fnirs, tmp_path, capsys, line, key):
    """Issue 14, point 5: numeric config values that would hang are refused up front."""
    from cli.nirsflow_cmd import main as nirsflow_main

    config = tmp_path / "glm.toml"
    config.write_text(f"[glm]\n{line}\n")
    out = tmp_path / "betas.csv"
    before = tree(tmp_path)
    rec = real_fnirs / "snirf" / "snirfsamples_Simple_Probe.snirf"
    assert nirsflow_main(["glm", str(rec), "--out", str(out), "--config", str(config), "-q"]) == 2
    one_line(capsys, config, key)
    assert tree(tmp_path) == before and not out.exists()


@pytest.mark.parametrize("name", ["<b>APFC</b>", "A|B", "`x`"])
def test_roi_names_with_markup_are_one_line_errors(tmp_path, name):
    """Issue 14: an ROI name heads Markdown and HTML tables, so markup in it is refused."""
    from nirsflow.roi import load_roi_map

    toml = tmp_path / "rois.toml"
    toml.write_text(f'[rois]\n"{name}" = ["S1_D1"]\n"APFC (left)" = ["S2_D1"]\n')
    with pytest.raises(UserError, match="has characters tables cannot carry") as err:
        load_roi_map(toml)
    assert str(toml) in str(err.value) or err.value.path == toml


def test_plain_roi_names_are_accepted(tmp_path):
    from nirsflow.roi import load_roi_map

    toml = tmp_path / "rois.toml"
    toml.write_text('[rois]\nAPFC = ["S1_D1"]\n"R-DLPFC (8)" = ["S2_D1"]\n')
    assert list(load_roi_map(toml)) == ["APFC", "R-DLPFC (8)"]
