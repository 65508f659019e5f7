"""The LSM paper (the LSM's outer link): beam or plate rigidity, Table 3 frequencies, the modal
films' transfer functions and the Kalman estimators of the one- and two-link experiments."""

import math

import control
import numpy as np
import pytest
from conftest import SCENARIOS, experiment

from flexlink import analysis, lti, metrics
from flexlink.beam import anticlastic_rigidity_ratio, searle_parameter
from flexlink.controllers import estimators
from flexlink.errors import ScenarioError
from flexlink.loop import Experiment

NU = 0.33
RUN_S = 5.0  # the PD step and its vibration: the estimators' largest errors come in the first second
GAUGES = ["gauge_127", "gauge_459"]


def _rigidity_by_energy(searle: float, nu: float, degree: int = 40) -> float:
    """B / EI by Rayleigh-Ritz: the strip's energy per unit length, int (1 + H''^2 + 2 nu H'')
    + 4 a^4 int H^2 over eta in [-1/2, 1/2], minimised over even Legendre polynomials H (free
    edges: natural boundary conditions), integrals by Gauss-Legendre; an independent solution
    of the semi-membrane problem."""
    a4 = 3.0 * (1.0 - nu**2) * searle**2
    x, w = np.polynomial.legendre.leggauss(degree + 10)  # x = 2 eta
    w = w / 2.0
    basis = [np.polynomial.Legendre.basis(k) for k in range(2, degree + 1, 2)]  # a constant adds nothing
    H = np.array([b(x) for b in basis])
    H2 = np.array([4.0 * b.deriv(2)(x) for b in basis])  # d2/deta2 = 4 d2/dx2
    K = (H2 * w) @ H2.T + 4 * a4 * (H * w) @ H.T
    f = 2 * nu * H2 @ w
    c = np.linalg.solve(K, -f / 2)
    return (1.0 + c @ K @ c + f @ c) / (1.0 - nu**2)


def test_anticlastic_rigidity_goes_from_beam_to_plate_with_searles_parameter():
    """EI for beta -> 0, D = EI / (1 - nu^2) for beta -> infinity, the small-beta series
    1 + nu^2 beta^2 / 60 (first-order perturbation of the free anticlastic shape), and an
    independent energy minimisation on a grid in between."""
    assert anticlastic_rigidity_ratio(0.0, NU) == 1.0
    assert anticlastic_rigidity_ratio(1e9, NU) == pytest.approx(1 / (1 - NU**2), rel=1e-4)
    for beta in (0.05, 0.2):
        assert anticlastic_rigidity_ratio(beta, NU) - 1 == pytest.approx(NU**2 * beta**2 / 60, rel=0.01)
    for beta in (0.5, 3.0, 10.0, 40.0):
        assert anticlastic_rigidity_ratio(beta, NU) == pytest.approx(_rigidity_by_energy(beta, NU), rel=2e-4)


@pytest.fixture(scope="module")
def one_link():
    """The one-link PD experiment (30 deg elbow step) with its LQE and the true modal
    coordinates, and the outer link's largest curvature over the run."""
    return _run("seed002_lsm_one_link_pd_chain")


@pytest.fixture(scope="module")
def two_link():
    return _run("seed002_lsm_two_link_pd_chain")


def _run(name):
    exp = Experiment.from_file(SCENARIOS / f"{name}.toml")
    link = exp.rig.links["outer"]
    grid = link.curvature_operator(np.linspace(0.0, link.beam.length, 147))
    largest = [0.0]

    def on_sample(t, data):
        largest[0] = max(largest[0], float(np.abs(grid(data)).max()))

    return exp, exp.run(RUN_S, on_sample=on_sample), largest[0]


def test_the_strip_bends_as_a_beam_at_the_experiments_curvatures(one_link):
    """Searle's parameter at the largest curvature of the one-link run (and at the paper's
    ~5 cm tip deflection, about 5/3 of ours) is far below the transition, so the rigidity is EI
    within 0.1 %, not the plate value (+12 %) the paper assumed."""
    exp, _, kappa = one_link
    section = exp.rig.links["outer"].beam.section
    beta = searle_parameter(section.width, section.thickness, kappa)
    assert beta < 0.5
    assert anticlastic_rigidity_ratio(2 * beta, NU) - 1 < 1e-3
    assert not exp.scenario.links["outer"].plate


@pytest.mark.parametrize("name", ["seed002_lsm_one_link_pd_chain", "seed002_lsm_outer_chain", "seed002_lsm_outer_flex"])
def test_one_link_frequencies_match_table_3(name):
    """Table 3 (shoulder locked, elbow free): MIT beam 2.02 / 9.4 / 34.8 Hz, MM beam
    2.03 / 9.93 / 34.6 Hz; each within 5 %."""
    exp = Experiment.from_file(SCENARIOS / f"{name}.toml")
    link = "outer" if "outer" in exp.rig.links else "free_hub"
    hz = np.array(analysis.mode_table(exp.rig, link, 3).model_hz)
    for paper in ([2.02, 9.4, 34.8], [2.03, 9.93, 34.6]):
        assert np.abs(hz / paper - 1).max() < 0.05, (hz, paper)


