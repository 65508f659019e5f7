"""Metrics on synthetic signals with known answers."""

import numpy as np
import pytest
from scipy.optimize import brentq

from flexlink import metrics

ZETA, WN = 0.3, 2 * np.pi * 2.0
WD = WN * np.sqrt(1 - ZETA**2)


def second_order(tau):
    """Unit step response of w_n^2 / (s^2 + 2 zeta w_n s + w_n^2), tau >= 0."""
    phi = np.arccos(ZETA)
    return 1 - np.exp(-ZETA * WN * tau) / np.sqrt(1 - ZETA**2) * np.sin(WD * tau + phi)


def last_band_crossing(band):
    """Exact settling time: the last tau with |y - 1| = band (the envelope bounds it)."""
    envelope_end = -np.log(band * np.sqrt(1 - ZETA**2)) / (ZETA * WN)
    tau = np.linspace(0, envelope_end + 1, 200001)
    outside = np.flatnonzero(np.abs(second_order(tau) - 1) > band)[-1]
    sign = np.sign(second_order(tau[outside]) - 1)
    return brentq(lambda s: second_order(s) - 1 - sign * band, tau[outside], tau[outside + 1])


@pytest.mark.parametrize("amplitude", [0.5, -2.0])
def test_step_response_of_a_second_order_system(amplitude):
    t0, dt = 0.3, 1e-4
    t = np.arange(0, 5, dt)
    y = np.where(t >= t0, amplitude * second_order(np.clip(t - t0, 0, None)), 0.0)
    m = metrics.step_response(t, y, amplitude, t0)
    assert m["overshoot_pct"] == pytest.approx(100 * np.exp(-np.pi * ZETA / np.sqrt(1 - ZETA**2)), rel=1e-4)
    t10, t90 = (brentq(lambda s: second_order(s) - level, 0, np.pi / WD) for level in (0.1, 0.9))
    assert m["rise_time"] == pytest.approx(t90 - t10, abs=1e-6)
    assert m["settling_time"] == pytest.approx(last_band_crossing(0.02), abs=1e-6)


def test_settling_is_none_when_the_run_ends_outside_the_band():
    t = np.arange(0, 0.6, 1e-3)  # it settles at 0.89 s
    m = metrics.step_response(t, second_order(t), 1.0)
    assert isinstance(m["settling_time"], metrics.Undefined) and m["rise_time"] > 0
    assert "outside the 2 % band" in m["settling_time"].reason


def test_rms_and_peak_of_a_sine():
    t = np.arange(0, 2, 1e-4)  # whole periods of 5 Hz
    y = 0.7 * np.sin(2 * np.pi * 5 * t + 0.3)
    assert metrics.rms(y) == pytest.approx(0.7 / np.sqrt(2), rel=1e-6)
    assert metrics.peak(y) == pytest.approx(0.7, rel=1e-5)  # sampled: (w dt)^2 / 2 low at worst


def test_amplitude_spectrum_shows_a_sine_on_a_bin_at_its_amplitude():
    t = np.arange(0, 4, 1e-3)
    f, a = metrics.amplitude_spectrum(t, 3.0 + 0.7 * np.sin(2 * np.pi * 12.5 * t))
    k = np.argmax(a)
    assert f[k] == pytest.approx(12.5) and a[k] == pytest.approx(0.7, rel=1e-3)


def test_spectral_peaks_between_bins_ascending_and_above_the_floor():
    t = np.arange(0, 4, 1e-3)  # bins of 0.25 Hz
    y = np.sin(2 * np.pi * 31.7 * t) * 0.2 + np.sin(2 * np.pi * 5.13 * t) + 0.01 * np.sin(2 * np.pi * 80 * t)
    peaks = metrics.spectral_peaks(*metrics.amplitude_spectrum(t, y))
    assert peaks == pytest.approx([5.13, 31.7], abs=0.02)  # 80 Hz is 1 % of the largest: below the floor


def test_comparison_with_the_paper():
    rows = metrics.comparison({"a": 1.1, "b": [2.0, 3.3], "c": None},
                              {"a": 1.0, "b": [2.0, 3.0], "d": "Table 3"})
    table = {r[0]: r[1:] for r in rows}
    assert table["a"] == ("1.1", "1", "+10")
    assert table["b"] == ("[2, 3.3]", "[2, 3]", "[+0, +10]")
    assert table["c"] == ("-", "-", "")
    assert table["d"] == ("-", "Table 3", "")
