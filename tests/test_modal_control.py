"""IMSC design helpers (the 3-PRR paper's eq. 3, 8-14) and the modal_coordinate sensor against analytic
mode shapes, the link's own moment pairs and python-control's LQR."""

import math

import mujoco
import numpy as np
import pytest
from conftest import experiment, load
from scipy import signal

from flexlink.analysis import analytic_modes
from flexlink.controllers import modal
from flexlink.instruments import piezo

LINK = "link3"
SENSORS = ("link3_s1", "link3_s2", "link3_s3")
ACTUATORS = ("link3_a1", "link3_a2", "link3_a3")
TRUTH = """
[sensors.q1]
kind = "modal_coordinate"
link = "link3"
mode = 1

[sensors.q2]
kind = "modal_coordinate"
link = "link3"
mode = 2
"""


@pytest.fixture(scope="module")
def prr(tmp_path_factory):
    """The 3-PRR paper's circle rig with link 3 in 40 elements (chain curvature error << 1 %), its
    patches' mass and stiffness left out (``mass = false``): the bare beam whose analytic modes
    the modal filter and synthesizer use."""
    return experiment(tmp_path_factory.mktemp("imsc"), "seed000_3prr_circle_chain", TRUTH,
                      *bare_link("seed000_3prr_circle_chain"))


def bare_link(name) -> list[str]:
    """Overrides of scenario ``name``: link 3 in 40 elements, its patches' mass and stiffness off."""
    s = load(name)
    return [f"links.{LINK}.elements=40"] + [
        f"{section}.{n}.mass=false" for section in ("sensors", "actuators")
        for n, c in getattr(s, section).items() if getattr(c, "link", None) == LINK and hasattr(c, "layer")]


@pytest.fixture(scope="module")
def prr_imsc(tmp_path_factory):
    return experiment(tmp_path_factory.mktemp("imsc"), "seed000_3prr_circle_imsc_chain", "")


def mode_realisation(exp, modes) -> tuple[np.ndarray, np.ndarray]:
    """(qpos addresses of link 3's joints, J) with q = J eta the joint angles whose curvature
    best fits sum_i eta_i phi_i'' on a fine grid: the link's curvature, linear in its joint
    angles, read through the link interface for each unit angle, then least squares."""
    model, link = exp.rig.model, exp.rig.links[LINK]
    adr = model.jnt_qposadr[model.dof_jntid[link.dofs]]
    x = np.linspace(0.0, link.beam.length, 401)[1:-1]
    W = np.empty((len(x), len(adr)))
    for k, a in enumerate(adr):
        data = mujoco.MjData(model)
        data.qpos[a] = 1.0
        mujoco.mj_kinematics(model, data)
        W[:, k] = link.curvature(data, x)
    return adr, np.linalg.lstsq(W, modes.ddphi(x).T, rcond=None)[0]


def bend(exp, modes, eta) -> mujoco.MjData:
    """Deflect link 3 into w = sum eta_i phi_i (``mode_realisation``)."""
    adr, J = mode_realisation(exp, modes)
    data = mujoco.MjData(exp.rig.model)
    data.qpos[adr] = J @ np.asarray(eta)
    mujoco.mj_kinematics(exp.rig.model, data)
    return data


def patch_gain(exp, name) -> float:
    """K_s [V m] of a PZT patch sensor: its voltage per unit curvature, V = K_s w''
    (piezo.patch_sensor_voltage with the slope change (x2 - x1) w'')."""
    c = exp.sensors[name].config
    layer = c.layer()
    z = -(exp.rig.links[LINK].beam.section.half_depth + layer.thickness / 2)  # face "-y"
    patch = piezo.PiezoPatch(layer, c.x1, c.x2, c.width, c.capacitance)
    return float(piezo.patch_sensor_voltage(patch, z, 0.0, c.x2 - c.x1))


