"""Input shapers and the Butterworth command filter against their analytic properties."""

import math

import numpy as np
import pytest
import scipy.signal

from flexlink import shaping, signals


def mode_step_response(tau, wn, zeta):
    """Unit-step response of wn^2 / (s^2 + 2 zeta wn s + wn^2) (Mohamed 2005 eq. 6), 0 for tau < 0."""
    tau = np.asarray(tau, float)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * tau) / math.sqrt(1 - zeta**2) * np.sin(wd * tau + math.acos(zeta))
    return np.where(tau >= 0, y, 0.0)


def shaped_response(shaper, t, wn, zeta):
    """Response of the mode to the shaped unit step: superposition of the impulses' steps."""
    return sum(a * mode_step_response(t - ti, wn, zeta) for a, ti in zip(shaper.amplitudes, shaper.times))


@pytest.mark.parametrize("kind", ["zv", "zvd", "zvdd"])
@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_a_shaper_sums_to_one_and_leaves_no_vibration_on_its_mode(kind, zeta):
    f = 3.3
    shaper = shaping.single_mode(kind, f, zeta)
    assert shaper.amplitudes.sum() == pytest.approx(1.0, abs=1e-15)
    assert len(shaper.times) == shaping.ORDERS[kind] + 1 and shaper.times[0] == 0.0
    wn = 2 * np.pi * f
    t = np.linspace(shaper.duration, shaper.duration + 3.0, 3001)
    residual = shaped_response(shaper, t, wn, zeta) - 1.0
    # the unshaped step rings at 1/sqrt(1-zeta^2) e^(-zeta wn t); shaped, nothing is left
    assert np.abs(residual).max() < 1e-12
    assert np.abs(mode_step_response(t, wn, zeta) - 1.0).max() > 0.1


def test_zvdd_of_eq_13_for_the_seed_004_first_mode():
    zeta = 0.005
    K = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    d = 1 + 3 * K + 3 * K**2 + K**3
    shaper = shaping.single_mode("zvdd", 3.3, zeta)
    assert shaper.amplitudes == pytest.approx([1 / d, 3 * K / d, 3 * K**2 / d, K**3 / d], rel=1e-14)
    wd = 2 * np.pi * 3.3 * math.sqrt(1 - zeta**2)
    assert shaper.times == pytest.approx([0, np.pi / wd, 2 * np.pi / wd, 3 * np.pi / wd], rel=1e-14)


@pytest.mark.parametrize("kind, order", [("zv", 1), ("zvd", 2), ("zvdd", 3)])
def test_robustness_grows_with_the_derivatives_set_to_zero(kind, order):
    """V(omega) of eq. 9 near the design frequency vanishes as (d omega)^n: ZV n = 1, ZVD 2, ZVDD 3."""
    shaper = shaping.single_mode(kind, 10.0, 0.0)
    wn = 2 * np.pi * 10.0
    v1, v2 = (shaper.residual_vibration(wn * (1 + e)) for e in (0.01, 0.02))
    assert shaper.residual_vibration(wn) < 1e-14
    assert math.log2(v2 / v1) == pytest.approx(order, abs=0.05)


def test_a_convolved_shaper_cancels_every_mode():
    modes = [(3.3, 0.005), (19.0, 0.0036), (48.0, 0.003)]
    shaper = shaping.multi_mode("zvd", *zip(*modes))
    assert shaper.amplitudes.sum() == pytest.approx(1.0, abs=1e-14) and len(shaper.times) == 27
    for f, z in modes:
        t = np.linspace(shaper.duration, shaper.duration + 1.0, 1001)
        assert np.abs(shaped_response(shaper, t, 2 * np.pi * f, z) - 1.0).max() < 1e-11


def test_rounding_to_the_sample_grid_merges_impulses_and_keeps_the_sum():
    shaper = shaping.multi_mode("zvdd", [3.3, 19.0, 48.0], [0.005, 0.0036, 0.003])
    grid = shaper.rounded(1e-3)  # Mohamed 2005's 1 kHz
    assert np.allclose(grid.times * 1e3, np.round(grid.times * 1e3), atol=1e-9)
    assert np.all(np.diff(grid.times) > 0)
    # off the exact times a little vibration is left: each impulse moves by |d| <= 0.5 ms, so
    # V <= sum A_i |exp(i w d_i) - 1| <= w 0.5 ms
    assert 0 < grid.residual_vibration(2 * np.pi * 48.0, 0.003) < 2 * np.pi * 48.0 * 0.5e-3
    coarse = shaper.rounded(0.01)
    assert len(coarse.times) < len(shaper.times) and np.all(np.diff(coarse.times) > 0)
    assert coarse.amplitudes.sum() == pytest.approx(1.0, abs=1e-14)


