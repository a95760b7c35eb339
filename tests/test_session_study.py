"""End to end (issue 15, checks): a two-participant study folder made by run-session, its fNIRS
recordings brought in with import-nirs, read by analyse-study as a simulated study is.

The "device": a pylsl inlet on loopback records the ``nirsflow-triggers`` stream; the optical data
are the synthetic physiology of :mod:`sim.physio` driven by the session's own trial logs, on a
recording clock that starts 20 s before the session; the SNIRF carries the LSL marks as stim.
Marked ``study`` (about 2 CPU-minutes: 24 short trials and the whole analysis).
"""

from __future__ import annotations

import mne
import pandas as pd
import pytest
from _lsl_recorder import LslRecorder
from mne_nirs.io import write_raw_snirf

from nirsflow.io.import_nirs import import_nirs
from nirsflow.study import analyse_study
from sim.physio.session import TrialRecord, simulate_session
from sim.session import SimulatedClock, SyntheticPilot, run_session, session_paths
from sim.session.lsl import LslMarkerTap
from sim.study import StudyConfig

pytestmark = pytest.mark.study

CFG = StudyConfig.model_validate({
    "study": {"seed": 4, "participants": 2},  # the paper's 3 × 4 design
    "protocol": {"baseline_s": 10.0, "rest_s": 15.0, "end_rest_s": 10.0},
    "trial": {"facility": "small", "timeout_s": 3.0},
})
LEAD_S = 20.0


def _record_session(out, p: int) -> list[tuple[int, float]]:
    clock = SimulatedClock()
    lsl = LslMarkerTap(f"sub-{p:02d}", clock)
    try:
        with LslRecorder(f"nirsflow-triggers-sub-{p:02d}", lsl.triggers) as recorder:
            run_session(CFG, out, p, pilot_factory=lambda s, spec: SyntheticPilot(), clock=clock,
                        tap=lsl, practice=False)
    finally:
        lsl.close()
    assert len(recorder.got) == len(lsl.sent)
    return recorder.got


def _device_recording(out, p: int, got, path) -> None:
    paths = session_paths(out, p)
    ev = pd.read_csv(paths.events_tsv, sep="\t")
    records = [TrialRecord(run=int(x.run), modality=x.modality, delay_s=float(x.delay_s),
                           onset_s=float(x.onset) + LEAD_S, duration_s=float(x.duration),
                           n_corrections=0, n_near_misses=0, n_collisions=0,
                           collision_rate_pct=0.0, log_path=str(paths.log(int(x.run))))
               for x in ev.itertuples()]
    end = records[-1].onset_s + records[-1].duration_s + 30.0
    raw = simulate_session(records, duration_s=end, participant_index=p, study_seed=4,
                           config=CFG.physio, participant_id=f"sub-{p:02d}").raw.copy()
    t0 = got[0][1] - LEAD_S  # the session's first tag (instructions, session second 0)
    raw.set_annotations(mne.Annotations([ts - t0 for _, ts in got], [0.0] * len(got),
                                        [str(c) for c, _ in got]))
    write_raw_snirf(raw, str(path))


def test_analyse_study_reads_a_human_session_folder(tmp_path):
    out = tmp_path / "study"
    for p in (1, 2):
        got = _record_session(out, p)
        rec = tmp_path / f"device-sub-{p:02d}.snirf"
        _device_recording(out, p, got, rec)
        _, events, a = import_nirs(rec, out, p)
        assert a.matched == 12 and a.offset_s == pytest.approx(LEAD_S, abs=1e-3)
    results = analyse_study(out, tmp_path / "results", workers=1)
    measures = pd.read_csv(results / "tables" / "measures.csv")
    assert sorted(measures["participant"].unique()) == ["sub-01", "sub-02"]
    # every cell of the design for both participants, behaviour from the logs and HbO from the SNIRF
    cells = measures.groupby(["participant", "modality", "delay"]).size()
    assert len(cells) == 2 * 12
    assert {"collision_rate_pct", "rmse_m", "hbo_beta", "hbr_beta"} <= set(measures["measure"])
    assert measures["roi"].notna().any()
    assert (results / "tables" / "tests.csv").is_file() and (results / "report.html").is_file()