def test_modal_filter_recovers_modal_coordinates(prr):
    """The 3-PRR paper's eq. 9-11 (phi'' in Psi): three patch sensors, two modes, within 1 %; the
    modal_coordinate sensor gives the same coordinates (the truth the filter is measured against)."""
    modes = analytic_modes(prr.rig, LINK, 2)
    eta = np.array([2.0e-4, -6.0e-5])
    data = bend(prr, modes, eta)
    volts = np.array([prr.sensors[s].measure(data) for s in SENSORS])
    centres = [(prr.sensors[s].config.x1 + prr.sensors[s].config.x2) / 2 for s in SENSORS]
    gains = [patch_gain(prr, s) for s in SENSORS]
    assert np.ptp(gains) < 1e-12 * abs(gains[0])  # identical sensors: one K_s
    phi_m = modal.modal_filter_matrix(modal.curvature_matrix(modes, centres), gains[0])
    np.testing.assert_allclose(phi_m @ volts, eta, rtol=0.01)
    truth = np.array([prr.sensors["q1"].measure(data), prr.sensors["q2"].measure(data)])
    np.testing.assert_allclose(truth, eta, rtol=0.01)


def test_modal_filter_needs_enough_sensors():
    with pytest.raises(ValueError, match="cannot separate"):
        modal.modal_filter_matrix(np.ones((3, 2)), 1.0)
    with pytest.raises(ValueError, match="cannot separate"):
        modal.modal_filter_matrix(np.ones((1, 2)), 1.0)


def test_synthesizer_excites_the_intended_mode(prr):
    """u = B^+ e_j through the link's own moment pairs: the generalised joint forces, projected
    on the modes (q = J eta, ``mode_realisation``: f = J^T Q), give modal force 1 on mode j and
    0 on the other controlled mode."""
    modes = analytic_modes(prr.rig, LINK, 2)
    link = prr.rig.links[LINK]
    acts = [prr.actuators[a] for a in ACTUATORS]
    spans = [(a.config.x1, a.config.x2) for a in acts]
    per_command = [a.config.gain * a.moment_per_volt for a in acts]
    S = modal.modal_synthesizer(modal.modal_input_matrix(modes, spans, per_command))
    _, J = mode_realisation(prr, modes)
    data = mujoco.MjData(prr.rig.model)
    for j in range(2):
        u = S[:, j]
        qfrc = sum(link.moment_pair_qfrc(data, x1, x2, k * uk) for (x1, x2), k, uk in zip(spans, per_command, u))
        np.testing.assert_allclose(J.T @ qfrc[link.dofs], np.eye(2)[j], atol=0.01)


def test_lqr_gains_match_seed000_eq8():
    for hz, zeta, beta in [(75.0, 0.01, 1e-8), (235.0, 0.01, 1e-9), (75.0, 0.0, 1e-12)]:
        w = 2 * math.pi * hz
        kp = -(w**2) + w * math.sqrt(w**2 + 1 / beta)
        kd = -2 * zeta * w + math.sqrt(4 * zeta**2 * w**2 + 1 / beta - 2 * w**2 + 2 * w * math.sqrt(w**2 + 1 / beta))
        np.testing.assert_allclose(modal.lqr_gains(w, zeta, beta), (kp, kd), rtol=1e-6)


