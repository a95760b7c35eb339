"""nirsflow.preprocess: the pipeline against the same steps done with MNE calls."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import mne
import numpy as np
import pandas as pd
import pytest
from mne.preprocessing.nirs import (
    beer_lambert_law,
    optical_density,
    temporal_derivative_distribution_repair,
)
from mne.preprocessing.nirs import scalp_coupling_index as mne_sci
from numpy.testing import assert_allclose, assert_array_equal

from nirsflow.config import PreprocessConfig
from nirsflow.errors import UserError
from nirsflow.io import read_raw
from nirsflow.motion import wavelet_motion_correction
from nirsflow.preprocess import OUTPUT_FILES, load_config, preprocess, write_result

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _synthetic_session import synthetic_session  # noqa: E402

NEURO = "snirf/snirfsamples_neuro_run01.snirf"


def cfg(**sections) -> PreprocessConfig:
    return PreprocessConfig.model_validate(sections)


def mne_filter(od):
    return od.copy().filter(
        0.04, 0.15, l_trans_bandwidth=0.02, h_trans_bandwidth=0.05, picks="fnirs", verbose="error"
    )


def rel_err(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.fixture(scope="module")
def neuro(real_fnirs):
    return read_raw(real_fnirs / NEURO)


@pytest.fixture(scope="module")
def neuro_result(neuro):
    return preprocess(neuro)


def test_default_pipeline_is_wavelet_filter_mbll(neuro, neuro_result):
    """Paper IV-C: OD -> SCI -> wavelet -> FIR 0.04-0.15 Hz -> MBLL (ppf 6)."""
    od = optical_density(neuro)
    expected = beer_lambert_law(mne_filter(wavelet_motion_correction(od)), ppf=6.0)
    haemo = neuro_result.haemo
    assert haemo.ch_names == expected.ch_names
    assert set(haemo.get_channel_types()) == {"hbo", "hbr"}
    assert rel_err(haemo.get_data(), expected.get_data()) < 1e-10
    assert [s["status"] for s in neuro_result.summary["steps"]] == ["applied"] * 5


def test_excluded_pairs_are_the_low_sci_ones(neuro, neuro_result):
    sci = mne_sci(optical_density(neuro), verbose="error")
    low = sorted({n.split(" ")[0] for n, s in zip(neuro.ch_names, sci) if s < 0.5})
    assert low == ["S1_D1", "S2_D3"]
    assert sorted({b.split(" ")[0] for b in neuro_result.haemo.info["bads"]}) == low
    assert len(neuro_result.haemo.info["bads"]) == 2 * len(low)
    assert sorted({b.split(" ")[0] for b in neuro_result.od.info["bads"]}) == low
    s = neuro_result.summary
    assert (s["n_pairs"], s["n_kept"], s["n_excluded"]) == (9, 7, 2)
    assert sorted(s["excluded"]) == low
    json.dumps(s)  # serialisable
    text = neuro_result.summary_text()
    assert "kept: 7 of 9 pairs" in text and "S1_D1" in text
    assert len(text.splitlines()) < 25


def test_input_not_modified(neuro):
    before = neuro.get_data().copy()
    preprocess(neuro, cfg(motion={"method": "none"}))
    assert_array_equal(neuro.get_data(), before)
    assert neuro.info["bads"] == []


@pytest.mark.parametrize("method", ["none", "tddr"])
def test_equals_mne_chain(neuro, method):
    od = optical_density(neuro)
    if method == "tddr":
        od = temporal_derivative_distribution_repair(od, verbose="error")
    expected = beer_lambert_law(mne_filter(od), ppf=6.0)
    ours = preprocess(neuro, cfg(motion={"method": method}))
    assert rel_err(ours.haemo.get_data(), expected.get_data()) < 1e-10


def test_ppf_and_filter_off(neuro):
    ours = preprocess(neuro, cfg(motion={"method": "none"}, filter={"enabled": False}, mbll={"ppf": 5.0}))
    expected = beer_lambert_law(optical_density(neuro), ppf=5.0)
    assert rel_err(ours.haemo.get_data(), expected.get_data()) < 1e-12
    assert ours.summary["steps"][3]["status"] == "skipped"


def test_od_input_skips_conversion(neuro):
    c = cfg(motion={"method": "none"})
    from_raw = preprocess(neuro, c)
    from_od = preprocess(optical_density(neuro), c)
    assert from_od.summary["input"] == "od"
    assert from_od.summary["steps"][0]["status"] == "skipped"
    assert_allclose(from_od.haemo.get_data(), from_raw.haemo.get_data(), rtol=1e-12, atol=1e-20)
    assert from_od.haemo.info["bads"] == from_raw.haemo.info["bads"]


def test_haemo_input_is_filtered_only(neuro):
    haemo = beer_lambert_law(optical_density(neuro))
    out = preprocess(haemo)
    status = {s["step"]: s["status"] for s in out.summary["steps"]}
    assert status == {
        "optical_density": "skipped", "quality": "applied", "motion": "skipped",
        "filter": "applied", "beer_lambert": "skipped",
    }
    assert out.od is None
    assert rel_err(out.haemo.get_data(), mne_filter(haemo).get_data()) < 1e-10
    assert out.qc["sci"].isna().all()


def test_synthetic_ground_truth_exclusions():
    raw, truth = synthetic_session(duration_s=240.0, n_long=14, n_short=2, n_poor=3, seed=5)
    out = preprocess(raw)
    assert sorted(out.summary["excluded"]) == sorted(truth["poor"])
    assert sorted({b.split(" ")[0] for b in out.haemo.info["bads"]}) == sorted(truth["poor"])


def test_every_pair_excluded_still_runs(real_fnirs):
    out = preprocess(read_raw(real_fnirs / "snirf/snirfsamples_Simple_Probe.snirf"))
    assert out.summary["n_kept"] == 0
    assert sorted(out.haemo.info["bads"]) == sorted(out.haemo.ch_names)


def test_age_dpf_needs_age():
    with pytest.raises(ValueError, match="age_years"):
        cfg(mbll={"dpf": "age"})


def test_write_result_round_trip(neuro_result, tmp_path):
    out = write_result(neuro_result, tmp_path / "out")
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    back = read_raw(out / "haemo.snirf")
    assert back.ch_names == neuro_result.haemo.ch_names
    assert_allclose(back.get_data(), neuro_result.haemo.get_data(), rtol=1e-12, atol=1e-20)
    qc = pd.read_csv(out / "qc.csv", keep_default_na=False)
    assert list(qc["channel"]) == list(neuro_result.qc["channel"])
    assert list(qc["kept"]) == list(neuro_result.qc["kept"])
    channels = pd.read_csv(out / "channels.tsv", sep="\t")
    assert sorted(channels.loc[channels["status"] == "bad", "name"]) == sorted(neuro_result.haemo.info["bads"])
    assert json.loads((out / "summary.json").read_text())["config_hash"] == neuro_result.summary["config_hash"]
    write_result(neuro_result, out)  # an earlier output is replaced


def test_write_result_leaves_nothing_on_failure(neuro_result, tmp_path, monkeypatch):
    import mne_nirs.io

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(mne_nirs.io, "write_raw_snirf", boom)
    with pytest.raises(UserError, match="cannot write the output"):
        write_result(neuro_result, tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_write_result_refuses_a_foreign_folder(neuro_result, tmp_path):
    (tmp_path / "thesis.tex").write_text("x")
    with pytest.raises(UserError, match="other files"):
        write_result(neuro_result, tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["thesis.tex"]


def test_load_config_layouts(tmp_path):
    flat = tmp_path / "a.toml"
    flat.write_text("[quality]\nsci_threshold = 0.6\n[motion]\nmethod = 'tddr'\n")
    nested = tmp_path / "b.toml"
    nested.write_text("[preprocess.quality]\nsci_threshold = 0.6\n[preprocess.motion]\nmethod = 'tddr'\n")
    assert load_config(flat) == load_config(nested)
    assert load_config(flat).quality.sci_threshold == 0.6
    assert load_config(flat).filter == PreprocessConfig().filter
    bad = tmp_path / "c.toml"
    bad.write_text("[quality]\nsci_treshold = 0.6\n")
    with pytest.raises(UserError, match="unknown key 'quality.sci_treshold'"):
        load_config(bad)


def test_config_must_be_typed(neuro):
    with pytest.raises(TypeError):
        preprocess(neuro, {"quality": {}})


def test_mixed_channel_kinds_rejected(neuro):
    od = optical_density(neuro)
    mixed = neuro.copy().add_channels([od.copy().rename_channels(lambda n: n + "x")], force_update_info=True)
    assert set(mixed.get_channel_types()) == {"fnirs_cw_amplitude", "fnirs_od"}
    with pytest.raises(UserError, match="one kind"):
        preprocess(mixed)


def test_result_is_a_raw(neuro_result):
    assert isinstance(neuro_result.haemo, mne.io.BaseRaw)
    assert isinstance(neuro_result.od, mne.io.BaseRaw)
