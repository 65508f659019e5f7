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


def test_pid_of_eq_2_adds_the_damping_of_rate_feedback_to_a_known_mode():
    """Rate feedback u = -K_d dy/dt on a mode y'' + 2 zeta w y' + w^2 y = g u adds damping
    g K_d / (2 w) (continuous time; at 10 kS/s and 245 Hz the sampled loop is within 10 % for a
    small gain), the closed-loop poles from python-control's own feedback of the two systems;
    and the gains tuned on the grid damp the mode at least as well as any small gain does."""
    w, zeta, g = 2 * math.pi * 245.0, 0.005, 1e4
    plant = control.sample_system(control.tf([g], [1.0, 2 * zeta * w, w * w]), DT, "zoh")
    den = np.squeeze(plant.den[0][0])
    num = np.concatenate([np.zeros(len(den) - len(plant.num[0][0])), plant.num[0][0]])  # powers of z^-1
    model = idf.ARX(den / den[0], num[1:] / den[0], 1, DT)
    kd = 0.002
    cl = control.feedback(plant, -idf.pid_controller(0.0, 0.0, kd, DT))
    s = np.log(cl.poles().astype(complex)) / DT
    damping = float(-s[s.imag > 0].real[0] / abs(s[s.imag > 0][0]))
    assert damping == pytest.approx(zeta + g * kd / (2 * w), rel=0.1)
    assert idf.closed_loop_modes(model, idf.pid_controller(0.0, 0.0, kd, DT), 1000.0)[1][0] == pytest.approx(damping)
    best = idf.tune_pid(model, [245.0], np.array([0.0]), np.linspace(0.0, 0.02, 21))
    assert best["min_damping"] >= damping