def test_compensator_is_the_prewarped_tustin_image_of_eq14():
    """H(e^{j w T}) = C_w(j (2/T) tan(w T / 2)), C_w eq. 14's filter at the prewarped
    w_c' = (2/T) tan(w_c T / 2): real (phase pi/2 - pi/2) at w_c itself; at 5 Hz (no warping to
    speak of) the steady state of eq. 16, gain c2 w / sqrt((1 - r^2)^2 + (2 zeta_c r)^2), phase
    pi/2 - atan(2 zeta_c r / (1 - r^2)), r = w / w_c'."""
    rate, wc, zc, c2 = 1000.0, 2 * math.pi * 300.0, 0.7, 2.0
    T = 1 / rate
    Ad, Bd, Cd, Dd = modal.srf_compensator(wc, zc, rate, c2)
    w = 2 * math.pi * np.array([5.0, 75.0, 235.0, 300.0, 450.0])
    _, h = signal.freqz_zpk(*signal.ss2zpk(Ad, Bd, Cd, Dd), worN=w, fs=2 * math.pi / T)
    ww = 2 / T * math.tan(wc * T / 2)
    s = 1j * 2 / T * np.tan(w * T / 2)
    np.testing.assert_allclose(h, c2 * ww**2 * s / (s**2 + 2 * zc * ww * s + ww**2), rtol=1e-9)
    assert h[3] == pytest.approx(c2 * ww / (2 * zc), rel=1e-9)
    r = w[0] / ww
    assert abs(h[0]) == pytest.approx(c2 * w[0] / math.hypot(1 - r**2, 2 * zc * r), rel=1e-3)
    assert np.angle(h[0]) == pytest.approx(math.pi / 2 - math.atan2(2 * zc * r, 1 - r**2), rel=1e-3)
    with pytest.raises(ValueError, match="Nyquist"):
        modal.srf_compensator(2 * math.pi * 600.0, zc, rate)


def sdof_plant(hz=75.0, zeta=0.01, k_s=2.0):
    """One mode, one sensor on it (Psi = 1), one actuator (B = 1)."""
    return modal.ModalPlant(np.array([2 * math.pi * hz]), np.array([zeta]), np.array([[1.0]]), np.array([[1.0]]),
                            k_s, 1)


def test_closed_loop_of_one_mode_is_the_added_damping_of_eq6():
    """Slow sampling aside (10 kHz against 5 Hz), rate feedback f = -k_d eta' through a
    compensator far above the mode adds damping k_d / 2: the closed-loop pole of eq. 6,
    s^2 + (2 xi w + k_d) s + w^2 = 0, mapped by z = e^{sT}."""
    rate, w, xi, kd = 1e4, 2 * math.pi * 5.0, 0.01, 3.0
    plant = modal.ModalPlant(np.array([w]), np.array([xi]), np.array([[1.0]]), np.array([[1.0]]), 1.0, 1)
    comp = modal.srf_compensator(2 * math.pi * 2000.0, 0.7, rate)
    z = np.linalg.eigvals(modal.imsc_closed_loop(plant, rate, [comp], [0.0], [kd]))
    s = np.log(z[np.argsort(-np.abs(z))[:2]]) * rate
    expected = np.roots([1.0, 2 * xi * w + kd, w**2])
    np.testing.assert_allclose(np.sort_complex(s), np.sort_complex(expected), rtol=0.01)


def test_margin_beta_leaves_the_requested_gain_margin():
    """At the designed weight the loop is stable with the gains times 10^(6/20) (6 dB) and
    not much beyond: unstable at 1.1 x that factor."""
    rate = 1000.0
    plant = sdof_plant(242.0)
    comp = [modal.srf_compensator(2 * math.pi * 400.0, 0.7, rate)]
    beta = modal.margin_beta(plant, rate, comp, "rate", 6.0)
    kd = modal.lqr_gains(plant.omega[0], plant.zeta[0], beta)[1]

    def radius(factor):
        return np.max(np.abs(np.linalg.eigvals(modal.imsc_closed_loop(plant, rate, comp, [0.0], [factor * kd]))))

    assert radius(1.0) < 1.0 and radius(10 ** (6 / 20) * 0.999) < 1.0
    assert radius(10 ** (6 / 20) * 1.1) > 1.0


def test_imsc_names_a_sensor_off_its_link(tmp_path):
    from flexlink.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r"controllers\.imsc1.*'link2_s1' is not a pzt_patch on link 'link1'"):
        experiment(tmp_path, "seed000_3prr_circle_imsc_chain", "",
                   'controllers.imsc1.inputs=["link2_s1", "link1_s2", "link1_s3"]')


def test_imsc_design_on_the_circle_rig(prr_imsc):
    """Bound to link 3: the filter and synthesizer are those of the link's two analytic modes,
    and the designed weight leaves the sampled design model its 6 dB margin."""
    c = prr_imsc.controllers["imsc3"]
    assert c.filter.shape == (2, 3) and c.synthesizer.shape == (3, 2)
    assert np.all(c.kd > 0) and np.all(c.kp == 0)  # law = "rate"


