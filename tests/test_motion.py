"""Motion correction (nirsflow.motion): wavelet (Molavi & Dumont 2012) and TDDR.

References: a literal per-channel, block-by-block implementation of Homer3's
layout (``_wavelet_reference``), PyWavelets' own ``iswt``, MNE's TDDR, and
artifacts of known size injected into a real recording.
"""

from __future__ import annotations

import mne
import numpy as np
import pytest
import pywt
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from nirsflow.errors import UserError
from nirsflow.filters import bandpass
from nirsflow.motion import tddr, wavelet_correct, wavelet_motion_correction
from nirsflow.motion._wavelet import _forward, _inverse, to_time_order
from nirsflow.motion._wavelet_reference import wavelet_correct_reference

mne.set_log_level("error")

NEURO = "snirf/snirfsamples_neuro_run01.snirf"
CLEAN_SEGMENT_S = (160.0, 380.0)  # the part of neuro_run01 without visible motion artifacts


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


@pytest.fixture(scope="module")
def clean_od(real_fnirs):
    """Optical density of the artifact-free segment of a real recording (18 ch, 20 Hz)."""
    raw = mne.io.read_raw_snirf(real_fnirs / NEURO, verbose="error").load_data()
    raw.crop(*CLEAN_SEGMENT_S)
    return mne.preprocessing.nirs.optical_density(raw)


def _spikes(x, sfreq, rng):
    """6 Hann-shaped spikes per channel, 0.3-1 s long, 10-20 x the channel's SD."""
    out = np.zeros_like(x)
    for c in range(x.shape[0]):
        for t0 in rng.choice(np.arange(100, x.shape[1] - 100), 6, replace=False):
            width = int(sfreq * rng.uniform(0.3, 1.0))
            amp = rng.choice([-1, 1]) * rng.uniform(10, 20) * x[c].std()
            out[c, t0 : t0 + width] += amp * np.hanning(width)
    return out


def _shifts(x, rng):
    """2 baseline shifts per channel, 3-6 x the channel's SD."""
    out = np.zeros_like(x)
    for c in range(x.shape[0]):
        for t0 in rng.choice(np.arange(300, x.shape[1] - 300), 2, replace=False):
            out[c, t0:] += rng.choice([-1, 1]) * rng.uniform(3, 6) * x[c].std()
    return out