def test_the_shaped_step_signal_is_the_step_through_the_shaper():
    sig = signals.parse_signal({"kind": "shaped_step", "amplitude": 0.5, "t0": 0.2, "shaper": "zv",
                                "frequencies_hz": [2.0], "damping": [0.0]})
    # ZV at 2 Hz undamped: half of the step at t0, the other half a half period (0.25 s) later
    assert sig([0.1, 0.2, 0.44, 0.45, 1.0]) == pytest.approx([0, 0.25, 0.25, 0.5, 0.5])


def test_frequency_error_designs_for_the_scaled_frequency():
    sig = signals.parse_signal({"kind": "shaped_step", "shaper": "zv", "frequencies_hz": [2.0],
                                "frequency_error": 0.25})
    assert sig.impulses.times == pytest.approx([0.0, 0.2])  # half period at 2.5 Hz


@pytest.mark.parametrize("order, cutoff", [(3, 1.65), (2, 40.0)])
def test_the_lowpass_step_is_scipys_butterworth_step_response(order, cutoff):
    rate = 1000.0
    sig = signals.parse_signal({"kind": "lowpass_step", "order": order, "cutoff_hz": cutoff,
                                "sample_rate": rate, "amplitude": 2.0, "t0": 0.1})
    b, a = scipy.signal.butter(order, cutoff / (rate / 2))  # normalised to Nyquist, as tf
    k = np.arange(5000)
    expected = 2.0 * scipy.signal.lfilter(b, a, np.ones(len(k)))
    t = 0.1 + k / rate
    assert sig(t) == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert sig(t + 0.4e-3) == pytest.approx(expected, rel=1e-9, abs=1e-12)  # held between samples
    assert sig(0.05) == 0.0
    # the analogue prototype's -3 dB point is where the discrete filter's is (prewarping)
    w, h = scipy.signal.sosfreqz(shaping.butterworth(order, cutoff, rate), worN=[cutoff], fs=rate)
    assert abs(h[0]) == pytest.approx(1 / math.sqrt(2), rel=1e-9)


def test_signals_that_need_a_rig_say_so():
    sig = signals.parse_signal({"kind": "shaped_step", "from_model": True})
    with pytest.raises(ValueError, match="bind it first"):
        sig(0.0)
    with pytest.raises(ValueError, match="one of them"):
        signals.parse_signal({"kind": "lowpass_step"})
    with pytest.raises(ValueError, match="needs sample_rate"):
        signals.parse_signal({"kind": "lowpass_step", "cutoff_hz": 2.0})(0.0)


def test_from_model_designs_on_the_rigs_modes_and_the_controller_grid():
    from conftest import SCENARIOS

    from flexlink.loop import Experiment

    exp = Experiment.from_file(SCENARIOS / "seed004_single_link_zvdd_chain.toml",
                               ["controllers.hub_pd.reference.frequency_error=0.3"])
    modes, bending = exp.rig.bending_modes("beam")
    ref = exp.controllers["hub_pd"].reference
    assert ref.frequencies_hz == pytest.approx(1.3 * modes.hz[bending[:3]], rel=1e-12)
    assert ref.damping == pytest.approx(modes.damping_ratio[bending[:3]], rel=1e-12)
    times = ref.impulses.times
    assert np.allclose(times * 1000, np.round(times * 1000), atol=1e-9)  # the 1 kHz grid
    assert ref(times[-1] + 1e-3) == pytest.approx(ref.amplitude, rel=1e-12)

    exp = Experiment.from_file(SCENARIOS / "seed004_single_link_lowpass_chain.toml")
    ref = exp.controllers["hub_pd"].reference
    assert ref.cutoff_hz == pytest.approx(0.5 * modes.hz[bending[0]], rel=1e-12) and ref.sample_rate == 1000.0


def test_a_design_that_does_not_fit_the_rig_names_the_reference():
    from conftest import SCENARIOS

    from flexlink.errors import ScenarioError
    from flexlink.loop import Experiment

    path = SCENARIOS / "seed004_single_link_lowpass_chain.toml"
    with pytest.raises(ScenarioError, match=r"controllers\.hub_pd\.reference: cutoff_hz: .* Nyquist frequency 500 Hz"):
        Experiment.from_file(path, ["controllers.hub_pd.reference.cutoff_ratio=400"])
    with pytest.raises(ScenarioError, match=r"controllers\.hub_pd\.reference: link: no link 'tube'"):
        Experiment.from_file(path, ['controllers.hub_pd.reference.link="tube"'])
