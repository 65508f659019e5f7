"""The tube paper's ARX identification (eq. 1) and the designs on the identified model (eq. 2's PD, LQG),
against systems whose coefficients and poles are known, and one closed loop on the rig."""

import math

import control
import numpy as np
import pytest
import scipy.signal
from conftest import SCENARIOS

from flexlink import identification as idf
from flexlink.controllers import statespace
from flexlink.loop import Experiment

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
    assert best.min_damping >= damping


# ---- LQG design on the identified model ----------------------------------------------------
def zoh_modes(modes) -> tuple[idf.ARX, list[complex]]:
    """The ARX model (nk = 1) of a sum of modes g / (s^2 + 2 zeta w s + w^2), each (Hz, zeta, g),
    sampled with a zero-order hold at DT (python-control's ``sample_system``), and the poles
    z = exp(s T) of each mode."""
    s = control.tf("s")
    plant = sum(g / (s * s + 2 * z * (2 * math.pi * f) * s + (2 * math.pi * f) ** 2) for f, z, g in modes)
    sampled = control.sample_system(plant, DT, "zoh")
    den = np.squeeze(sampled.den[0][0])
    num = np.concatenate([np.zeros(len(den) - len(sampled.num[0][0])), sampled.num[0][0]])
    poles = []
    for f, z, _ in modes:
        w = 2 * math.pi * f
        poles += [np.exp(complex(-z * w, w * math.sqrt(1 - z * z)) * DT)]
    return idf.ARX(den / den[0], num[1:] / den[0], 1, DT), poles


THREE_MODES = [(245.0, 0.005, 4e6), (687.0, 0.005, 2e7), (3000.0, 0.01, 4e8)]


def test_split_keeps_the_resonances_in_band_and_the_rest_adds_back():
    model, poles = zoh_modes(THREE_MODES)
    modes, rest = idf.split_modes(idf.state_space(model), 1000.0)
    got = np.sort_complex(modes.poles())
    np.testing.assert_allclose(got[got.imag > 0], np.sort_complex(poles[:2]), rtol=1e-7)  # eigenvalues of a shift realisation
    z = np.exp(2j * math.pi * np.array([10.0, 245.0, 500.0, 687.0, 3000.0, 4500.0]) * DT)
    whole = idf.state_space(model)
    np.testing.assert_allclose([complex((modes + rest)(x)) for x in z], [complex(whole(x)) for x in z], rtol=1e-7)
    # the zero-order hold keeps each mode's static gain g / w^2: the rest is the 3 kHz mode
    f3, _, g3 = THREE_MODES[2]
    assert float(np.real(rest(1.0))) == pytest.approx(g3 / (2 * math.pi * f3) ** 2, rel=1e-6)


def test_design_model_is_the_modes_plus_the_rest_static_gain_one_sample_late():
    model, poles = zoh_modes(THREE_MODES)
    plant = idf.design_model(model, 1000.0)
    assert plant.nstates == 5 and not np.any(np.asarray(plant.D))
    assert complex(plant(1.0)).real == pytest.approx(sum(g / (2 * math.pi * f) ** 2 for f, _, g in THREE_MODES), rel=1e-6)


def test_lqg_closed_loop_poles_are_the_regulator_and_the_kalman_filter_poles():
    """Separation principle: around the plant it was designed on, the LQG loop's poles are
    those of dlqr's A - B K and dlqe's A - L C (python-control's own eigenvalues)."""
    model, _ = zoh_modes(THREE_MODES)
    plant = idf.design_model(model, 1000.0)
    rho = 1e4
    A, B, C = (np.asarray(m) for m in (plant.A, plant.B, plant.C))
    _, _, regulator = control.dlqr(A, B, C.T @ C, [[rho]])
    _, _, estimator = control.dlqe(A, B, C, [[1 / rho]], [[1.0]])
    loop = control.feedback(plant, idf.lqg(plant, rho), sign=+1).poles()
    expected = np.concatenate([regulator, estimator])
    assert len(loop) == len(expected)
    for p in expected:
        assert np.min(np.abs(loop - p)) < 1e-6


