"""Strain and strain-rate feedback: the laws, their sum with the PD on one actuator, and the
root-locus choice of Mohamed 2005's gain."""

import numpy as np
import pytest
from conftest import SCENARIOS

from flexlink import analytic, lti
from flexlink.controllers.strain import StrainFeedback, StrainLoop, StrainRateFeedback, _actuator_column
from flexlink.loop import Experiment

SF = SCENARIOS / "seed004_single_link_strain_feedback_chain.toml"


def damping(pole: complex) -> float:
    return float(lti.modes(pole)[1])


def test_strain_feedback_is_eq_14s_last_term():
    ctl = StrainFeedback("sf", StrainFeedback.Config(rate=1000, inputs=["g"], outputs=["drive"], gain=-0.16))
    assert ctl.step(0.0, np.array([2.5])) == pytest.approx([0.4])


@pytest.mark.parametrize("cutoff", [None, 20.0])
def test_strain_rate_feedback_differentiates_a_ramp(cutoff):
    rate, slope, gain = 1000.0, 3.0, 0.5
    ctl = StrainRateFeedback("srf", StrainRateFeedback.Config(rate=rate, inputs=["g"], outputs=["drive"], gain=gain,
                                                              rate_lowpass_hz=cutoff))
    out = np.array([ctl.step(k / rate, np.array([slope * k / rate])) for k in range(200)])
    k = np.arange(200)
    # backward difference of a ramp: the slope from the second sample on; through the exact
    # first-order hold-equivalent low-pass it approaches the slope as 1 - exp(-2 pi f_c k dt)
    expected = slope * (k >= 1) if cutoff is None else slope * (1 - np.exp(-2 * np.pi * cutoff * np.maximum(k, 0) / rate))
    assert out[:, 1] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert out[:, 0] == pytest.approx(-gain * out[:, 1])
    assert ctl.signal_names() == ["strain_rate"]


def test_the_pd_and_the_strain_law_add_on_the_drive():
    exp = Experiment.from_file(SF)
    result = exp.run(0.05)
    total = result["controllers/hub_pd/drive"] + result["controllers/strain_fb/drive"]
    assert result["actuators/drive"] == pytest.approx(total, rel=1e-12, abs=1e-15)
    assert np.abs(result["controllers/strain_fb/drive"]).max() > 0


@pytest.fixture(scope="module")
def loop():
    exp = Experiment.from_file(SF)
    return exp, StrainLoop.of(exp, "hub_pd", "gauge_045")


def test_the_linear_loop_without_control_has_the_free_hub_beam_modes(loop):
    """Without the PD (kp = kd = 0) and the strain law, the poles are the modes of the beam on
    a free hub (inertia plus the drive's reflected N^2 J_r), Euler-Bernoulli analytic."""
    exp, sf = loop
    spec = exp.scenario.links["beam"]
    hub = spec.root.end()
    _, armature = exp.rig.mount_state("beam")
    built = exp.rig.links["beam"].beam  # with the tip accelerometer's mass: the transfer-matrix solution
    exact = analytic.stepped_hz(built, analytic.Hub(hub.inertia + armature, hub.offset, False), spec.tip.end(), 3)
    poles = np.linalg.eigvals(sf.A)
    hz = np.sort(np.abs(poles[poles.imag > 1e-6])) / (2 * np.pi)
    assert hz[:3] == pytest.approx(exact, rel=5e-3)  # the chain's 20 elements: within 0.5 %
    # the drive acts on the hub alone, through its 50:1 gear
    column = _actuator_column(exp, "drive")
    hub_dof = exp.rig.model.joint("hub").dofadr[0]
    assert column[hub_dof] == pytest.approx(50.0) and np.count_nonzero(column) == 1


def test_the_scenarios_gain_is_the_root_locus_optimum(loop):
    exp, sf = loop
    gain, zeta = sf.root_locus_gain()
    assert exp.controllers["strain_fb"].config.gain == pytest.approx(gain, rel=0.01)
    assert damping(sf.first_mode(gain)) == pytest.approx(zeta)
    assert zeta > damping(sf.first_mode(0.0)) > 0  # the PD alone damps mode 1 little
    for other in (0.8 * gain, 1.25 * gain):
        assert damping(sf.first_mode(other)) < zeta
