"""nirsflow.quality: SCI against MNE, PSP against mne-nirs, saturation, the QC table."""

from __future__ import annotations

import sys
from pathlib import Path

import mne
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mne.preprocessing.nirs import optical_density, source_detector_distances
from mne.preprocessing.nirs import scalp_coupling_index as mne_sci
from mne_nirs.preprocessing import peak_power as mne_nirs_peak_power
from numpy.testing import assert_allclose, assert_array_equal

from nirsflow.config import PreprocessConfig, QualityConfig
from nirsflow.io import read_raw
from nirsflow.quality import (
    QC_COLUMNS,
    fnirs_pairs,
    peak_power,
    qc_table,
    saturation_mask,
    scalp_coupling_index,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _synthetic_session import synthetic_session  # noqa: E402

SCI_FILES = [
    "snirf/snirfsamples_neuro_run01.snirf",
    "snirf/nirsport2_2021-10-01_002.snirf",
    "snirf/homer3_nirx_15_3_recording.snirf",
    "snirf/snirfsamples_Simple_Probe.snirf",
    "nirx/nirscout_15_2_recording_w_short",
    "nirx/nirsport1_15_3_recording_w_saturation",
]
SATURATED = "nirx/nirsport1_15_3_recording_w_saturation"


@pytest.fixture(scope="module")
def neuro_od(real_fnirs):
    return optical_density(read_raw(real_fnirs / "snirf/snirfsamples_neuro_run01.snirf"))


@pytest.mark.parametrize("rel", SCI_FILES)
def test_sci_equals_mne(real_fnirs, rel):
    od = optical_density(read_raw(real_fnirs / rel))
    assert_allclose(scalp_coupling_index(od), mne_sci(od, verbose="error"), atol=1e-6, rtol=0)


def test_sci_flat_channel_is_zero(neuro_od):
    od = neuro_od.copy()
    od._data[0] = 0.0
    ours = scalp_coupling_index(od)
    assert ours[0] == 0.0
    assert_allclose(ours, mne_sci(od, verbose="error"), atol=1e-6)


def test_sci_needs_optical_density(real_fnirs):
    raw = read_raw(real_fnirs / "snirf/snirfsamples_neuro_run01.snirf")
    with pytest.raises(ValueError, match="optical density"):
        scalp_coupling_index(raw)


@settings(max_examples=15, deadline=None)
@given(
    coupling=st.floats(0.0, 3.0),
    scale=st.floats(0.1, 10.0),
    offset=st.floats(-1.0, 1.0),
    seed=st.integers(0, 2**16),
)
def test_sci_matches_mne_and_ignores_scale_and_offset(coupling, scale, offset, seed):
    """On random pairs with a shared cardiac part of any strength, SCI equals
    MNE's, and scaling or shifting one wavelength does not change it."""
    rng = np.random.default_rng(seed)
    sfreq, n = 10.0, 400
    t = np.arange(n) / sfreq
    heart = np.sin(2 * np.pi * 1.1 * t)
    data = np.stack([coupling * heart + rng.standard_normal(n) for _ in range(4)]) * 0.01
    names = ["S1_D1 760", "S1_D1 850", "S2_D1 760", "S2_D1 850"]
    info = mne.create_info(names, sfreq, "fnirs_od")
    for ch, wl in zip(info["chs"], (760, 850, 760, 850)):
        ch["loc"][3:9] = [0, 0, 0, 0.03, 0, 0]
        ch["loc"][9] = wl
    od = mne.io.RawArray(data, info, verbose="error")
    ours = scalp_coupling_index(od)
    assert_allclose(ours, mne_sci(od, verbose="error"), atol=1e-6)
    moved = od.copy()
    moved._data[1] = moved._data[1] * scale + offset
    assert_allclose(scalp_coupling_index(moved), ours, atol=1e-9)


def test_psp_equals_mne_nirs(neuro_od):
    ours, times = peak_power(neuro_od, time_window=10.0)
    _, ref, ref_times = mne_nirs_peak_power(neuro_od, time_window=10, threshold=-1.0, verbose="error")
    assert ours.shape == ref.shape == (18, 39)
    assert_allclose(ours, ref, rtol=1e-9, atol=1e-12)
    assert times == ref_times


def test_psp_last_window_ending_on_last_sample(neuro_od):
    """mne-nirs drops the last sample when the windows tile the recording exactly."""
    ws = int(np.ceil(5.0 * neuro_od.info["sfreq"]))
    od = neuro_od.copy().crop(tmax=neuro_od.times[7 * ws - 1])
    assert od.n_times == 7 * ws
    ours, _ = peak_power(od, time_window=5.0)
    _, ref, _ = mne_nirs_peak_power(od, time_window=5, threshold=-1.0, verbose="error")
    assert_allclose(ours, ref, rtol=1e-9, atol=1e-12)


def test_saturation_mask_equals_mne_nan_mode(real_fnirs):
    """The annotated saturation is exactly where MNE's saturated='nan' puts NaNs."""
    raw = read_raw(real_fnirs / SATURATED)
    nan = mne.io.read_raw_nirx(real_fnirs / SATURATED, saturated="nan", verbose="error")
    expected = np.isnan(nan.get_data())
    assert expected.sum() == 74
    assert_array_equal(saturation_mask(raw), expected)


def test_saturation_mask_clipping_and_non_positive(neuro_od, real_fnirs):
    raw = read_raw(real_fnirs / "snirf/snirfsamples_neuro_run01.snirf")
    assert not saturation_mask(raw).any()  # a clean recording: no false positives
    raw._data[2, 100:110] = raw._data[2].max() * 1.5  # detector at full scale
    raw._data[2, 500:502] = raw._data[2].max()  # too short a run to be clipping
    raw._data[5, 300:304] = 0.0
    raw._data[6, 400] = -1.0
    mask = saturation_mask(raw)
    expected = np.zeros_like(mask)
    expected[2, 100:110] = True
    expected[5, 300:304] = True
    expected[6, 400] = True
    assert_array_equal(mask, expected)
    assert not saturation_mask(neuro_od).any()  # no clipping test on optical density


def test_qc_table_columns_and_values(real_fnirs):
    raw = read_raw(real_fnirs / "snirf/snirfsamples_neuro_run01.snirf")
    qc = qc_table(raw)
    assert tuple(qc.columns) == QC_COLUMNS
    pairs = fnirs_pairs(raw.info)
    assert list(qc["channel"]) == [p.name for p in pairs]
    od = optical_density(raw)
    first = [p.picks[0] for p in pairs]
    sci = mne_sci(od, verbose="error")[first]
    assert_allclose(qc["sci"], sci, atol=1e-6)
    assert_allclose(qc["distance_mm"], source_detector_distances(raw.info)[first] * 1e3)
    _, psp, _ = mne_nirs_peak_power(od, threshold=-1.0, verbose="error")
    assert_allclose(qc["psp"], np.median(psp[first], axis=1), rtol=1e-9)
    assert list(qc["kept"]) == list(sci >= 0.5)
    assert (qc["saturated_fraction"] == 0).all()
    assert list(qc["wavelengths"].unique()) == ["690/830"]
    assert all(qc.loc[~qc["kept"], "reason"].str.startswith("SCI "))
    assert (qc.loc[qc["kept"], "reason"] == "").all()


def test_qc_threshold_is_configurable(real_fnirs):
    raw = read_raw(real_fnirs / "snirf/snirfsamples_neuro_run01.snirf")
    default = qc_table(raw)
    strict = qc_table(raw, QualityConfig(sci_threshold=0.9))
    assert strict["kept"].sum() < default["kept"].sum()
    assert list(strict["kept"]) == list(default["sci"] >= 0.9)
    via_pipeline_config = qc_table(raw, PreprocessConfig(quality=QualityConfig(sci_threshold=0.9)))
    assert list(via_pipeline_config["kept"]) == list(strict["kept"])


def test_qc_saturated_pair_excluded(real_fnirs):
    qc = qc_table(read_raw(real_fnirs / SATURATED)).set_index("channel")
    assert qc.loc["S5_D2", "saturated_fraction"] == pytest.approx(37 / 168)
    assert not qc.loc["S5_D2", "kept"]
    assert qc.loc["S5_D2", "reason"].startswith("saturated 22.0%")
    assert (qc.drop(index="S5_D2")["saturated_fraction"] == 0).all()


def test_qc_short_channels(real_fnirs):
    """Short channels as mne-nirs' get_short_channels finds them (same 15 mm limit)."""
    from mne_nirs.channels import get_short_channels

    raw = read_raw(real_fnirs / "nirx/nirscout_15_2_recording_w_short")
    qc = qc_table(raw)
    ref = {name.split(" ")[0] for name in get_short_channels(raw, max_dist=0.015).ch_names}
    assert set(qc.loc[qc["is_short"], "channel"]) == ref
    assert len(ref) == 5
    assert qc.set_index("channel").loc["S1_D9", "distance_mm"] == pytest.approx(7.76, abs=0.01)


def test_qc_recovers_injected_poor_coupling():
    raw, truth = synthetic_session(duration_s=120.0, n_long=14, n_short=2, n_poor=3, seed=3)
    qc = qc_table(raw)
    assert set(qc.loc[~qc["kept"], "channel"]) == set(truth["poor"])
    assert set(qc.loc[qc["is_short"], "channel"]) == set(truth["short"])


def test_qc_on_od_and_haemo(real_fnirs):
    raw = read_raw(real_fnirs / SATURATED)
    od = optical_density(raw)
    from_od = qc_table(od)
    from_raw = qc_table(raw)
    assert_allclose(from_od["sci"], from_raw["sci"])
    assert list(from_od["kept"]) == list(from_raw["kept"])  # saturation from the annotations
    haemo = mne.preprocessing.nirs.beer_lambert_law(od)
    qc = qc_table(haemo)
    assert qc["sci"].isna().all() and qc["psp"].isna().all()
    assert list(qc["wavelengths"].unique()) == ["hbo/hbr"]
    assert list(qc["kept"]) == list(from_raw["kept"])
