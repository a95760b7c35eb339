"""Optical density and the modified Beer-Lambert law (nirsflow.mbll).

References: MNE's ``beer_lambert_law`` / ``optical_density`` on real recordings,
Prahl's published table values, and Scholkmann & Wolf's published DPF values.
"""

from __future__ import annotations

import mne
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from nirsflow.errors import UserError
from nirsflow.mbll import (
    beer_lambert,
    concentration_to_od,
    dpf_scholkmann_wolf,
    extinction_coefficients,
    optical_density,
)

mne.set_log_level("error")

BL_FILES = [
    "snirf/snirfsamples_neuro_run01.snirf",
    "snirf/nirsport2_2021-10-01_002.snirf",
    "snirf/mnenirs_20220217_nirx_15_3_recording.snirf",
]


def _read(real_fnirs, rel):
    return mne.io.read_raw_snirf(real_fnirs / rel, verbose="error").load_data()


def _max_rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def _tiny_od(wavelengths=(760, 850), distance_m=0.03, n_times=50):
    """One source-detector pair of OD channels with a montage of known distance."""
    names = [f"S1_D1 {w}" for w in wavelengths]
    info = mne.create_info(names, sfreq=10.0, ch_types="fnirs_od")
    for ch, w in zip(info["chs"], wavelengths):
        ch["loc"][3:6] = [0.0, 0.0, 0.0]  # source position (m)
        ch["loc"][6:9] = [distance_m, 0.0, 0.0]  # detector position (m)
        ch["loc"][9] = w
    return mne.io.RawArray(np.zeros((len(names), n_times)), info, verbose="error")


# --- extinction table -----------------------------------------------------------------


def test_extinction_matches_prahl_published_rows():
    # Prahl's OMLC table, rows 760 and 850 nm (cm^-1/M, decadic)
    assert_allclose(extinction_coefficients([760, 850]), [[586, 1548.52], [1058, 691.32]])


def test_extinction_interpolates_like_mne():
    from mne.preprocessing.nirs._beer_lambert_law import _load_absorption

    wl = np.array([690.0, 761.0, 829.5, 850.0])
    # MNE multiplies the decadic table by 0.2303 after interp1d(kind="linear")
    assert_allclose(extinction_coefficients(wl) * 0.2303, _load_absorption(wl), rtol=1e-12)


def test_extinction_outside_table_is_user_error():
    with pytest.raises(UserError, match="outside the extinction table"):
        extinction_coefficients([1100])


# --- DPF ------------------------------------------------------------------------------


@pytest.mark.parametrize(("age", "published"), [(20, (6.00, 4.94)), (30, (6.30, 5.23))])
def test_dpf_scholkmann_wolf_published_values(age, published):
    assert_allclose(dpf_scholkmann_wolf([760, 850], age), published, atol=0.005)


def test_dpf_scalar_and_bad_age():
    assert isinstance(dpf_scholkmann_wolf(760, 20), float)
    with pytest.raises(UserError, match="age"):
        dpf_scholkmann_wolf(760, -3)
    with pytest.raises(UserError, match="age"):
        dpf_scholkmann_wolf(760, None)


# --- optical density ------------------------------------------------------------------


def test_optical_density_equals_mne(real_fnirs):
    raw = _read(real_fnirs, BL_FILES[0])
    before = raw.get_data().copy()
    ours = optical_density(raw)
    theirs = mne.preprocessing.nirs.optical_density(raw)
    assert_allclose(ours.get_data(), theirs.get_data(), rtol=0, atol=0)
    assert set(ours.get_channel_types()) == {"fnirs_od"}
    assert_allclose(raw.get_data(), before, rtol=0, atol=0)  # input untouched


def test_optical_density_wrong_domain_and_nan(real_fnirs):
    raw = _read(real_fnirs, BL_FILES[0])
    od = optical_density(raw)
    with pytest.raises(UserError, match="should be run on raw intensity"):
        optical_density(od)
    raw._data[3, 100] = np.nan
    with pytest.raises(UserError, match="NaN"):
        optical_density(raw)


# --- Beer-Lambert ---------------------------------------------------------------------