@pytest.fixture(scope="module")
def films():
    exp = Experiment.from_file(SCENARIOS / "seed002_lsm_one_link_pd_chain.toml")
    return exp, lti.linearize(exp, ["elbow_drive"], ["pvdf_1B", "pvdf_2A", "elbow_rate"])


def _peak(sys, output: int, hz: float) -> float:
    f = np.linspace(0.98 * hz, 1.02 * hz, 801)
    return max(abs(lti.response(sys, 2 * np.pi * x)[output, 0]) for x in f)


def test_modal_films_select_their_modes(films):
    """Elbow torque to the films (the LSM paper's Figs. 6-7): with b ~ phi_i'' the secondary
    orthogonality int EI phi_1'' phi_2'' dx = 0 (exact for rigid end bodies, which store no
    strain energy) leaves film 1B's second resonance more than 50 dB below its first (the paper
    measures about 30 dB: its Table 4 gains C_1B,2 / C_1B,1 = 36.3 / 264 are a manufactured
    film's), and 2A's first resonance more than 30 dB below its second; the tachometer sees
    both (eq. 15)."""
    exp, sys = films
    f1, f2 = analysis.mode_table(exp.rig, "outer", 2).model_hz
    db = lambda k: 20 * math.log10(_peak(sys, k, f2) / _peak(sys, k, f1))  # noqa: E731
    assert db(0) < -50.0
    assert db(1) > 30.0
    assert abs(db(2)) < 20.0


def _lqe_errors(result) -> np.ndarray:
    """Largest |lqe.q_i - q_i| over the run, relative to the largest |q_i|, at the estimator's
    instants (the true coordinates are sampled at every record instant, these among them):
    ``metrics.amplitude_error_pct``, what reproductions/seed002.toml gates."""
    return 0.01 * np.array([metrics.amplitude_error_pct(result.t(f"controllers/lqe/q{i}"), result[f"controllers/lqe/q{i}"],
                                                        result.t(f"sensors/q{i}_true"), result[f"sensors/q{i}_true"])
                            for i in (1, 2)])


def test_lqe_tracks_the_modal_coordinates_in_the_one_link_experiment(one_link):
    """The `lqe` kind of the shipped scenario, a fourth-order LQE at 100 Hz on the two gauges
    reading the PD's torque from the bus (the LSM paper, "One-Link Case"): the maximum error of each
    estimated modal coordinate is <= 15 % of its peak (the paper: 10-15 %)."""
    _, result, _ = one_link
    errors = _lqe_errors(result)
    assert errors.max() <= 0.15, errors


def test_lqe_linearised_at_70_deg_tracks_the_two_link_experiment(two_link):
    """The two-link slew (-20 / -40 deg from a 90 deg elbow) with the estimator designed on the
    model linearised at a 70 deg elbow, both joints free ("Two-Link Case"): <= 15 %."""
    _, result, _ = two_link
    errors = _lqe_errors(result)
    assert errors.max() <= 0.15, errors


def test_modal_model_is_the_linearisation_restricted_to_two_modes(films):
    """The estimator model's poles are the rig's first two elastic poles, and at each
    resonance, where that mode's residue dominates, its gauge response is the full
    linearisation's within 1 % (gauge 459 sits near a node of phi_2'' and is left out at mode 2)."""
    exp, _ = films
    model = estimators.modal_model(exp, "outer", ["elbow_drive"], GAUGES, 2)
    full = lti.linearize(exp, ["elbow_drive"], GAUGES)
    f1, f2 = analysis.mode_table(exp.rig, "outer", 2).model_hz
    assert lti.summary(model)["poles_hz"] == pytest.approx([f1, f2], rel=1e-4)
    for hz, gauges in ((f1, [0, 1]), (f2, [0])):
        w = 2 * np.pi * hz
        np.testing.assert_allclose(np.abs(lti.response(model, w)[gauges, 0]), np.abs(lti.response(full, w)[gauges, 0]),
                                   rtol=0.01)


def test_kalman_gains_agree_with_the_predictor_form():
    """On a textbook plant (double integrator at 10 Hz, position measured): python-control's
    predictor gain L equals A M of the measurement update."""
    plant = control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], 0)
    design = estimators.kalman_design(plant, 10.0, [1.0], [0.1])
    np.testing.assert_allclose(design.L, design.model.A @ design.M, rtol=1e-10)
    assert np.all(np.abs(design.poles) < 1)


