"""Tremor: spectrum peaks in 6-12 Hz with the configured RMS; postures differ as configured."""

import numpy as np
import pytest
from scipy import signal

from sherlearn.errors import ConfigError
from sherlearn.teleop.operators import PROFILES, make_operator
from sherlearn.teleop.tremor import Tremor, TremorConfig


@pytest.mark.parametrize("rms", [50e-6, 182e-6])
@pytest.mark.parametrize("fs", [100.0, 500.0])
def test_spectrum_peaks_in_band_with_configured_rms(rms, fs) -> None:
    tr = Tremor(TremorConfig(rms_m=rms), 1.0 / fs, np.random.default_rng(4))
    x = tr.sample(int(120 * fs))
    measured = np.sqrt(np.mean(np.sum(x**2, axis=1)))
    assert measured == pytest.approx(rms, rel=0.05)
    f, p = signal.welch(x, fs=fs, axis=0, nperseg=int(4 * fs))
    psd = p.sum(axis=1)
    assert 6.0 <= f[np.argmax(psd)] <= 12.0
    band = (f >= 6.0) & (f <= 12.0)
    assert psd[band].sum() / psd.sum() > 0.7
    outside = (f < 3.0) | (f > 20.0)
    assert psd[outside].sum() / psd.sum() < 0.05


def test_tremor_is_seeded_and_validated() -> None:
    a = Tremor(TremorConfig(), 0.01, np.random.default_rng(1)).sample(50)
    b = Tremor(TremorConfig(), 0.01, np.random.default_rng(1)).sample(50)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ConfigError, match="sample rate"):
        Tremor(TremorConfig(band_hz=(6.0, 12.0)), 0.05, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="band_hz"):
        TremorConfig(band_hz=(12.0, 6.0))


def test_postures_and_operator_tremor() -> None:
    assert PROFILES["sitting"].tremor_rms_m < PROFILES["standing"].tremor_rms_m
    assert 50e-6 <= PROFILES["sitting"].tremor_rms_m <= 200e-6
    assert 50e-6 <= PROFILES["standing"].tremor_rms_m <= 200e-6
    op = make_operator("bmac", "standing", seed=3, tremor_rms_m=120e-6)
    x = op.tremor["right"].sample(6000)
    assert np.sqrt(np.mean(np.sum(x**2, axis=1))) == pytest.approx(120e-6, rel=0.08)
