"""Metrics on synthetic signals with known answers."""

import numpy as np
import pytest
from scipy.optimize import brentq

from flexlink import metrics, report_text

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
    rows = report_text.paper_table(metrics.paper_rows({"a": 1.1, "b": [2.0, 3.3], "c": None},
                                                      {"a": 1.0, "b": [2.0, 3.0], "d": "Table 3"}))
    table = {r[0]: r[1:] for r in rows}
    assert table["a"] == ("1.1", "1", "+10")
    assert table["b"] == ("[2, 3.3]", "[2, 3]", "[+0, +10]")
    assert table["c"] == ("-", "-", "")
    assert table["d"] == ("-", "Table 3", "")


# ---- undefined metrics, strict JSON -------------------------------------------------------
def test_overshoot_of_a_step_that_never_rose_is_undefined_with_a_reason():
    t = np.arange(0, 0.05, 1e-3)  # by 0.05 s the response has covered w_n^2 t^2 / 2 ~ 20 % of the step
    m = metrics.step_response(t, second_order(t), 1.0)
    assert isinstance(m["overshoot_pct"], metrics.Undefined) and "has not reached the target" in m["overshoot_pct"].reason
    assert isinstance(m["rise_time"], metrics.Undefined)
    settled = metrics.step_response(np.arange(0, 5, 1e-3), second_order(np.arange(0, 5, 1e-3)), 1.0)
    assert settled["overshoot_pct"] > 0


def test_jsonable_writes_null_with_the_reason_and_no_nan():
    import json

    values = {"a": 1.0, "b": metrics.Undefined("why"), "c": float("inf"), "d": [1.0, float("nan")]}
    defined, undefined = metrics.jsonable(values)
    assert defined == {"a": 1.0, "b": None, "c": None, "d": None}
    assert undefined["b"] == "why" and "not finite" in undefined["c"] and set(undefined) == {"b", "c", "d"}
    json.dumps(defined, allow_nan=False)


# ---- windows, reductions, spectra ----------------------------------------------------------
def test_window_statistics_of_a_sine():
    t = np.arange(0, 4, 1e-4)
    y = np.where(t >= 2, 0.5, 1.0) * np.sin(2 * np.pi * 5 * t)  # amplitude 1, then 0.5 from 2 s
    assert metrics.window_stat(t, y, "rms", 2.0, 4.0) == pytest.approx(0.5 / np.sqrt(2), rel=1e-3)
    assert metrics.window_stat(t, y, "peak", 0.0, 2.0) == pytest.approx(1.0, rel=1e-5)
    assert metrics.window_stat(t, y, "mean_abs", 2.0, 4.0) == pytest.approx(0.5 * 2 / np.pi, rel=1e-3)
    assert metrics.window_stat(t, y, "mean", 0.0, 2.0) == pytest.approx(0.0, abs=1e-3)
    assert metrics.window_stat(t, y, "peak_to_peak", 2.0, 4.0) == pytest.approx(1.0, rel=1e-5)
    # attenuation between the windows: 100 (1 - 0.5 / 1) = 50 %
    late, early = (metrics.window_stat(t, y, "peak", *w) for w in ((2.0, 4.0), (0.0, 1.99)))
    assert metrics.reduction_pct(late, early) == pytest.approx(50.0, rel=1e-4)
    empty = metrics.window_stat(t, y, "rms", 5.0, 6.0)
    assert isinstance(empty, metrics.Undefined) and "no samples" in empty.reason
    assert isinstance(metrics.reduction_pct(1.0, 0.0), metrics.Undefined)
    assert metrics.reduction_pct(empty, 1.0) is empty


def test_welch_psd_integrates_to_the_variance_and_peaks_at_the_sine():
    rng = np.random.default_rng(0)
    t = np.arange(0, 8, 1e-3)
    y = 0.7 * np.sin(2 * np.pi * 12.0 * t) + 0.05 * rng.standard_normal(len(t))
    f, p = metrics.welch_psd(t, y)
    assert np.trapezoid(p, f) == pytest.approx(np.var(y), rel=0.02)  # Parseval, Hann-windowed segments
    assert f[np.argmax(p)] == pytest.approx(12.0, abs=f[1] - f[0])


def test_peaks_are_matched_to_the_nearest_target_not_by_position():
    t = np.arange(0, 8, 1e-3)
    # modes at 3.3, 20.9 and 58.7 Hz with nothing near the second, and a strong extra line at 113 Hz
    y = np.sin(2 * np.pi * 3.31 * t) + 0.03 * np.sin(2 * np.pi * 56.0 * t) + 0.5 * np.sin(2 * np.pi * 113.0 * t)
    f, a = metrics.amplitude_spectrum(t, y)
    first, second, third = metrics.nearest_peaks(f, a, [3.34, 20.9, 58.7])
    assert first[0] == pytest.approx(3.31, abs=0.02) and first[1] == pytest.approx(1.0, rel=0.2)
    assert isinstance(second, metrics.Undefined) and "between" in second.reason
    assert third[0] == pytest.approx(56.0, abs=0.02) and third[1] == pytest.approx(0.03, rel=0.2)
    # position by position the third peak would be 113 Hz
    assert metrics.spectral_peaks(f, a)[-1] == pytest.approx(113.0, abs=0.05)
    assert metrics.error_pct([3.31, 56.0, 113.0], [3.3, 48.0])[1] == pytest.approx(100 * (56 / 48 - 1))


def test_amplitude_error_of_an_estimate_against_its_reference():
    """The LSM paper's maximum amplitude error, 100 max |y - y_ref| / max |y_ref|: an estimate at
    100 Hz of a 1 Hz sine recorded at 1 kHz. Scaled by 1.1: 10 %. Late by tau = 20 ms:
    |sin(w (t - tau)) - sin(w t)| = 2 |cos(w (t - tau / 2)) sin(w tau / 2)|, largest
    2 sin(w tau / 2) on the 100 Hz grid (at t = tau / 2 + k / 2 s): 12.56 %."""
    w, tau = 2 * np.pi, 0.02
    t_ref = np.arange(0, 4, 1e-3)
    ref = np.sin(w * t_ref)
    t = np.arange(0, 4, 1e-2)
    assert metrics.amplitude_error_pct(t, 1.1 * np.sin(w * t), t_ref, ref) == pytest.approx(10.0, rel=1e-9)
    late = metrics.amplitude_error_pct(t, np.sin(w * (t - tau)), t_ref, ref)
    assert late == pytest.approx(100 * 2 * np.sin(w * tau / 2), rel=1e-9)
    # the window: an estimate that is exact from 2 s on
    wrong_early = np.where(t < 2, 0.0, np.sin(w * t))
    assert metrics.amplitude_error_pct(t, wrong_early, t_ref, ref, 2.0) == pytest.approx(0.0, abs=1e-12)
    assert metrics.amplitude_error_pct(t, wrong_early, t_ref, ref) == pytest.approx(100.0, rel=1e-9)
    # instants the reference does not have (300 Hz against 1 kHz) are refused, not interpolated
    t3 = np.arange(0, 4, 1 / 300)
    off_grid = metrics.amplitude_error_pct(t3, np.sin(w * t3), t_ref, ref)
    assert isinstance(off_grid, metrics.Undefined) and "not sampled at" in off_grid.reason
    zero = metrics.amplitude_error_pct(t, np.sin(w * t), t_ref, 0 * ref)
    assert isinstance(zero, metrics.Undefined) and "is 0" in zero.reason
