"""The hub-angle paper's robust synthesis: the uncertain modal model (eq. 8-21), mixed-sensitivity H-inf,
McFarlane-Glover loop shaping and mu by D-K iteration, against independent references."""

import math
import warnings

import control
import numpy as np
import pytest
from conftest import SCENARIOS

from flexlink import synthesis as sy
from flexlink.loop import Experiment

warnings.filterwarnings("ignore", category=UserWarning)

# a hand-built two-mode model: 1 Hz and 6 Hz, 10 % and 3 % damping, opposite modal signs
TWO_MODES = sy.ModalModel((sy.Mode(4.0, 0.2, 2 * math.pi * 1.0), sy.Mode(-20.0, 0.06, 2 * math.pi * 6.0)), 0.01)
BOX = sy.Ranges(((0.3, 0.5, 0.2, 0.3), (0.3, 0.5, 0.05, 0.1)), 0.5)


def response(sys, hz):
    return np.array([np.asarray(sys(2j * np.pi * f)).squeeze() for f in hz])


def by_hand(model: sy.ModalModel) -> control.TransferFunction:
    """sum phi12 (1 + r s) / (s^2 + 2 xi omega s + omega^2) + D, written out (eq. 8)."""
    s = control.tf("s")
    g = control.tf([model.feedthrough], [1.0])
    for m in model.modes:
        g = g + m.phi12 * (1 + m.r * s) / (s**2 + m.two_xi * m.omega * s + m.omega**2)
    return g


HZ = np.logspace(-1, 1.5, 40)


def test_nominal_plant_is_the_sum_of_the_modes_of_eq_8():
    np.testing.assert_allclose(response(TWO_MODES.plant(), HZ), response(by_hand(TWO_MODES), HZ), rtol=1e-9)


def test_lft_closed_with_delta_is_the_perturbed_model():
    """The upper LFT w = Delta z closed around eq. 13-20 gives the model whose parameters are
    v (1 + p delta) (eq. 9-12), written out independently by ``perturbed``."""
    P = sy.lft_plant(TWO_MODES, BOX)
    rng = np.random.default_rng(1)
    for _ in range(3):
        delta = rng.uniform(-1, 1, 9)
        # reorder P to [u, w] -> [y, z] so that lft closes w = Delta z as its lower loop
        order = [9] + list(range(9))
        Pr = control.ss(P.A, P.B[:, order], P.C[order], P.D[np.ix_(order, order)])
        closed = Pr.lft(control.ss([], [], [], np.diag(delta)), 9, 9)
        np.testing.assert_allclose(response(closed, HZ), response(by_hand(TWO_MODES.perturbed(BOX, delta)), HZ),
                                   rtol=1e-8)


def test_modal_model_recovers_a_hand_built_two_mode_plant():
    model = sy.ModalModel((sy.Mode(4.0, 0.2, 6.0, 0.05), sy.Mode(-20.0, 0.06, 40.0, -0.01)), 0.01)
    got = sy.modal_model(control.ss(by_hand(model)))
    for a, b in zip(got.modes, model.modes):
        assert (a.phi12, a.two_xi, a.omega, a.r) == pytest.approx((b.phi12, b.two_xi, b.omega, b.r), rel=1e-8)
    assert got.feedthrough == pytest.approx(model.feedthrough, rel=1e-8)


def test_uncertainty_box_spans_both_models():
    light = TWO_MODES
    heavy = sy.ModalModel(tuple(sy.Mode(m.phi12 * 0.5, m.two_xi * 1.1, m.omega * 0.7) for m in light.modes), 0.02)
    nominal, box = sy.uncertain_model([light, heavy])
    for model in (light, heavy):
        for m, n, p in zip(model.modes, nominal.modes, box.modes):
            assert abs(m.phi12 / n.phi12 - 1) <= p[0]
            assert abs(m.two_xi / n.two_xi - 1) <= p[1]
            assert abs(m.omega / n.omega - 1) <= p[2]
            assert abs(m.omega**2 / n.omega**2 - 1) <= p[3]


def test_hinf_matches_python_controls_mixsyn_on_a_textbook_plant():
    """Skogestad & Postlethwaite Example 2.11 (python-control's robust_siso example): G = 200 /
    ((10 s + 1)(0.05 s + 1)^2), W_1 = (s / M + w_b) / (s + w_b A), W_2 = 1."""
    s = control.tf("s")
    G = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    M, wb, A = 1.5, 10.0, 1e-4
    w1 = (s / M + wb) / (s + wb * A)
    w2 = control.tf([1.0], [1.0])
    P = control.augw(G, w1, w2)
    K_ref, _, (gamma_ref, _) = control.mixsyn(G, w1, w2)
    assert control.norm(P.lft(K_ref), p="inf") == pytest.approx(gamma_ref, rel=0.01)
    K, gamma = sy.hinf_controller(P, rtol=0.002)
    assert gamma == pytest.approx(gamma_ref, rel=0.01)


