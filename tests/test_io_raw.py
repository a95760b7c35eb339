"""nirsflow.io.read_raw on the real recordings, BIDS paths and bad files.

What is equal between two sources of the same session was found by experiment
on these files and is stated in each test.
"""

from __future__ import annotations

import shutil

import h5py
import mne
import numpy as np
import pytest
from mne.preprocessing.nirs import source_detector_distances
from mne_nirs.io import write_raw_snirf
from numpy.testing import assert_allclose, assert_array_equal

from nirsflow.errors import UserError
from nirsflow.io import read_raw
from nirsflow.io.raw import signal_kind

# (relative path, n_channels, sfreq in Hz) as MNE's readers report them
RECORDINGS = [
    ("snirf/homer3_nirx_15_3_recording.snirf", 26, 12.5),
    ("snirf/mnenirs_20220217_nirx_15_3_recording.snirf", 26, 12.5),
    ("snirf/nirsport2_2021-10-01_002.snirf", 44, 10.172526041666666),
    ("snirf/snirfsamples_Simple_Probe.snirf", 8, 10.0),
    ("snirf/snirfsamples_neuro_run01.snirf", 18, 20.033076758495838),
    ("nirx/nirscout_15_2_recording_w_short", 26, 12.5),
    ("nirx/nirsport1_15_3_recording_w_saturation", 26, 10.416667),
    ("nirx/nirsport2_aurora_2021_9", 44, 10.172526041666666),
]


@pytest.mark.parametrize(("rel", "n_channels", "sfreq"), RECORDINGS, ids=[r[0] for r in RECORDINGS])
def test_every_real_recording_reads(real_fnirs, rel, n_channels, sfreq):
    raw = read_raw(real_fnirs / rel)
    assert isinstance(raw, mne.io.BaseRaw)
    assert raw.preload
    assert signal_kind(raw) == "intensity"
    assert len(raw.ch_names) == n_channels
    assert raw.info["sfreq"] == pytest.approx(sfreq)
    ref = (
        mne.io.read_raw_snirf(real_fnirs / rel, verbose="error")
        if rel.endswith(".snirf")
        else mne.io.read_raw_nirx(real_fnirs / rel, verbose="error")
    )
    assert_array_equal(raw.get_data(), ref.get_data())


def test_nirsport2_snirf_export_equals_its_nirx_folder(real_fnirs):
    """Aurora's SNIRF export and the raw NIRx folder of one NIRSport2 session.

    Found equal: the set of channels (the SNIRF lists all 760 nm channels
    first, the folder interleaves wavelengths, so channels are matched by
    name), the number of samples, the sampling rate, the intensities (to
    1.3e-16 relative: float rounding only; tolerance 1e-12), the
    source-detector distances (to 1e-5 mm; tolerance 1e-3 mm) and the marker
    onsets. Not equal: optode coordinates (the NIRx reader moves them to
    MNE's head frame, up to 37 mm away), marker labels ('1' vs '1.0') and
    durations (10 s vs 1 s), and meas_date (0.75 s apart).
    """
    snirf = read_raw(real_fnirs / "snirf/nirsport2_2021-10-01_002.snirf")
    nirx = read_raw(real_fnirs / "nirx/nirsport2_aurora_2021_9")
    assert snirf.ch_names != nirx.ch_names
    assert sorted(snirf.ch_names) == sorted(nirx.ch_names)
    nirx = nirx.reorder_channels(snirf.ch_names)
    assert snirf.n_times == nirx.n_times == 2762
    assert snirf.info["sfreq"] == nirx.info["sfreq"]
    assert_allclose(snirf.get_data(), nirx.get_data(), rtol=1e-12, atol=0)
    assert_allclose(
        source_detector_distances(snirf.info) * 1e3,
        source_detector_distances(nirx.info) * 1e3,
        atol=1e-3,
    )
    assert_allclose(snirf.annotations.onset, nirx.annotations.onset, atol=0.5 / snirf.info["sfreq"])


def test_mnenirs_and_homer3_writers_give_the_same_intensities(real_fnirs):
    """MNE-NIRS and Homer3 writing the same NIRScout recording.

    Found equal: channel names and order, sampling rate and every intensity
    sample, bit for bit (tolerance 0). Not equal: Homer3 keeps only the 2D
    layout of the optodes with LengthUnit 'mm' while its numbers are in cm,
    so its source-detector distances come out 10.0x too small (3.04 mm
    instead of 30.4 mm); Homer3 writes each marker twice, under other codes.
    """
    mnenirs = read_raw(real_fnirs / "snirf/mnenirs_20220217_nirx_15_3_recording.snirf")
    homer3 = read_raw(real_fnirs / "snirf/homer3_nirx_15_3_recording.snirf")
    assert homer3.ch_names == mnenirs.ch_names
    assert homer3.info["sfreq"] == mnenirs.info["sfreq"]
    assert_array_equal(homer3.get_data(), mnenirs.get_data())
    ratio = source_detector_distances(mnenirs.info) / source_detector_distances(homer3.info)
    assert np.median(ratio) == pytest.approx(10.0, rel=0.05)


def test_bids_nirs_folder_and_subject_folder(real_fnirs, tmp_path):
    nirs = tmp_path / "sub-01" / "nirs"
    nirs.mkdir(parents=True)
    src = real_fnirs / "snirf/nirsport2_2021-10-01_002.snirf"
    (nirs / "sub-01_task-teleop_nirs.snirf").symlink_to(src)
    direct = read_raw(src).get_data()
    assert_array_equal(read_raw(nirs).get_data(), direct)
    assert_array_equal(read_raw(tmp_path / "sub-01").get_data(), direct)
    (nirs / "sub-01_task-other_nirs.snirf").symlink_to(src)
    with pytest.raises(UserError, match="2 SNIRF files"):
        read_raw(nirs)


