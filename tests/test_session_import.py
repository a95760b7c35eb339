"""``nirsflow import-nirs``: a recorder's SNIRF whose marks came from the session's LSL trigger
stream, brought into the run-session folder and aligned (issue 15, point 4).

The "recorder" here is a pylsl inlet on loopback that stores the ``nirsflow-triggers`` samples it
receives, and a SNIRF written from them as a device would (stim marks named by trigger code, on
the recording's own clock, which started 25 s before the session).
"""

from __future__ import annotations

import datetime
import json

import mne
import numpy as np
import pandas as pd
import pytest
from _lsl_recorder import LslRecorder
from mne_nirs.io import write_raw_snirf

from cli.nirsflow_cmd import main as nirsflow_main
from nirsflow.errors import UserError
from nirsflow.io.import_nirs import align_marks, import_nirs
from nirsflow.io.trial_log import read_trial_log
from sim.session import ScriptedControl, SimulatedClock, SyntheticPilot, run_session, session_paths
from sim.session.lsl import TRIGGER_CODES, LslMarkerTap
from sim.study import StudyConfig

CFG = StudyConfig.model_validate({
    "study": {"seed": 9, "participants": 2, "modalities": ["egocentric", "haptic"],
              "delays_s": [0.0, 0.1, 0.2, 0.3, 0.5, 1.0]},
    "protocol": {"baseline_s": 10.0, "rest_s": 20.0, "end_rest_s": 5.0},
    "trial": {"facility": "small", "timeout_s": 1.0},
})
SFREQ = 10.0
LEAD_S = 25.0  # the recorder started this long before the session's first tag


def _write_recording(path, marks: list[tuple[int, float]], duration_s: float, seed: int) -> None:
    """A one-channel-pair SNIRF with stim marks (code, recording seconds)."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * SFREQ)
    info = mne.create_info(["S1_D1 760", "S1_D1 850"], SFREQ, "fnirs_cw_amplitude")
    for ch, wl in zip(info["chs"], (760.0, 850.0)):
        S, D = np.array([0.0, 0.08, 0.05]), np.array([0.03, 0.09, 0.04])
        ch["loc"][:3], ch["loc"][3:6], ch["loc"][6:9], ch["loc"][9] = (S + D) / 2, S, D, wl
    raw = mne.io.RawArray(np.exp(-rng.normal(1.0, 0.01, (2, n))), info, verbose="error")
    raw.set_meas_date(datetime.datetime(2026, 1, 1, tzinfo=datetime.UTC))
    raw.info["subject_info"] = {"his_id": "sub-04"}
    raw.set_annotations(mne.Annotations([t for _, t in marks], [0.0] * len(marks),
                                        [str(c) for c, _ in marks]))
    write_raw_snirf(raw, str(path))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("import") / "study"
    clock = SimulatedClock()
    lsl = LslMarkerTap("sub-04", clock)
    try:  # the practice and an aborted attempt of run 2 also send trial_start: extra marks
        with LslRecorder("nirsflow-triggers-sub-04", lsl.triggers) as recorder:
            run_session(CFG, out, 4, pilot_factory=lambda s, spec: SyntheticPilot(), clock=clock,
                        tap=lsl, control=ScriptedControl(abort_at={2: 0.4}))
    finally:
        lsl.close()
    got = recorder.got
    t0 = got[0][1] - LEAD_S
    marks = [(code, ts - t0) for code, ts in got]
    return out, marks, len(lsl.sent)


def test_recorder_got_every_tag(recorded):
    _, marks, n_sent = recorded
    assert len(marks) == n_sent
    starts = [m for m in marks if m[0] == TRIGGER_CODES["trial_start"]]
    assert len(starts) == 12 + 1 + 1  # trials, practice, the aborted attempt


def test_import_aligns_events_to_the_recording(recorded, tmp_path):
    out, marks, _ = recorded
    rec = tmp_path / "aurora.snirf"
    _write_recording(rec, marks, duration_s=marks[-1][1] + 60.0, seed=1)
    paths = session_paths(out, 4)
    session_ev = pd.read_csv(paths.events_tsv, sep="\t")
    rc = nirsflow_main(["import-nirs", str(rec), "--study", str(out), "--participant", "04"])
    assert rc == 0
    snirf = paths.sub / "nirs" / "sub-04_task-teleop_nirs.snirf"
    assert snirf.read_bytes() == rec.read_bytes()
    ev = pd.read_csv(paths.events_tsv, sep="\t")
    # independent reference: each trial's own log — its trial_start tag on the MCAP clock plus
    # the recorder's lead (first tag = recording second LEAD_S, on the session clock t = 0 + 1st tag)
    first_tag_session_s = 0.0  # the instructions' start: the session's first tag
    for _, row in ev.iterrows():
        log = read_trial_log(paths.log(int(row["run"])))
        t_log = float(log.sync["t"][log.sync["event"] == "trial_start"].iloc[0])
        assert row["onset"] == pytest.approx(t_log - first_tag_session_s + LEAD_S, abs=1e-3)
    assert ev["session_onset"].tolist() == pytest.approx(session_ev["onset"].tolist())
    assert ev["trial_type"].tolist() == session_ev["trial_type"].tolist()
    # a second import (forced) reads the session clock back and gives the same file
    before = paths.events_tsv.read_bytes()
    import_nirs(rec, out, 4, force=True)
    assert paths.events_tsv.read_bytes() == before
    with pytest.raises(UserError, match="already has a recording"):
        import_nirs(rec, out, 4)


def test_missing_or_disagreeing_markers_are_clear_errors(recorded, tmp_path):
    out, marks, _ = recorded
    starts = [m for m in marks if m[0] == 1]
    none = tmp_path / "none.snirf"
    _write_recording(none, [(7, 3.0)], duration_s=marks[-1][1] + 60.0, seed=2)
    with pytest.raises(UserError, match="no trial-start markers"):
        import_nirs(none, out, 4, force=True)
    dropped = tmp_path / "dropped.snirf"  # the recorder missed the last trial's start
    _write_recording(dropped, [m for m in marks if m != starts[-1]], marks[-1][1] + 60.0, seed=3)
    with pytest.raises(UserError, match=r"no trial-start marker for run\(s\) 12"):
        import_nirs(dropped, out, 4, force=True)
    shifted = tmp_path / "shifted.snirf"  # one trial's mark 0.5 s off: disagree
    moved = [(c, t + 0.5) if (c, t) == starts[6] else (c, t) for c, t in marks]
    _write_recording(shifted, moved, marks[-1][1] + 60.0, seed=4)
    with pytest.raises(UserError, match="disagree"):
        import_nirs(shifted, out, 4, force=True)
    assert nirsflow_main(["import-nirs", str(tmp_path / "missing.snirf"), "--study", str(out),
                          "--participant", "4"]) == 2


def test_align_marks_against_a_known_offset():
    rng = np.random.default_rng(0)
    onsets = np.cumsum(rng.uniform(40, 80, 12))
    marks = np.concatenate([onsets + 123.456 + rng.normal(0, 0.002, 12), [5.0, 60.0]])
    a = align_marks(onsets, marks, tolerance_s=0.02)
    assert a.offset_s == pytest.approx(123.456, abs=0.002) and a.matched == 12 and a.marks == 14
    assert json.dumps(a.__dict__)