def test_lqe_config_errors_name_the_key(tmp_path):
    table = """
[controllers.bad]
kind = "lqe"
rate = 100.0
link = "outer"
actuators = ["elbow_drive"]
inputs = ["elbow_pd.elbow_drive", "gauge_127"]
process_std = [1.0, 2.0]
measurement_std = [1e-3]
"""
    with pytest.raises(ScenarioError, match=r"controllers\.bad.*process_std: give one value or 1"):
        experiment(tmp_path, "seed002_lsm_one_link_pd_chain", table)
    with pytest.raises(ScenarioError, match=r"controllers\.bad.*give the commands of elbow_drive, then the measured"):
        experiment(tmp_path, "seed002_lsm_one_link_pd_chain", table.replace(', "gauge_127"', "").replace("1.0, 2.0", "1.0"))
    with pytest.raises(ScenarioError, match=r"controllers\.bad: inputs\[1\]: 'gauge_999' is no sensor channel"):
        experiment(tmp_path, "seed002_lsm_one_link_pd_chain", table.replace("gauge_127", "gauge_999").replace("1.0, 2.0", "1.0"))


def test_other_controllers_read_the_estimates_from_the_bus(tmp_path):
    """A proportional law on lqe.q1 (u = -K q1, the paper's motivation: feedback of the
    flexible states) gets the estimate of the same tick: the estimator runs first."""
    exp = experiment(tmp_path, "seed002_lsm_one_link_pd_chain", """
[controllers.modal_p]
kind = "pid"
rate = 100.0
inputs = ["lqe.q1"]
outputs = ["elbow_drive"]
kp = 2.0
""")
    result = exp.run(0.5)
    np.testing.assert_allclose(result["controllers/modal_p/elbow_drive"], -2.0 * result["controllers/lqe/q1"], atol=1e-15)
    assert np.abs(result["controllers/lqe/q1"]).max() > 0


TWO_LINK_SENSORS = GAUGES + ["shoulder_angle", "elbow_angle"]


def test_lqe_on_gauges_and_resolvers_converges_on_the_noise_free_linear_plant():
    """The two-link design of the LSM paper ("Two-Link Case": gauges *and* shoulder and elbow
    resolvers, linearised at a 70 deg elbow): with ``rigid_body`` the model keeps the two
    rigid-body modes (double poles at s = 0) beside the elastic poles of the gauges-only model,
    and the steady-state Kalman filter, started at zero on the noise-free discrete plant itself
    (an 8-state initial error, smooth torques on both joints), drives its error down as its
    error dynamics (A - L C)^k e_0 say: under 1e-4 of the start after 10 s, at the rate of the
    filter's slowest pole (within 10 %)."""
    exp = Experiment.from_file(SCENARIOS / "seed002_lsm_two_link_pd_chain.toml")
    point, acts = {"elbow": -math.radians(20.0)}, ["shoulder_drive", "elbow_drive"]
    model = estimators.modal_model(exp, "outer", acts, TWO_LINK_SENSORS, 2, point, rigid_body=True)
    elastic = estimators.modal_model(exp, "outer", acts, GAUGES, 2, point)
    poles = np.linalg.eigvals(model.A)
    assert np.sum(np.abs(poles) < 1e-6) == 4
    np.testing.assert_allclose(np.sort(np.abs(poles))[4:], np.sort(np.abs(np.linalg.eigvals(elastic.A))), rtol=1e-9)
    design = estimators.kalman_design(model, 100.0, [1.0, 1.0], [1.41e-3, 1.41e-3, 2.77e-5, 2.77e-5], measured=4)
    plant, kf = design.model, estimators.KalmanFilter(design)
    x = np.array([0.05, 0.005, 0.3, -0.6, 0.1, -0.05, 0.2, -0.2])
    e0 = np.linalg.norm(x)
    errors = []
    for k in range(1000):
        u = np.array([5.0 * math.sin(2.0 * k / 100.0), -3.0 * math.cos(1.3 * k / 100.0)])
        errors.append(np.linalg.norm(kf.step(u, plant.C @ x + plant.D @ u) - x))  # x[k|k] - x[k]
        x = plant.A @ x + plant.B @ u
    assert errors[-1] < 1e-4 * e0, (errors[-1], e0)
    rate = math.log(max(errors[500:600]) / max(errors[900:])) / 400  # per sample, envelope 5 s to 10 s
    assert rate == pytest.approx(-math.log(np.abs(design.poles).max()), rel=0.1)
    assert np.all(np.abs(design.poles) < 1)


def test_lqe_rigid_body_needs_the_joint_angles(tmp_path):
    """Rigid-body states seen by strain gauges only are unobservable (a strain reads no rigid
    rotation): the design is refused, naming the key."""
    with pytest.raises(ScenarioError, match=r"controllers\.lqe.*rigid_body: the rigid-body modes are not observable"):
        Experiment.from_file(SCENARIOS / "seed002_lsm_two_link_pd_chain.toml", ["controllers.lqe.rigid_body=true"])