def test_nirx_header_file_reads_its_folder(real_fnirs):
    folder = real_fnirs / "nirx/nirscout_15_2_recording_w_short"
    assert_array_equal(
        read_raw(folder / "NIRS-2019-08-23_001.hdr").get_data(), read_raw(folder).get_data()
    )


def test_saturated_nirsport_samples_become_annotations(real_fnirs):
    raw = read_raw(real_fnirs / "nirx/nirsport1_15_3_recording_w_saturation")
    assert np.isfinite(raw.get_data()).all()
    sat = [a for a in raw.annotations if a["description"] == "BAD_SATURATED"]
    assert len(sat) == 3
    assert all(set(a["ch_names"]) == {"S5_D2 760", "S5_D2 850"} for a in sat)


@pytest.mark.parametrize("kind", ["od", "haemo"])
def test_processed_snirf_is_accepted(real_fnirs, tmp_path, kind):
    raw = read_raw(real_fnirs / "snirf/mnenirs_20220217_nirx_15_3_recording.snirf")
    data = mne.preprocessing.nirs.optical_density(raw)
    if kind == "haemo":
        data = mne.preprocessing.nirs.beer_lambert_law(data)
    write_raw_snirf(data, str(tmp_path / "x.snirf"))
    back = read_raw(tmp_path / "x.snirf")
    assert signal_kind(back) == kind
    assert_allclose(back.get_data(), data.get_data(), rtol=1e-12, atol=1e-20)


# --- bad input: one UserError naming the file --------------------------------


def test_missing_path(tmp_path):
    with pytest.raises(UserError, match="no such file") as err:
        read_raw(tmp_path / "nope.snirf")
    assert err.value.path == str(tmp_path / "nope.snirf")


def test_truncated_snirf(real_fnirs, tmp_path):
    blob = (real_fnirs / "snirf/nirsport2_2021-10-01_002.snirf").read_bytes()
    bad = tmp_path / "half.snirf"
    bad.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(UserError, match="cannot be read as SNIRF") as err:
        read_raw(bad)
    assert str(bad) in err.value.one_line()


@pytest.mark.parametrize("name", ["notes.snirf", "notes.txt"])
def test_not_snirf(tmp_path, name):
    bad = tmp_path / name
    bad.write_text("onset,duration\n1,2\n")
    with pytest.raises(UserError, match="SNIRF") as err:
        read_raw(bad)
    assert err.value.path == str(bad)


def test_folder_without_recording(tmp_path):
    with pytest.raises(UserError, match="no SNIRF file"):
        read_raw(tmp_path)


def single_wavelength_copy(src, dst):
    """Copy a SNIRF file keeping only the channels of its first wavelength."""
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        block = f["nirs/data1"]
        lists = sorted(
            (k for k in block if k.startswith("measurementList")),
            key=lambda k: int(k[len("measurementList"):]),
        )
        keep = [k for k in lists if int(np.squeeze(block[k]["wavelengthIndex"][()])) == 1]
        series = block["dataTimeSeries"][()]
        del block["dataTimeSeries"]
        block["dataTimeSeries"] = series[:, [lists.index(k) for k in keep]]
        for k in lists:
            if k not in keep:
                del block[k]
        for n, k in enumerate(keep):
            block.move(k, f"_tmp{n}")
        for n in range(len(keep)):
            block.move(f"_tmp{n}", f"measurementList{n + 1}")


def nan_copy(src, dst):
    """Copy a SNIRF file with NaNs written into one channel."""
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        f["nirs/data1/dataTimeSeries"][10:20, 3] = np.nan


def test_single_wavelength(real_fnirs, tmp_path):
    bad = tmp_path / "one_wl.snirf"
    single_wavelength_copy(real_fnirs / "snirf/mnenirs_20220217_nirx_15_3_recording.snirf", bad)
    with pytest.raises(UserError, match="single wavelength") as err:
        read_raw(bad)
    assert err.value.path == str(bad)


def test_nans_in_data(real_fnirs, tmp_path):
    bad = tmp_path / "nan.snirf"
    nan_copy(real_fnirs / "snirf/mnenirs_20220217_nirx_15_3_recording.snirf", bad)
    with pytest.raises(UserError, match="NaN") as err:
        read_raw(bad)
    assert err.value.path == str(bad)


def test_channels_sidecar_marks_bads(real_fnirs, tmp_path):
    """A BIDS channels.tsv beside the SNIRF file marks its status=bad channels."""
    import mne

    src = real_fnirs / "snirf" / "snirfsamples_neuro_run01.snirf"
    link = tmp_path / "sub-01_task-x_nirs.snirf"
    link.symlink_to(src)
    names = mne.io.read_raw_snirf(src, verbose="error").ch_names
    rows = ["name\ttype\tunits\tstatus"] + [
        f"{n}\tNIRSCWAMPLITUDE\tV\t{'bad' if i in (0, 1) else 'good'}" for i, n in enumerate(names)
    ]
    (tmp_path / "sub-01_task-x_channels.tsv").write_text("\n".join(rows) + "\n")
    assert read_raw(link).info["bads"] == names[:2]
    assert read_raw(src).info["bads"] == []
