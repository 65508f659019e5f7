import math

import numpy as np
import pytest
from pydantic import ValidationError

from flexlink.instruments.electrical import ElectricalChain

FS = 10_000.0


def run(chain, x):
    """Feed the samples of ``x`` (first axis = time) through a realised chain, one per call."""
    return np.array([chain(v) for v in x])


def amplitude_and_phase(y, t, f):
    """Least-squares fit y = a sin(2 pi f t) + b cos(2 pi f t); returns (|.|, phase)."""
    basis = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    (a, b), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return math.hypot(a, b), math.atan2(b, a)


def test_neutral_chain_is_the_identity():
    chain = ElectricalChain().realise(FS, np.random.default_rng(0))
    x = np.array([-2.0, 0.0, 1e-9, 3.5])
    assert np.array_equal(run(chain, x), x)
    assert isinstance(chain(1.0), float)


def test_dc_gain_and_offset_through_the_low_pass():
    """First-order low-pass: unit DC gain, so a constant settles at gain * x + offset."""
    chain = ElectricalChain(gain=30.0, offset=0.25, lowpass_hz=50.0).realise(FS, np.random.default_rng(0))
    y = run(chain, np.full(4000, 0.1))  # 4000 samples = 12.6 time constants 1/(2 pi 50)
    assert y[-1] == pytest.approx(30.0 * 0.1 + 0.25, rel=1e-9)


def test_high_pass_step_decays_with_time_constant_1_over_2pi_fc():
    """y(t) = exp(-t / tau), tau = 1 / (2 pi fc). The trapezoidal (bilinear) step lags the analogue
    one by half a sample, so |y - exp(-t/tau)| <= wc T / 2; the decay rate itself is exact to
    O((wc T)^2)."""
    fc = 2.0
    chain = ElectricalChain(highpass_hz=fc).realise(FS, np.random.default_rng(0))
    y = run(chain, np.ones(int(FS)))
    t = np.arange(y.size) / FS
    wc_t = 2 * np.pi * fc / FS
    assert np.max(np.abs(y - np.exp(-2 * np.pi * fc * t))) <= wc_t / 2
    rate = -math.log(y[-1] / y[100]) / (t[-1] - t[100])
    assert rate == pytest.approx(2 * np.pi * fc, rel=wc_t**2)


@pytest.mark.parametrize("kind, phase", [("highpass_hz", math.pi / 4), ("lowpass_hz", -math.pi / 4)])
def test_corner_gain_is_minus_3db(kind, phase):
    """A first-order section driven at its corner: |H| = 1/sqrt 2, phase +-45 deg."""
    fc = 20.0
    chain = ElectricalChain(**{kind: fc}).realise(FS, np.random.default_rng(0))
    t = np.arange(int(FS)) / FS
    y = run(chain, np.sin(2 * np.pi * fc * t))
    tail = t >= 0.5  # the transient exp(-wc t) is e^-63 by then; 10 whole periods remain
    mag, ph = amplitude_and_phase(y[tail], t[tail], fc)
    assert mag == pytest.approx(1 / math.sqrt(2), rel=0.01)
    assert ph == pytest.approx(phase, abs=0.01)


def test_vector_channels_have_independent_filter_states():
    chain = ElectricalChain(highpass_hz=5.0).realise(FS, np.random.default_rng(0))
    both = run(chain, np.column_stack([np.ones(200), np.zeros(200)]))
    single = ElectricalChain(highpass_hz=5.0).realise(FS, np.random.default_rng(0))
    assert np.array_equal(both[:, 0], run(single, np.ones(200)))
    assert np.all(both[:, 1] == 0.0)


def test_reset_restarts_the_filters():
    chain = ElectricalChain(lowpass_hz=10.0).realise(FS, np.random.default_rng(0))
    first = run(chain, np.ones(50))
    chain.reset()
    assert np.array_equal(run(chain, np.ones(50)), first)


def test_adc_is_mid_tread_with_lsb_range_over_2_to_the_bits():
    """Range (-1, 1), 8 bits: LSB = 2 / 2^8 = 2^-7; codes -128 .. 127 LSB, so the top level is
    1 - LSB and inputs round to the nearest multiple of the LSB."""
    lsb = 2.0**-7
    chain = ElectricalChain(adc_range=(-1.0, 1.0), adc_bits=8).realise(FS, np.random.default_rng(0))
    assert chain.lsb == lsb
    x = np.array([0.0, 0.4 * lsb, 0.6 * lsb, -0.6 * lsb, 3.3 * lsb, 5.0, -5.0])
    expected = np.array([0.0, 0.0, lsb, -lsb, 3 * lsb, 1.0 - lsb, -1.0])
    assert np.array_equal(run(chain, x), expected)