def test_gain_margin_of_a_delayed_gain():
    """P = k z^-1 with u = -g y: the closed-loop pole is z = -g k, so the gain margin is
    1 / (g k): 12.04 dB for g k = 1/4; unstable for g k = 1.2."""
    plant = control.ss([[0.0]], [[1.0]], [[2.0]], [[0.0]], DT)
    check = idf.loop_check(plant, control.ss([], [], [], [[-0.125]], DT), 1000.0)
    assert check.stable and check.gain_margin_db == pytest.approx(20 * math.log10(4.0), abs=1e-6)
    assert not idf.loop_check(plant, control.ss([], [], [], [[-0.6]], DT), 1000.0).stable


def test_design_damps_the_modes_with_the_margins_and_predicts_the_attenuation():
    model, _ = zoh_modes(THREE_MODES)
    made = idf.design_lqg(model, 1000.0, np.logspace(6, 2, 9))
    check = made.arx
    assert check.stable and check.gain_margin_db >= 6.0 and check.phase_margin_deg >= 30.0
    assert made.min_damping > 0.005
    # at each resonance the closed loop over open loop response is |1 / (1 - P K)|
    z = np.exp(2j * math.pi * np.array(made.open_loop_hz) * DT)
    P, K = idf.state_space(model), made.controller
    expected = [100 * (1 - abs(1 / (1 - complex(P(x)) * complex(K(x))))) for x in z]
    np.testing.assert_allclose(made.attenuation_pct, expected, rtol=1e-9)
    assert all(a > 0 for a in made.attenuation_pct)


def test_lqg_designed_on_an_identified_model_damps_the_rig(tmp_path):
    """The loop of the tube paper on a 6-element tube: ARX on a 1 s chirp on the collocated MFC 2
    pair, LQG designed on it, then MFC 1 at the identified mode 2 with the controller off for
    1 s and on for 1 s. At a resonance the steady amplitude goes as 1 / zeta, so the design
    predicts the ratio zeta_open / zeta_closed for mode 2; the rig must give at least half of
    that reduction in dB: on / off <= sqrt(zeta_open / zeta_closed)."""
    coarse = ["links.tube.elements=6", "links.tube.damping_ratios=[0.005, 0.005, 0.005, 0.005, 0.005, 0.005]"]
    chirp = Experiment.from_file(SCENARIOS / "seed003_tube_arx_chain.toml", coarse + [
        'controllers.chirp.signal={kind="chirp", f0_hz=1.0, f1_hz=1000.0, duration=1.0, amplitude=1.0}'])
    u, y, dt = idf.from_result(chirp.run(1.0), "mfc2", "mfc2")
    found = idf.identify(u, y, dt, 12, 12, 1, block_s=0.1, band_hz=1000.0)
    made = idf.design_lqg(found.model, 1000.0, np.logspace(5, 3, 5))
    statespace.save(made.controller, tmp_path / "k.npz")

    f2, zeta_open = found.resonances_hz[1], found.damping[1]
    near = [z for f, z in zip(made.arx.modes_hz, made.arx.damping) if abs(f / f2 - 1) < 0.05]
    bound = math.sqrt(zeta_open / min(near))
    loop = Experiment.from_file(SCENARIOS / "seed003_tube_arx_control_chain.toml", coarse + [
        "simulation.duration=2.0", "controllers.lqg.active=[1.0, 2.0]", f'controllers.lqg.file="{tmp_path / "k.npz"}"',
        f"controllers.shaker.signal.frequency_hz={f2}"])
    result = loop.run()
    t, v = result.t("sensors/mfc2"), result["sensors/mfc2"]
    off = np.mean(np.abs(v[(t >= 0.7) & (t < 1.0)]))
    on = np.mean(np.abs(v[(t >= 1.7) & (t < 2.0)]))
    assert bound < 0.7  # the design itself damps mode 2 at least twofold
    assert on / off <= bound