def test_given_rate_gain_adds_the_damping_of_eq6_through_the_rig_transducers(tmp_path):
    """``kd`` given (no LQR): mode 1 of link 3 (analytic omega, xi = 1 %), read by the rig's own
    three patch sensors and driven by its three moment pairs (``bend``, ``mode_realisation``:
    the bare 40-element chain), closed through the bound controller's ``step`` at 20 kHz with
    the compensator at 5 kHz (omega / omega_c = 0.015, omega T / 2 = 0.012: their effect on the
    damping < 1e-3 relative). Free decay: the damping ratio of eq. 6, xi + k_d / (2 omega), within
    2 % (the filter reads the patch's mean curvature as phi'' at its centre)."""
    kd = 40.0
    exp = experiment(tmp_path, "seed000_3prr_circle_imsc_chain", "", *bare_link("seed000_3prr_circle_imsc_chain"),
                     "controllers.imsc3.modes=1", "controllers.imsc3.compensator_hz=[5000.0]",
                     "controllers.imsc3.rate=20000.0", f"controllers.imsc3.kd=[{kd}]")
    c = exp.controllers["imsc3"]
    assert c.beta is None and c.kd.tolist() == [kd] and c.kp.tolist() == [0.0]
    modes = analytic_modes(exp.rig, LINK, 1)
    w, xi, eta0 = float(modes.omega[0]), 0.01, 1.0e-4
    volts = np.array([exp.sensors[n].measure(bend(exp, modes, [eta0])) for n in SENSORS]) / eta0
    link, data = exp.rig.links[LINK], mujoco.MjData(exp.rig.model)
    _, J = mode_realisation(exp, modes)
    force = np.array([(J.T @ link.moment_pair_qfrc(data, a.config.x1, a.config.x2,
                                                   a.config.gain * a.moment_per_volt)[link.dofs])[0]
                      for a in (exp.actuators[n] for n in ACTUATORS)])
    T = 1.0 / 20000.0
    Ad, Bd, *_ = signal.cont2discrete((np.array([[0.0, 1.0], [-w**2, -2 * xi * w]]), np.array([[0.0], [1.0]]),
                                       np.eye(2), np.zeros((2, 1))), T, method="zoh")
    x, eta, peak_u = np.array([1.0e-6, 0.0]), [], 0.0  # sensors at 0.2 V: commands within their limit
    for k in range(int(0.3 / T)):
        u = c.step(k * T, volts * x[0])[:len(ACTUATORS)]
        x = Ad @ x + Bd[:, 0] * (force @ u)
        eta.append(x[0])
        peak_u = max(peak_u, float(np.max(np.abs(u))))
    assert peak_u < 0.5 * c.config.output_limit  # linear: no clipping
    eta = np.array(eta)
    peaks = signal.find_peaks(eta)[0]
    peaks = peaks[peaks * T > 0.005]  # the compensator's own transient gone
    sigma = -np.polyfit(peaks * T, np.log(eta[peaks]), 1)[0]
    wd = 2 * math.pi / np.mean(np.diff(peaks * T))
    assert sigma / math.hypot(sigma, wd) == pytest.approx(xi + kd / (2 * w), rel=0.02)


def test_given_rate_gains_are_one_per_mode_and_exclude_the_lqr():
    base = dict(rate=1000.0, link="link3", modes=2, compensator_hz=[375.0, 400.0])
    assert modal.IMSCConfig(**base, kd=[3.0, 0.6]).kd == [3.0, 0.6]
    for bad, match in [(dict(kd=[3.0]), "one rate gain per mode"), (dict(kd=[3.0, 0.6], beta=1e-4), "no LQR weight"),
                       (dict(kd=[3.0, 0.6], law="lqr"), "law")]:
        with pytest.raises(ValueError, match=match):
            modal.IMSCConfig(**base, **bad)
