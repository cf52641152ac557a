"""Tests of stagelab.signals with known answers."""

import math

import numpy as np
import pytest

from stagelab.errors import StageConfigError
from stagelab.signals import cumulative_amplitude_spectrum, highpass, psd, resample_uniform, rms, settling_time, spatial_psd


def test_rms_of_sinusoid_is_amplitude_over_sqrt2():
    t = np.arange(10_000) / 1000.0
    x = 3.0 * np.sin(2 * np.pi * 5.0 * t)
    assert rms(x) == pytest.approx(3.0 / math.sqrt(2), rel=1e-9)
    assert rms(x + 1.0, remove_mean=True) == pytest.approx(3.0 / math.sqrt(2), rel=1e-9)


def test_psd_peak_and_parseval_for_sinusoid():
    fs = 1000.0
    t = np.arange(2**15) / fs
    x = 2.0 * np.sin(2 * np.pi * 62.5 * t)  # on a bin for nperseg=4096
    s = psd(x, fs)
    assert s.peak() == pytest.approx(62.5, abs=fs / 4096)
    assert s.rms == pytest.approx(rms(x), rel=0.02)


def test_parseval_white_noise():
    x = np.random.default_rng(1).standard_normal(200_000) * 0.5
    s = psd(x, 1e4)
    assert s.rms == pytest.approx(rms(x, remove_mean=True), rel=0.01)
    assert np.all(np.diff(s.cas) >= 0)


def test_cas_of_flat_psd():
    f = np.linspace(0, 100, 101)
    cas = cumulative_amplitude_spectrum(f, np.full(101, 2.0))
    assert cas[-1] == pytest.approx(math.sqrt(2.0 * 101 * 1.0))


def test_settling_time_band():
    t = np.linspace(0, 1, 1001)
    x = np.exp(-t / 0.1)
    ts = settling_time(t, x, 0.01, reference=0.0)
    assert ts == pytest.approx(0.1 * math.log(100), abs=2e-3)
    assert settling_time(t, np.zeros_like(t), 0.1) == 0.0
    assert settling_time(t, t, 0.01, reference=0.0) == math.inf


def test_settling_time_envelope_of_a_damped_oscillation_on_a_drift():
    """Envelope definition: A exp(-sigma t) enters the band at ln(A/band)/sigma, whatever the slow drift."""
    amp, sigma, omega, band = 5e-6, 60.0, 2 * np.pi * 300, 0.1e-6
    t = np.arange(0.0, 0.2, 2e-6)
    theta = 2e-6 + 1e-6 * t + amp * np.exp(-sigma * t) * np.cos(omega * t)
    assert settling_time(t, theta, band, method="envelope") == pytest.approx(math.log(amp / band) / sigma, abs=0.2 / 300)
    assert settling_time(t, 2e-6 + 0.05e-6 * np.cos(omega * t), band, method="envelope") == 0.0  # never leaves the band
    assert math.isnan(settling_time(t, theta, band, method="envelope", t_end=0.03))  # not settled in the window


def test_settling_time_names_a_wrong_definition():
    with pytest.raises(StageConfigError, match="method: expected one of 'band', 'envelope', received 'peak'"):
        settling_time([0.0, 1.0], [0.0, 1.0], 0.1, method="peak")


def test_spatial_psd_period_independent_of_velocity():
    pitch = 0.01
    for v in (0.01, 0.1):
        t = np.arange(0, 0.3 / v, 1e-3)
        pos = v * t
        x = np.sin(2 * np.pi * pos / pitch)
        s = spatial_psd(pos, x, nperseg=4096)
        assert s.domain == "spatial"
        assert s.peak() == pytest.approx(1 / pitch, rel=0.03)


def test_resample_uniform_drops_standstill_and_rejects_non_monotonic():
    p = np.array([0.0, 0.0, 1.0, 2.0, 3.0])
    grid, val = resample_uniform(p, 2 * p, dx=0.5)
    assert np.allclose(val, 2 * grid)
    with pytest.raises(StageConfigError):
        resample_uniform([0.0, 1.0, 0.5], [0, 1, 2])


def test_highpass_removes_trend_keeps_fast_part():
    fs = 1000.0
    t = np.arange(20_000) / fs
    fast = np.sin(2 * np.pi * 10 * t)
    y = highpass(20.0 * np.sin(2 * np.pi * 0.02 * t) + fast, fs, 0.5)
    core = slice(2000, -2000)
    assert np.max(np.abs(y[core] - fast[core])) < 0.05
    with pytest.raises(StageConfigError):
        highpass(t, fs, 600.0)
