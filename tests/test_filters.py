"""FIR band-pass (nirsflow.filters): frequency response on injected sinusoids."""

from __future__ import annotations

import logging

import mne
import numpy as np
import pytest
from numpy.testing import assert_allclose

from nirsflow.errors import UserError
from nirsflow.filters import bandpass

SFREQ = 10.0
DURATION_S = 900.0
# frequencies (Hz) injected one per channel: drift, pass band, Mayer edge, respiration, cardiac
FREQS = np.array([0.005, 0.08, 0.12, 0.25, 1.0])


def _sinusoids_od():
    t = np.arange(int(DURATION_S * SFREQ)) / SFREQ
    names = [f"S{i + 1}_D1 {w}" for i in range(len(FREQS)) for w in (760, 850)]
    info = mne.create_info(names, SFREQ, ch_types="fnirs_od")
    data = np.repeat(np.sin(2 * np.pi * FREQS[:, None] * t), 2, axis=0)
    return mne.io.RawArray(data, info, verbose="error"), t


def _amplitude_phase(y, t, f):
    """Least-squares amplitude and phase (rad) of a sinusoid of frequency f in y."""
    design = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    (a, b), *_ = np.linalg.lstsq(design, y, rcond=None)
    return np.hypot(a, b), np.arctan2(b, a)


@pytest.fixture(scope="module")
def filtered():
    raw, t = _sinusoids_od()
    before = raw.get_data().copy()
    out = bandpass(raw)
    assert_allclose(raw.get_data(), before, rtol=0, atol=0)  # input untouched
    return out, t


def test_bandpass_response(filtered):
    out, t = filtered
    core = (t > 150) & (t < DURATION_S - 150)  # away from the 165 s filter's edges
    y = out.get_data()[0::2]
    gains, phases = zip(*(_amplitude_phase(y[i, core], t[core], f) for i, f in enumerate(FREQS)))
    gains = dict(zip(FREQS, gains))
    assert abs(gains[0.08] - 1) < 0.02  # pass band kept within 2 %
    assert abs(gains[0.12] - 1) < 0.02
    assert abs(phases[1]) < np.deg2rad(1)  # zero phase
    assert gains[0.005] < 0.01  # drift: stop band below 0.02 Hz (-40 dB)
    assert gains[0.25] < 0.01  # respiration: stop band above 0.20 Hz
    assert gains[1.0] < 0.01  # cardiac


def test_bandpass_edges_of_the_band(filtered):
    # -6 dB points of the firwin design at l_freq - l_trans/2 and h_freq + h_trans/2
    raw, t = _sinusoids_od()
    core = (t > 150) & (t < DURATION_S - 150)
    raw._data[:2] = np.sin(2 * np.pi * 0.03 * t)
    raw._data[2:4] = np.sin(2 * np.pi * 0.175 * t)
    y = bandpass(raw).get_data()
    assert abs(_amplitude_phase(y[0, core], t[core], 0.03)[0] - 0.5) < 0.05
    assert abs(_amplitude_phase(y[2, core], t[core], 0.175)[0] - 0.5) < 0.05


def test_bandpass_user_errors():
    raw, _ = _sinusoids_od()
    with pytest.raises(UserError, match="Nyquist"):
        bandpass(raw, h_freq=4.99)
    with pytest.raises(UserError, match="below its transition band"):
        bandpass(raw, l_freq=0.01)
    eeg = mne.io.RawArray(np.zeros((1, 100)), mne.create_info(1, SFREQ, "eeg"), verbose="error")
    with pytest.raises(UserError, match="should be run on"):
        bandpass(eeg)
    raw._data[0, 5] = np.nan
    with pytest.raises(UserError, match="NaN"):
        bandpass(raw)


def test_bandpass_short_recording_warns(caplog):
    raw, _ = _sinusoids_od()
    short = raw.copy().crop(0, 60)
    with caplog.at_level(logging.WARNING, logger="nirsflow.filters"):
        bandpass(short)
    assert "shorter than the FIR filter" in caplog.text


def test_bandpass_array_is_the_same_filter(filtered):
    """The array form (used on GLM regressors) applies exactly the Raw form's FIR."""
    from nirsflow.filters import bandpass_array

    out, _ = filtered
    raw, _ = _sinusoids_od()
    got = bandpass_array(raw.get_data().T, SFREQ, l_freq=0.04, h_freq=0.15)
    assert_allclose(got.T, out.get_data(), rtol=0, atol=1e-12)