@pytest.mark.parametrize("rel", BL_FILES)
@pytest.mark.parametrize("ppf", [6.0, (5.5, 6.5)])
def test_beer_lambert_equals_mne(real_fnirs, rel, ppf):
    od = mne.preprocessing.nirs.optical_density(_read(real_fnirs, rel))
    before = od.get_data().copy()
    ours = beer_lambert(od, ppf=ppf)
    theirs = mne.preprocessing.nirs.beer_lambert_law(od, ppf=ppf)
    assert ours.ch_names == theirs.ch_names
    assert ours.get_channel_types() == theirs.get_channel_types()
    assert _max_rel(ours.get_data(), theirs.get_data()) < 1e-10
    assert_allclose(od.get_data(), before, rtol=0, atol=0)


def test_beer_lambert_age_uses_scholkmann_wolf(real_fnirs):
    od = mne.preprocessing.nirs.optical_density(_read(real_fnirs, BL_FILES[0]))  # 690/830 nm

    def dpf(lam, a):  # the published formula, written out independently
        return 223.3 + 0.05624 * a**0.8493 - 5.723e-7 * lam**3 + 0.001245 * lam**2 - 0.9025 * lam

    ours = beer_lambert(od, age_years=25.0)
    theirs = mne.preprocessing.nirs.beer_lambert_law(od, ppf=(dpf(690, 25.0), dpf(830, 25.0)))
    assert _max_rel(ours.get_data(), theirs.get_data()) < 1e-10


def test_inverse_mbll_round_trip_on_real_montage(real_fnirs):
    # NIRSport2 export: channels are not pair-interleaved, so match them by name
    od = mne.preprocessing.nirs.optical_density(_read(real_fnirs, BL_FILES[1]))
    pairs = sorted({name.split()[0] for name in od.ch_names})
    rng = np.random.default_rng(np.random.SeedSequence(20240602))
    hbo = rng.normal(0, 2e-6, (len(pairs), od.n_times))  # mol/L
    hbr = rng.normal(0, 1e-6, (len(pairs), od.n_times))
    all_dist = mne.preprocessing.nirs.source_detector_distances(od.info)
    dist = np.array([all_dist[od.ch_names.index(f"{p} 760")] for p in pairs])
    synth = concentration_to_od(hbo, hbr, wavelengths_nm=[760, 850], distance_m=dist, ppf=6.0)
    for i, name in enumerate(od.ch_names):
        pair, wl = name.split()
        od._data[i] = synth[[760, 850].index(int(wl)), pairs.index(pair)]
    hb = mne.preprocessing.nirs.beer_lambert_law(od, ppf=6.0)
    for k, truth in (("hbo", hbo), ("hbr", hbr)):
        got = np.array([hb.get_data(picks=[f"{p} {k}"])[0] for p in pairs])
        assert_allclose(got, truth, rtol=1e-10, atol=1e-18)


@settings(max_examples=25, deadline=None)
@given(
    wl=st.tuples(st.integers(650, 780), st.integers(800, 950)),
    distance=st.floats(0.01, 0.05),
    ppf=st.tuples(st.floats(3.0, 8.0), st.floats(3.0, 8.0)),
    seed=st.integers(0, 2**32 - 1),
)
def test_mbll_round_trip_property(wl, distance, ppf, seed):
    rng = np.random.default_rng(seed)
    hbo, hbr = rng.normal(0, 1e-6, (2, 50))
    od = _tiny_od(wl, distance)
    od._data[:] = concentration_to_od(hbo, hbr, wavelengths_nm=wl, distance_m=distance, ppf=ppf)
    hb = beer_lambert(od, ppf=ppf).get_data()
    assert_allclose(hb[0], hbo, rtol=1e-9, atol=1e-20)
    assert_allclose(hb[1], hbr, rtol=1e-9, atol=1e-20)


def test_beer_lambert_user_errors(real_fnirs):
    raw = _read(real_fnirs, BL_FILES[0])
    with pytest.raises(UserError, match="should be run on optical density"):
        beer_lambert(raw)
    od = optical_density(raw)
    with pytest.raises(UserError, match="ppf must be one number or one per wavelength"):
        beer_lambert(od, ppf=(6.0, 6.0, 6.0))
    with pytest.raises(UserError, match="two or more wavelengths"):
        beer_lambert(_tiny_od(wavelengths=(760,)))
    flat = _tiny_od(distance_m=0.0)
    with pytest.raises(UserError, match="distances are all zero"):
        beer_lambert(flat)