def test_saturation_clips():
    chain = ElectricalChain(gain=10.0, saturation=(-2.0, 3.0)).realise(FS, np.random.default_rng(0))
    assert np.array_equal(run(chain, np.array([-1.0, 0.1, 1.0])), [-2.0, 1.0, 3.0])


def test_noise_is_seeded_and_has_the_requested_std():
    """For N Gaussian samples the sample std has standard error sigma / sqrt(2N) and the mean
    sigma / sqrt N; both are checked at 5 standard errors."""
    sigma, n = 0.3, 20_000
    cfg = ElectricalChain(noise_std=sigma, offset=1.0)
    a = run(cfg.realise(FS, np.random.default_rng(7)), np.zeros(n))
    b = run(cfg.realise(FS, np.random.default_rng(7)), np.zeros(n))
    c = run(cfg.realise(FS, np.random.default_rng(8)), np.zeros(n))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert abs(a.std() - sigma) < 5 * sigma / math.sqrt(2 * n)
    assert abs(a.mean() - 1.0) < 5 * sigma / math.sqrt(n)


def test_stage_order_noise_then_saturation_then_adc():
    """Range (-1, 1), 4 bits: LSB = 1/8. Noise far beyond the saturation band (-0.3, 0.3) is
    clipped to +-0.3 and then quantised to the nearest level, round(0.3 / 0.125) = 2 LSB = 0.25;
    the reverse order would leave +-0.3, noise after the ADC would leave unquantised values."""
    cfg = ElectricalChain(noise_std=1e6, saturation=(-0.3, 0.3), adc_range=(-1.0, 1.0), adc_bits=4)
    y = run(cfg.realise(FS, np.random.default_rng(1)), np.zeros(500))
    assert set(np.unique(y)) == {-0.25, 0.25}


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"adc_bits": 12}, "together"),
        ({"adc_range": (1.0, -1.0), "adc_bits": 12}, "min < max"),
        ({"saturation": (2.0, 2.0)}, "min < max"),
        ({"noise_std": -1.0}, "greater than or equal to 0"),
        ({"highpass_hz": 0.0}, "greater than 0"),
    ],
)
def test_invalid_configs_are_rejected(kwargs, message):
    with pytest.raises(ValidationError, match=message):
        ElectricalChain(**kwargs)


def test_corner_above_nyquist_is_rejected():
    with pytest.raises(ValueError, match="Nyquist"):
        ElectricalChain(lowpass_hz=6000.0).realise(FS, np.random.default_rng(0))


def test_a_scalar_channel_gives_the_same_samples_as_a_vector_one():
    """The scalar path (float arithmetic, noise drawn in blocks) and the array path produce the
    same numbers from the same generator, bit for bit, past a block boundary."""
    chain = ElectricalChain(gain=1000.0, highpass_hz=1.0, lowpass_hz=200.0, offset=0.1, noise_std=1e-3,
                            saturation=(-5.0, 5.0))
    scalar = chain.realise(1000.0, np.random.default_rng(11))
    vector = chain.realise(1000.0, np.random.default_rng(11))
    x = 0.004 * np.sin(np.arange(3000) / 7.0)
    np.testing.assert_array_equal([scalar(v) for v in x], [vector(np.array([v]))[0] for v in x])


def test_the_float_adc_rounds_and_clips_as_the_array_one():
    """Mid-tread codes in float arithmetic: the array path's values bit for bit, at the half-LSB
    points (round half to even), beyond the range and for values that are not finite."""
    chain = ElectricalChain(adc_range=(-1.0, 3.0), adc_bits=6).realise(1000.0, np.random.default_rng(0))
    x = np.concatenate([-1.0 + (np.arange(-3, 2**6 + 3) + 0.5) * chain.lsb, np.linspace(-4.0, 6.0, 1001),
                        [np.inf, -np.inf, np.nan, -0.0]])
    vector = chain(x)
    assert vector.tobytes() == np.array([chain(float(v)) for v in x]).tobytes()
