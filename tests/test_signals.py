import math
import tomllib

import numpy as np
import pytest
from pydantic import ValidationError

from flexlink.signals import Chirp, PointToPoint, SumOfSines, parse_signal


def test_scenario_table_parses_to_the_tagged_model():
    """A TOML inline table picks its model by ``kind`` (the tube paper's 1 Hz - 1 kHz, 30 s sweep)."""
    data = tomllib.loads('s = {kind = "chirp", f0_hz = 1, f1_hz = 1000, duration = 30}')["s"]
    sig = parse_signal(data)
    assert isinstance(sig, Chirp)
    assert (sig.f0_hz, sig.f1_hz, sig.duration, sig.method) == (1.0, 1000.0, 30.0, "linear")


def test_step_and_constant():
    step = parse_signal({"kind": "step", "amplitude": 2.5, "t0": 1.0})
    assert step(0.999) == 0.0 and step(1.0) == 2.5 and step(7.0) == 2.5
    assert np.array_equal(parse_signal({"kind": "constant", "value": -3})(np.array([0.0, 5.0])), [-3.0, -3.0])


def test_ramp_rises_at_slope_then_holds():
    ramp = parse_signal({"kind": "ramp", "final_value": 4.0, "duration": 2.0, "t0": 1.0})
    assert ramp.slope == 2.0
    assert np.allclose(ramp(np.array([0.0, 1.0, 1.5, 3.0, 10.0])), [0.0, 0.0, 1.0, 4.0, 4.0])


def test_sine_quarter_period_and_array_input():
    sine = parse_signal({"kind": "sine", "amplitude": 2.0, "frequency_hz": 5.0, "phase": 0.0, "offset": 1.0})
    # sin(2 pi f t) = 1 at t = 1/(4 f)
    assert sine(1.0 / 20.0) == pytest.approx(3.0, abs=1e-12)
    t = np.linspace(0.0, 1.0, 11)
    assert np.allclose(sine(t), 1.0 + 2.0 * np.sin(2 * np.pi * 5.0 * t))


def test_sum_of_sines_is_the_superposition():
    sig = SumOfSines(kind="sum_of_sines", amplitudes=[1.0, 0.5], frequencies_hz=[2.0, 7.0], phases=[0.0, 1.0])
    t = np.linspace(0.0, 2.0, 101)
    expected = np.sin(2 * np.pi * 2.0 * t) + 0.5 * np.sin(2 * np.pi * 7.0 * t + 1.0)
    assert np.allclose(sig(t), expected, atol=1e-12)


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_phase_matches_the_analytic_sweep(method):
    """theta(t) = 2 pi (f0 t + (f1 - f0) t^2 / 2T) (linear) or
    2 pi f0 T / ln(f1/f0) ((f1/f0)^(t/T) - 1) (logarithmic); y = A sin(theta), 0 outside."""
    f0, f1, T, A, t0 = 2.0, 50.0, 3.0, 0.7, 0.5
    sig = Chirp(kind="chirp", f0_hz=f0, f1_hz=f1, duration=T, amplitude=A, method=method, t0=t0)
    tau = np.linspace(0.0, T, 2001)
    if method == "linear":
        theta = 2 * np.pi * (f0 * tau + (f1 - f0) * tau**2 / (2 * T))
    else:
        theta = 2 * np.pi * f0 * T / math.log(f1 / f0) * ((f1 / f0) ** (tau / T) - 1.0)
    assert np.allclose(sig(tau + t0), A * np.sin(theta), atol=1e-9)
    assert sig(t0 - 0.01) == 0.0 and sig(t0 + T + 0.01) == 0.0


def test_point_to_point_is_rest_to_rest():
    """y = y0 + (y1 - y0)(10 s^3 - 15 s^4 + 6 s^5): y'(s) = 30 s^2 (1 - s)^2 peaks at 1.875 (y1 - y0)/T
    at mid-move, where y is the midpoint; y'' = 60 s (1 - s)(1 - 2 s) vanishes at both ends."""
    y0, y1, T, t0 = -1.0, 3.0, 2.0, 0.5
    sig = PointToPoint(kind="point_to_point", start=y0, end=y1, duration=T, t0=t0)
    assert sig(0.0) == y0 and sig(t0) == y0 and sig(t0 + T) == y1 and sig(10.0) == y1
    assert sig(t0 + T / 2) == pytest.approx((y0 + y1) / 2, abs=1e-12)
    h = 1e-4
    velocity = lambda t: (sig(t + h) - sig(t - h)) / (2 * h)
    accel = lambda t: (sig(t + h) - 2 * sig(t) + sig(t - h)) / h**2
    assert velocity(t0 + T / 2) == pytest.approx(1.875 * (y1 - y0) / T, rel=1e-6)
    # Near the ends velocity ~ 30 (y1-y0)/T s^2 and acceleration ~ 60 (y1-y0)/T^2 s with s = h/T.
    for end in (t0, t0 + T):
        assert abs(velocity(end)) < 30 * (y1 - y0) / T * (h / T) ** 2
        assert abs(accel(end)) < 60 * (y1 - y0) / T**2 * (h / T)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"kind": "ramp", "duration": 0.0}, "greater than 0"),
        ({"kind": "point_to_point", "end": 1.0, "duration": -1.0}, "greater than 0"),
        ({"kind": "chirp", "f0_hz": -1.0, "f1_hz": 10.0, "duration": 1.0}, "greater than or equal to 0"),
        ({"kind": "sine", "frequency_hz": -5.0}, "greater than or equal to 0"),
        ({"kind": "chirp", "f0_hz": 0.0, "f1_hz": 10.0, "duration": 1.0, "method": "logarithmic"}, "f0_hz > 0"),
        ({"kind": "sum_of_sines", "amplitudes": [1.0], "frequencies_hz": [1.0, 2.0]}, "same length"),
        ({"kind": "square"}, "kind"),
    ],
)
def test_invalid_signals_are_rejected_with_a_clear_message(data, message):
    with pytest.raises(ValidationError, match=message):
        parse_signal(data)


@pytest.mark.parametrize("data", [
    {"kind": "shaped_step", "shaper": "zvdd", "frequencies_hz": [3.3, 19.0, 48.0], "damping": [0.005, 0.0036, 0.003],
     "sample_rate": 1000.0, "amplitude": 0.785, "t0": 0.1},
    {"kind": "shaped_step", "shaper": "zv", "frequencies_hz": [3.3], "amplitude": -2.0},
    {"kind": "lowpass_step", "order": 3, "cutoff_hz": 1.65, "sample_rate": 1000.0, "amplitude": 0.785, "t0": 0.1},
])
def test_a_float_time_gives_the_array_path_value_bit_for_bit(data):
    """The per-sample float path of a shaped or filtered step (what a controller calls) and the
    array path agree exactly, on the sample grid, at the impulse times and between."""
    signal = parse_signal(data)
    grid = np.arange(0.0, 1.5, 1e-3)
    t = np.concatenate([grid, np.random.default_rng(1).uniform(-0.05, 1.5, 2000)])
    if data["kind"] == "shaped_step":
        t = np.concatenate([t, (signal.t0 + signal.impulses.times + np.array([[-1e-12], [0.0], [1e-12]])).ravel()])
    at = signal.scalar()
    assert np.array(signal(t)).tobytes() == np.array([at(float(x)) for x in t]).tobytes()
