"""Synthetic NASA-TLX (sim.physio.tlx) and its reading and testing (nirsflow.subjective)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from nirsflow.errors import UserError
from nirsflow.stats import run_tests
from nirsflow.subjective import TLX_MEASURES, read_tlx, tlx_measures, tlx_table
from sim.physio.config import DemandConfig, TlxConfig, WorkloadConfig
from sim.physio.demands import demands_from_counts
from sim.physio.tlx import SUBSCALES, TLX_COLUMNS, rate_tlx, tlx_json, tlx_tsv
from sim.physio.workload import draw_participant, trial_workload

WL = WorkloadConfig(trial_demand_sd=0.0, capacity_mean=50.0)


def loads(delays, n_corrections=20):
    person = draw_participant(np.random.default_rng(0), WL)
    out = []
    for d in delays:
        s = demands_from_counts(0.0, 60.0, delay_s=d, n_corrections=n_corrections,
                                n_near_misses=1, collision_rate_pct=0.0, cfg=DemandConfig(),
                                sfreq=10.0)
        out.append((s, trial_workload(s, person, WL)))
    return out


def test_ratings_on_the_scale_and_raw_total_is_the_mean():
    lo = loads([0.0, 1.0] * 10)
    t = rate_tlx(lo, range(1, 21), ["x"] * 20, np.random.default_rng(1), TlxConfig())
    assert list(t.columns) == list(TLX_COLUMNS)
    sub = t[[f"tlx_{s}" for s in SUBSCALES]].to_numpy()
    assert ((sub >= 0) & (sub <= 100)).all() and (sub % 5 == 0).all()
    np.testing.assert_allclose(t["tlx_raw"], sub.mean(axis=1), atol=1e-4)


def test_mental_demand_follows_the_demand_model_not_a_label():
    cfg = TlxConfig(noise_sd=0.0, anchor_sd=0.0, gain_sd=0.0)
    lo = loads([0.0, 1.0])
    t = rate_tlx(lo, [1, 2], ["egocentric/0.0", "egocentric/1.0"], np.random.default_rng(1), cfg)
    d = [w.demand.mean() for _, w in lo]
    expected = [cfg.anchor["mental"] + cfg.gain["mental"] * (x - cfg.reference["mental"])
                for x in d]
    np.testing.assert_allclose(t["tlx_mental"], 5 * np.round(np.array(expected) / 5))
    assert t["tlx_mental"].iloc[1] > t["tlx_mental"].iloc[0]
    # same loads, other labels: same ratings
    t2 = rate_tlx(lo, [1, 2], ["exocentric/0.0", "haptic/1.0"], np.random.default_rng(1), cfg)
    assert t2.drop(columns="trial_type").equals(t.drop(columns="trial_type"))


def _write(tmp_path, rows_by_pid):
    for pid, rows in rows_by_pid.items():
        beh = tmp_path / pid / "beh"
        beh.mkdir(parents=True)
        for _, r in rows.iterrows():
            (beh / f"{pid}_task-teleop_run-{int(r['run']):02d}_beh.tsv").write_text(tlx_tsv(r))
    (tmp_path / "task-teleop_beh.json").write_text(tlx_json())


def test_bids_files_roundtrip_and_become_measures(tmp_path):
    rng = np.random.default_rng(3)
    conds = [(m, d) for m in ("egocentric", "haptic", "exocentric") for d in (0.0, 1.0)]
    by_pid, trials = {}, []
    for i in range(8):
        pid = f"sub-{i + 1:02d}"
        lo = loads([d for _, d in conds])
        by_pid[pid] = rate_tlx(lo, range(1, 7), [f"{m}/{d:.1f}" for m, d in conds], rng,
                               TlxConfig())
        trials += [{"participant": pid, "run": k + 1, "modality": m, "delay": d}
                   for k, (m, d) in enumerate(conds)]
    _write(tmp_path, by_pid)
    back = read_tlx(tmp_path / "sub-01" / "beh", "sub-01")
    np.testing.assert_allclose(back[list(TLX_MEASURES)].to_numpy(),
                               by_pid["sub-01"][list(TLX_MEASURES)].to_numpy())
    study = SimpleNamespace(root=tmp_path, participants=[SimpleNamespace(id=p) for p in by_pid])
    m = tlx_measures(study, pd.DataFrame(trials))
    assert set(m["measure"]) == set(TLX_MEASURES) and (m["roi"] == "").all()
    assert len(m) == 8 * 6 * 7
    tests = run_tests(m)  # the same per-delay tests as the behaviour
    assert {"friedman", "wilcoxon"} <= set(tests["test"])
    assert set(tests["measure"]) == set(TLX_MEASURES)
    table = tlx_table(m)
    assert len(table) == 6 and "Raw TLX" in table.columns


def test_out_of_range_rating_is_a_user_error(tmp_path):
    beh = tmp_path / "beh"
    beh.mkdir()
    (beh / "sub-01_task-teleop_run-01_beh.tsv").write_text(
        "trial_type\ttlx_mental\ttlx_raw\negocentric/0.0\t120\t50\n")
    with pytest.raises(UserError, match="outside 0-100"):
        read_tlx(beh, "sub-01")