def _synthetic_physiology(n_channels=8, sfreq=10.0, duration_s=600.0, seed=3):
    """Artifact-free OD: cardiac 1.05 Hz, respiration 0.25 Hz, Mayer 0.1 Hz, white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(sfreq * duration_s)) / sfreq
    parts = [(0.01, 1.05), (0.02, 0.25), (0.02, 0.1)]
    x = np.stack(
        [
            sum(a * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for a, f in parts)
            + 0.003 * rng.normal(size=t.size)
            for _ in range(n_channels)
        ]
    )
    names = [f"S{i // 2 + 1}_D1 {(760, 850)[i % 2]}" for i in range(n_channels)]
    info = mne.create_info(names, sfreq, ch_types="fnirs_od")
    for ch in info["chs"]:
        ch["loc"][9] = float(ch["ch_name"].split()[1])
    return mne.io.RawArray(x, info, verbose="error")


def _with(raw, data):
    out = raw.copy()
    out._data[:] = data
    return out


# --- the vectorised kernel against the block-by-block reference --------------------


@pytest.mark.parametrize(
    ("n_times", "level", "iqr", "wavelet"),
    [(1000, 4, 1.5, "db2"), (1024, 4, 1.5, "db2"), (777, 3, 0.8, "db2"), (3000, 5, 1.5, "db4")],
)
def test_wavelet_equals_block_reference(n_times, level, iqr, wavelet):
    rng = np.random.default_rng(n_times)
    x = np.cumsum(rng.normal(size=(3, n_times)), axis=1) * 1e-3
    x[:, n_times // 3 : n_times // 3 + 5] += 0.05  # a spike so that coefficients are zeroed
    fast = wavelet_correct(x, iqr=iqr, wavelet=wavelet, level=level)
    slow = wavelet_correct_reference(x, iqr=iqr, wavelet=wavelet, level=level)
    assert np.abs(fast - x).max() > 1e-3  # it did correct something
    assert_allclose(fast, slow, rtol=0, atol=1e-12 * np.abs(slow).max())


def test_wavelet_equals_block_reference_on_real_od(clean_od):
    x = clean_od.get_data()
    assert_allclose(wavelet_correct(x), wavelet_correct_reference(x), rtol=0, atol=1e-14)


def test_transform_equals_pywt_swt_and_iswt():
    x = np.random.default_rng(0).normal(size=(4, 512))
    approx, details = _forward(x, "db2", 5)
    swt = pywt.swt(x, "db2", level=5, trim_approx=True, axis=-1)  # [cA5, cD5, ..., cD1]
    assert_allclose(to_time_order(approx), swt[0], rtol=0, atol=1e-13)
    for j, detail in enumerate(details, start=1):
        assert_allclose(to_time_order(detail), swt[-j], rtol=0, atol=1e-13)
    assert_allclose(_inverse(approx, details, "db2"), pywt.iswt(swt, "db2", axis=-1), atol=1e-13)
    assert_allclose(_inverse(approx, details, "db2"), x, atol=1e-12)


# --- injected artifacts on a real recording -----------------------------------------


def test_wavelet_removes_injected_spikes(clean_od):
    x = clean_od.get_data()
    spikes = _spikes(x, clean_od.info["sfreq"], np.random.default_rng(7))
    corrected = wavelet_motion_correction(_with(clean_od, x + spikes)).get_data()
    ratio = _rms(spikes) / _rms(corrected - x)
    assert ratio > 2.5  # measured 3.1: the corrected signal is 3x closer to the clean one
    # against the correction of the clean signal (the method's own floor): measured 3.8
    assert _rms(spikes) / _rms(corrected - wavelet_correct(x)) > 3.0


def test_tddr_removes_injected_baseline_shifts(clean_od):
    x = clean_od.get_data()
    shifts = _shifts(x, np.random.default_rng(7))
    corrected = tddr(_with(clean_od, x + shifts)).get_data()

    def centred(a):
        return a - a.mean(axis=1, keepdims=True)

    ratio = _rms(centred(shifts)) / _rms(centred(corrected - x))
    assert ratio > 2.5  # measured 3.1; against TDDR of the clean signal: measured 14
    floor = tddr(clean_od).get_data()
    assert _rms(centred(shifts)) / _rms(centred(corrected - floor)) > 8


def test_clean_signal_nearly_unchanged():
    raw = _synthetic_physiology()
    x = raw.get_data()
    wav = wavelet_motion_correction(raw)
    rep = tddr(raw)
    assert _rms(wav.get_data() - x) / _rms(x) < 0.03  # measured 1.8 %
    # TDDR's Tukey reweighting of the derivative also reshapes clean slow physiology
    assert _rms(rep.get_data() - x) / _rms(x) < 0.35  # measured 27 %
    # in the analysis band (0.04-0.15 Hz, away from the FIR's edges)
    core = slice(1000, -1000)
    band_x = bandpass(raw).get_data()[:, core]
    band_wav = bandpass(wav).get_data()[:, core]
    band_rep = bandpass(rep).get_data()[:, core]
    assert _rms(band_wav - band_x) / _rms(band_x) < 0.01  # measured < 0.1 %
    assert _rms(band_rep - band_x) / _rms(band_x) < 0.20  # measured 17 %: Mayer wave damped


def test_wavelet_change_on_real_clean_segment_is_bounded(clean_od):
    # Homer's IQR rule also trims heavy-tailed physiology: measured 26 % RMS change
    x = clean_od.get_data()
    change = _rms(wavelet_correct(x) - x) / _rms(x - x.mean(axis=1, keepdims=True))
    assert 0.05 < change < 0.35


# --- properties of the kernel ---------------------------------------------------------


signals = st.tuples(st.integers(1, 3), st.integers(40, 1500), st.integers(0, 2**32 - 1)).map(
    lambda a: np.cumsum(np.random.default_rng(a[2]).standard_t(3, size=(a[0], a[1])), axis=1)
)


@settings(max_examples=40, deadline=None)
@given(x=signals, scale=st.floats(1e-3, 1e3) | st.floats(-1e3, -1e-3), offset=st.floats(-5, 5))
def test_wavelet_properties(x, scale, offset):
    y = wavelet_correct(x)
    assert y.shape == x.shape and np.all(np.isfinite(y))
    tol = 1e-9 * np.abs(y).max()
    assert_allclose(wavelet_correct(scale * x), scale * y, rtol=0, atol=abs(scale) * tol)
    assert_allclose(wavelet_correct(x + offset), y + offset, rtol=0, atol=tol + 1e-12 * abs(offset))


@settings(max_examples=20, deadline=None)
@given(n_log2=st.integers(6, 11), seed=st.integers(0, 2**32 - 1), c=st.floats(-10, 10))
def test_wavelet_constant_and_mean(n_log2, seed, c):
    x = np.random.default_rng(seed).standard_t(3, size=(2, 2**n_log2))
    # with no padding the mean lives in the approximation and is kept exactly
    assert_allclose(wavelet_correct(x).mean(axis=1), x.mean(axis=1), atol=1e-12)
    flat = np.full((1, 2**n_log2 - 7), c)
    assert_allclose(wavelet_correct(flat), flat, rtol=0, atol=1e-12)
    assert_allclose(wavelet_correct(np.zeros((1, 100))), 0.0, atol=0)
    # an iqr so wide that nothing is an outlier reconstructs the input
    assert_allclose(wavelet_correct(x, iqr=1e9), x, rtol=0, atol=1e-10)


# --- the Raw wrappers -----------------------------------------------------------------


def test_wrappers_copy_and_match_mne(clean_od):
    before = clean_od.get_data().copy()
    wav = wavelet_motion_correction(clean_od)
    rep = tddr(clean_od)
    assert_allclose(clean_od.get_data(), before, rtol=0, atol=0)  # input untouched
    assert wav.ch_names == clean_od.ch_names
    mne_tddr = mne.preprocessing.nirs.temporal_derivative_distribution_repair(clean_od)
    assert_allclose(rep.get_data(), mne_tddr.get_data(), rtol=0, atol=0)


def test_user_errors(real_fnirs, clean_od):
    intensity = mne.io.read_raw_snirf(real_fnirs / NEURO, verbose="error").load_data()
    for correct in (wavelet_motion_correction, tddr):
        with pytest.raises(UserError, match="should be run on optical density"):
            correct(intensity)
    bad = clean_od.copy()
    bad._data[2, 10] = np.inf
    for correct in (wavelet_motion_correction, tddr):
        with pytest.raises(UserError, match="NaN or infinite"):
            correct(bad)
    with pytest.raises(UserError, match="too short"):
        wavelet_motion_correction(clean_od.copy().crop(0, 1.0))
    with pytest.raises(UserError, match="unknown wavelet"):
        wavelet_correct(np.zeros((1, 200)), wavelet="nope")
    with pytest.raises(UserError, match="iqr must be positive"):
        wavelet_correct(np.zeros((1, 200)), iqr=0)


# --- the wavelet step checked (issue 13, point 6) -------------------------------------


def test_iqr_rule_zeroes_the_gaussian_tail_share():
    """On white Gaussian noise (no padding) each fine level loses P(|z| > 0.6745 + 2k·0.6745).

    The fences Q1 - k·IQR, Q3 + k·IQR of a normal are ±(0.6745 + 1.349 k) σ, so
    k = 1.5 zeroes 0.70 % of the coefficients and k = 3 0.00023 % (scipy.stats.norm).
    """
    from scipy.stats import norm

    from nirsflow.motion._wavelet import _threshold

    x = np.random.default_rng(11).normal(size=(8, 2**14))
    _, details = _forward(x, "db2", 14 - 4)
    for k in (1.5, 3.0):
        expected = 2 * norm.sf(norm.ppf(0.75) * (1 + 2 * k))
        for j in (1, 2, 3):  # coefficients of one phase are independent at these levels
            d = details[j - 1]
            share = float(np.mean(_threshold(d, d.shape[-1], k) == 0))
            sd = np.sqrt(expected * (1 - expected) / d.size) * np.sqrt(2**j)  # phases overlap
            assert abs(share - expected) < 5 * sd + 2e-5, (k, j, share, expected)


def test_wavelet_on_real_recordings_change_and_artifact_reduction(clean_od):
    """The Homer3 default (k = 1.5) against k = 5 on the real clean segment.

    Measured (docs/signal-processing.md, "The wavelet step, checked"): k = 1.5
    changes the clean segment by 26 % RMS and its 0.04-0.15 Hz band by 32 %,
    and reduces injected spikes 3.1x; k = 5 changes it by 11 % (3 % in band)
    and reduces the spikes 2.7x.
    """
    x = clean_od.get_data()
    xc = x - x.mean(axis=1, keepdims=True)
    spikes = _spikes(x, clean_od.info["sfreq"], np.random.default_rng(7))
    out = {}
    for k in (1.5, 5.0):
        clean = wavelet_correct(x, iqr=k)
        spiky = wavelet_correct(x + spikes, iqr=k)
        out[k] = (_rms(clean - x) / _rms(xc), _rms(spikes) / _rms(spiky - x))
    assert 0.20 < out[1.5][0] < 0.32 and 0.08 < out[5.0][0] < 0.15
    assert out[1.5][1] > 2.8 and out[5.0][1] > 2.4
    assert out[1.5][0] > 2 * out[5.0][0]  # the wider band keeps more of the clean signal
