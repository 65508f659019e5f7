"""Seed 003 ARX identification (eq. 1) and the pole-placement design on the identified model,
against systems whose coefficients and poles are known."""

import math

import control
import numpy as np
import pytest
import scipy.signal

from flexlink import identification as idf

DT = 1e-4


def two_mode_arx() -> tuple[np.ndarray, np.ndarray, list[float], list[float]]:
    """A(z) with poles at 245 Hz / 1 % and 687 Hz / 2 % (the ZOH map z = exp(s T)), B of
    order 3: a known ARX(4, 3) system."""
    hz, zeta = [245.0, 687.0], [0.01, 0.02]
    poles = []
    for f, z in zip(hz, zeta):
        w = 2 * math.pi * f
        s = complex(-z * w, w * math.sqrt(1 - z * z))
        poles += [np.exp(s * DT), np.exp(np.conj(s) * DT)]
    a = np.real(np.poly(poles))
    b = np.array([0.02, -0.01, 0.015])
    return a, b, hz, zeta


def data(a, b, n=20000, noise=0.0, seed=0):
    """Input white noise; output of A y = B u + e with white equation noise e of std ``noise``
    (the ARX model's own noise assumption, eq. 1)."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    e = scipy.signal.lfilter([1.0], a, noise * rng.standard_normal(n))
    return u, idf.ARX(a, b, 1, DT).simulate(u) + e


def test_least_squares_recovers_a_known_arx_system_exactly():
    a, b, _, _ = two_mode_arx()
    u, y = data(a, b)
    model = idf.arx(u, y, 4, 3, dt=DT)
    np.testing.assert_allclose(model.a, a, atol=1e-9)
    np.testing.assert_allclose(model.b, b, atol=1e-9)


def test_resonances_and_damping_are_those_of_the_poles():
    a, b, hz, zeta = two_mode_arx()
    model = idf.ARX(a, b, 1, DT)
    got_hz, got_zeta = model.resonances()
    np.testing.assert_allclose(got_hz, hz, rtol=1e-9)
    np.testing.assert_allclose(got_zeta, zeta, rtol=1e-6)


def test_held_out_fit_is_100_for_the_true_model_and_below_with_equation_noise():
    a, b, hz, _ = two_mode_arx()
    u, y = data(a, b)
    est, val = idf.interleaved_halves(len(y), 2000)
    assert idf.fit_pct(idf.arx(u, y, 4, 3, dt=DT, segments=est), u, y, val) == pytest.approx(100.0, abs=1e-6)
    # with the means removed (the paper's pre-processing) the relation holds up to the offset
    exact = idf.identify(u, y, DT, 4, 3, block_s=0.2)
    assert exact.fit_pct > 99.9
    np.testing.assert_allclose(exact.resonances_hz, hz, rtol=1e-4)
    u, y = data(a, b, noise=0.002, seed=1)
    noisy = idf.identify(u, y, DT, 4, 3, block_s=0.2)
    assert 50.0 < noisy.fit_pct < 99.9
    np.testing.assert_allclose(noisy.resonances_hz, hz, rtol=0.005)  # least squares is consistent here


def test_interleaved_halves_cover_the_record_once():
    est, val = idf.interleaved_halves(1050, 100)
    covered = sorted(est + val)
    assert covered[0][0] == 0 and covered[-1][1] == 1050
    assert all(x[1] == y[0] for x, y in zip(covered, covered[1:]))


def test_realisation_has_the_arx_transfer_function():
    a, b, _, _ = two_mode_arx()
    model = idf.ARX(a, b, 1, DT)
    ss = idf.state_space(model)
    z = np.exp(1j * np.linspace(0.01, 3.0, 25))
    tf = model.system()
    np.testing.assert_allclose([complex(ss(x)) for x in z], [complex(tf(x)) for x in z], rtol=1e-9)


def test_pole_placement_puts_the_closed_loop_poles_at_the_targets():
    """u = K y around the ARX plant: closed-loop poles = the designed ones (the modes at 10 %
    damping, the rest deadbeat), found from the interconnection, not from the design."""
    a, b, hz, _ = two_mode_arx()
    model = idf.ARX(a, b, 1, DT)
    K = idf.place_controller(model, 0.1, 1000.0)
    closed = control.feedback(idf.state_space(model), K, sign=+1)
    poles = closed.poles()
    s = np.log(poles[np.abs(poles) > 0.2].astype(complex)) / DT
    modes = sorted((abs(x) / (2 * math.pi), -x.real / abs(x)) for x in s if x.imag > 0)
    assert [m[0] for m in modes] == pytest.approx(hz, rel=1e-6)
    assert [m[1] for m in modes] == pytest.approx([0.1, 0.1], rel=1e-6)