def test_ncf_margin_of_an_integrator_is_one_over_root_two():
    """b_opt(1/s) = 1/sqrt(2): X = Z = 1 solve both Riccati equations (McFarlane & Glover)."""
    eps_max, X, Z = sy.ncf_margin(control.ss(control.tf([1.0], [1.0, 0.0])))
    assert eps_max == pytest.approx(1 / math.sqrt(2), rel=1e-9)


def test_loop_shaping_controller_achieves_its_margin_on_the_two_mode_model():
    """gamma_min = 1 / epsilon_max <= ||[I; K] (I - G K)^-1 [I G]||_inf <= gamma = 1 / epsilon for
    the central controller (McFarlane & Glover: no stabilising K does better than gamma_min),
    the norm taken as the largest singular value of the 2x2 frequency response on a grid."""
    G = TWO_MODES.plant()
    Ks, eps_max, eps = sy.ncf_controller(G)
    assert 0.2 <= eps < eps_max
    assert sy.closed_loop_stable(G, Ks)
    S = control.feedback(control.ss([], [], [], [[1.0]]), G * Ks, sign=+1)  # (I - G K)^-1
    hz = np.logspace(-2, 3, 3000)
    blocks = [response(b, hz) for b in (S, S * G, Ks * S, Ks * S * G)]
    sv = max(np.linalg.norm(np.array([[a, b], [c, d]]), 2) for a, b, c, d in zip(*blocks))
    assert 1 / eps_max * (1 - 1e-3) <= sv <= 1 / eps * (1 + 1e-6)


def test_mu_bound_lies_between_spectral_radius_and_largest_singular_value():
    rng = np.random.default_rng(3)
    for _ in range(5):
        M = rng.normal(size=(5, 5)) + 1j * rng.normal(size=(5, 5))
        bound, d = sy.mu_bound(M, 3)
        assert max(abs(np.linalg.eigvals(M))) <= bound * (1 + 1e-6)
        assert bound <= np.linalg.norm(M, 2) * (1 + 1e-6)
        D = np.diag(np.r_[d, 1.0, 1.0])
        assert np.linalg.norm(D @ M @ np.linalg.inv(D), 2) == pytest.approx(bound, rel=1e-3)
    diagonal = np.diag([0.5, 2.0, -1.5, 0.3, 0.3])
    assert sy.mu_bound(diagonal, 3)[0] == pytest.approx(2.0, rel=1e-6)


@pytest.mark.parametrize("method", ["hinf", "lsdp"])
def test_designs_stabilise_every_vertex_of_the_two_mode_box(method):
    d = sy.design(method, TWO_MODES, BOX)
    assert all(sy.closed_loop_stable(v.plant(), d.K) for v in sy.vertices(TWO_MODES, BOX))


@pytest.fixture(scope="module")
def seed001():
    return Experiment.from_file(SCENARIOS / "seed001_single_link_pid_chain.toml")


def test_dk_iteration_lowers_the_mu_bound_and_stabilises_seed001(seed001):
    made = sy.synthesize(seed001, "mu", 10000.0)
    mu = [step.mu_peak for step in made.design.history]
    assert len(mu) >= 3
    accepted = mu[: mu.index(min(mu)) + 1]
    assert all(b < a for a, b in zip(accepted, accepted[1:])), mu
    kept = [step.mu_peak for step in made.design.history if step.admissible]
    assert made.design.figures["mu"] == min(kept)
    checks = made.checks
    assert checks.vertices == 512 and checks.unstable_vertices == 0
    assert all(checks.stable_full_models) and all(checks.stable_full_models_discrete)


@pytest.mark.parametrize("method", ["hinf", "lsdp"])
def test_seed001_designs_are_stable_at_both_tip_loads_and_all_vertices(seed001, method):
    made = sy.synthesize(seed001, method, 10000.0)
    checks = made.checks
    assert checks.unstable_vertices == 0
    assert all(checks.stable_full_models) and all(checks.stable_full_models_discrete)
    if method == "lsdp":
        assert made.design.figures["epsilon"] >= 0.2
    assert made.controller.dt == pytest.approx(1e-4)


def test_library_errors_name_the_functions_arguments(seed001):
    with pytest.raises(ValueError, match="^actuator: no actuator 'motorx'"):
        sy.link_plant(seed001, "motorx", "tip")
    with pytest.raises(ValueError, match="^sensor: no sensor channel 'tipx'"):
        sy.link_plant(seed001, "pzt", "tipx")
    with pytest.raises(ValueError, match="^method: 'lqg' is not one of hinf, lsdp, mu"):
        sy.synthesize(seed001, "lqg", 1000.0)
