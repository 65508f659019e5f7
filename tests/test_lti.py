"""flexlink.lti: the rig as an LTI system, checked against a hand-built two-mode chain, the
model's own modes, textbook systems and MuJoCo simulations of a small sine."""

import json
import subprocess
import sys
from pathlib import Path

import control
import mujoco
import numpy as np
import pytest
from conftest import SCENARIOS, experiment

from flexlink import analysis, lti
from flexlink.loop import Experiment


# a torque at the clamped Mohamed 2005 beam's first hinge and its tip deflection
BENCH = """
[actuators.torque]
kind = "joint_force"
joint = "beam_hinge0"

[sensors.tip]
kind = "tip_position"
link = "beam"
"""


@pytest.fixture(scope="module")
def seed001():
    return Experiment.from_file(SCENARIOS / "seed001_single_link_pid_chain.toml")


@pytest.fixture(scope="module")
def seed001_lti(seed001):
    return lti.linearize(seed001, ["motor", "pzt"], ["hub_angle", "tip", "pvdf"])


def test_two_element_chain_matches_hand_built_mass_and_stiffness(tmp_path):
    """Two rigid elements (a full piece [l/2, 3l/2] and a half piece [3l/2, 2l] on hinges at
    l/2 and 3l/2, stiffness EI/l): linearised Lagrange equations by hand, a joint torque at the
    first hinge and the tip deflection w(L) = 1.5 l q1 + 0.5 l q2."""
    exp = experiment(tmp_path, "seed004_clamped_chain", BENCH, "links.beam.elements=2", "links.beam.damping_ratios=[]",
                     "links.beam.clamp_closure=false")  # uniform hinges, as built by hand here
    sys = lti.linearize(exp, ["torque"], ["tip"])
    beam = exp.rig.links["beam"].beam
    l = beam.length / 2
    m1, m2 = beam.mu * l, beam.mu * l / 2
    i1, i2 = m1 * l**2 / 12, m2 * (l / 2) ** 2 / 12
    M = np.array([[i1 + m1 * (l / 2) ** 2 + i2 + m2 * (5 * l / 4) ** 2, i2 + m2 * (5 * l / 4) * (l / 4)],
                  [i2 + m2 * (5 * l / 4) * (l / 4), i2 + m2 * (l / 4) ** 2]])
    K = np.eye(2) * beam.EI / l
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), np.zeros((2, 2))]])
    B = np.concatenate([np.zeros(2), np.linalg.solve(M, [1.0, 0.0])])[:, None]
    C = np.array([[1.5 * l, 0.5 * l, 0.0, 0.0]])
    np.testing.assert_allclose(sys.A, A, rtol=1e-6, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(sys.B, B, rtol=1e-6, atol=1e-9 * np.abs(B).max())
    np.testing.assert_allclose(sys.C, C, rtol=1e-6, atol=1e-9)
    assert sys.input_labels == ["torque"] and sys.output_labels == ["tip"]


def test_seed001_poles_match_flexlink_modes_and_the_analytic_beam(seed001, seed001_lti):
    """Motor torque and PZT to hub angle, tip and PVDF: the elastic poles are the modes
    ``flexlink modes`` reports (0.1 %), hence also the analytic hub-beam-payload ones."""
    table = analysis.mode_table(seed001.rig, "beam", 3)
    s = lti.summary(seed001_lti)
    poles = np.array(s["poles_hz"])
    zeta = np.array(s["damping"])
    elastic = poles[(poles > 1.0) & (np.abs(zeta) < 0.5)][:3]  # the 58 Hz current loop and the
    for model_hz, exact_hz, f in zip(table.model_hz, table.analytic_hz, elastic):  # PVDF high pass are real
        assert f == pytest.approx(model_hz, rel=1e-3)
        assert f == pytest.approx(exact_hz, rel=1e-3)
    assert zeta[(poles > 1.0) & (np.abs(zeta) < 0.5)][:2] == pytest.approx([0.01, 0.01], rel=1e-3)
    # the real poles: the current loop at 58 Hz and the follower's high pass 1 / (2 pi R C)
    real = poles[np.isclose(zeta, 1.0)]
    assert any(np.isclose(real, 58.0, rtol=1e-6))
    assert any(np.isclose(real, 1 / (2 * np.pi * 10e6 * 3.1e-9), rtol=1e-6))
    assert s["dc_gain"][0][0] == "inf"  # torque integrates twice into the hub angle


def _sine_response(exp, sys, actuator, amplitude, hz, channels, settle=0.3, periods=2):
    """MuJoCo from the linear model's steady-state initial condition for u = U sin(wt), the
    command evaluated at each physics step's midpoint; each channel's transducer through its
    realised electrical chain at 3 kHz, fitted by a + b cos + c sin over whole periods after
    ``settle`` s (the high pass starts at rest). Returns the measured complex gains."""
    m = exp.rig.model
    d = mujoco.MjData(m)
    w = 2 * np.pi * hz
    nv = m.nv
    j = sys.input_labels.index(actuator)
    n_plant = 2 * nv + m.na
    X = np.linalg.solve(1j * w * np.eye(sys.nstates) - sys.A, sys.B[:, j])[:n_plant]
    x0 = amplitude * X.imag
    d.qpos[:] = m.qpos0
    mujoco.mj_integratePos(m, d.qpos, x0[:nv], 1.0)
    d.qvel[:] = x0[nv : 2 * nv]
    d.act[:] = x0[2 * nv :]
    act = exp.actuators[actuator]
    sensors = [lti.channel(exp, c) for c in channels]
    dt = m.opt.timestep
    stride = int(round(1 / (3000 * dt)))
    chains = [s.chain_config().realise(1.0 / (stride * dt), np.random.default_rng(0)) for s, _ in sensors]
    total = int(round((settle + periods / hz) / dt))
    t_s, y_s = [], []
    qfrc = np.zeros(nv)
    for k in range(total + 1):
        if k % stride == 0:
            mujoco.mj_forward(m, d)
            t_s.append(k * dt)
            y_s.append([ch(float(np.atleast_1d(s.measure_linear(d))[i])) for ch, (s, i) in zip(chains, sensors)])
        qfrc[:] = 0.0
        act.apply(d, amplitude * np.sin(w * (k + 0.5) * dt), qfrc)
        d.qfrc_applied[:] = qfrc
        mujoco.mj_step(m, d)
    t, y = np.array(t_s), np.array(y_s)
    keep = t >= total * dt - periods / hz - 1e-12
    basis = np.column_stack([np.ones(keep.sum()), np.cos(w * t[keep]), np.sin(w * t[keep])])
    coef = np.linalg.lstsq(basis, y[keep], rcond=None)[0]
    return (coef[2] + 1j * coef[1]) / amplitude


@pytest.mark.parametrize("actuator,amplitude", [("motor", 0.05), ("pzt", 1.0)])
def test_seed001_frequency_response_matches_a_simulated_small_sine(seed001, seed001_lti, actuator, amplitude):
    """Below mode 1 (4.11 Hz), between modes 1 and 2 (13.6 Hz) and above mode 2: 2 % in
    magnitude, 3 deg in phase, for the hub angle (encoder counts left out), tip and PVDF."""
    channels = ["hub_angle", "tip", "pvdf"]
    for hz in (2.0, 8.0, 20.0):
        measured = _sine_response(seed001, seed001_lti, actuator, amplitude, hz, channels)
        model = seed001_lti(2j * np.pi * hz)[:, seed001_lti.input_labels.index(actuator)]
        for name, g_sim, g_lin in zip(channels, measured, model):
            assert abs(g_sim) == pytest.approx(abs(g_lin), rel=0.02), (name, hz)
            phase = np.degrees(np.angle(g_sim / g_lin))
            assert abs(phase) < 3.0, (name, hz, phase)


def test_output_chain_gain_and_filters_are_the_analogue_prototypes():
    from flexlink.instruments.electrical import ElectricalChain

    chain = ElectricalChain(gain=3.0, highpass_hz=1.0, lowpass_hz=100.0)
    tf = lti.output_filter(chain)
    for hz in (0.1, 1.0, 30.0, 100.0):
        s = 2j * np.pi * hz
        expected = 3.0 * s / (s + 2 * np.pi) * (2 * np.pi * 100) / (s + 2 * np.pi * 100)
        assert complex(tf(s)) == pytest.approx(expected, rel=1e-12)


def test_summary_of_textbook_systems():
    """A rigid body plus one mode, 1/(J s^2) + r / (s^2 + 2 zeta w s + w^2): poles, damping,
    DC gains (inf through the integrator, r / w^2 for the mode alone)."""
    w, zeta, r = 2 * np.pi * 5.0, 0.02, 3.0
    mode = control.tf([r], [1, 2 * zeta * w, w**2])
    rigid = control.tf([1.0], [2.0, 0.0, 0.0])
    sys = control.ss(control.append(control.ss(mode), control.ss(rigid + mode)))
    s = lti.summary(sys)
    assert s["poles_hz"][-2:] == pytest.approx([5.0, 5.0])
    assert s["damping"][-1] == pytest.approx(zeta)
    assert s["dc_gain"][0][0] == pytest.approx(r / w**2)
    assert s["dc_gain"][1][1] == "inf"


def test_discretize_is_the_zero_order_hold_of_a_double_integrator():
    """x'' = u held over T: A_d = [[1, T], [0, 1]], B_d = [T^2 / 2, T]."""
    T = 0.01
    d = lti.discretize(control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], 0), 1 / T)
    np.testing.assert_allclose(d.A, [[1, T], [0, 1]], atol=1e-15)
    np.testing.assert_allclose(d.B, [[T**2 / 2], [T]], atol=1e-15)
    assert d.dt == pytest.approx(T)


def test_reduce_keeps_the_dominant_mode_of_a_two_mode_system():
    """Modes at 1 Hz (residue 1) and 30 Hz (residue 1e-3), 2 % damping: balanced truncation to
    2 states keeps the 1 Hz pole and its DC gain within 0.2 %; below the rigid part it refuses."""
    w1, w2 = 2 * np.pi, 2 * np.pi * 30
    g = control.tf([1.0], [1, 0.04 * w1, w1**2]) + control.tf([1e-3], [1, 0.04 * w2, w2**2])
    red = lti.reduce(control.ss(g), 2)
    assert lti.summary(red)["poles_hz"] == pytest.approx([1.0], rel=2e-3)
    assert lti.summary(red)["dc_gain"][0][0] == pytest.approx(1 / w1**2 + 1e-3 / w2**2, rel=2e-3)
    with pytest.raises(lti.LinearizationError, match="order 1"):
        lti.reduce(control.ss(control.tf([1.0], [1.0, 0.0, 0.0]) + g), 1)


def test_bad_names_are_one_line_errors(seed001):
    with pytest.raises(lti.LinearizationError, match="no actuator 'nope'"):
        lti.linearize(seed001, ["nope"], ["tip"])
    with pytest.raises(lti.LinearizationError, match="no sensor channel 'nope'"):
        lti.linearize(seed001, ["motor"], ["nope"])
    with pytest.raises(lti.LinearizationError, match="no joint 'nope'"):
        lti.linearize(seed001, ["motor"], ["tip"], state={"nope": 0.1})


def test_cli_lti_json_plot_and_errors(tmp_path):
    """``flexlink lti``: the JSON keys, a Bode PNG, and one-line errors that leave no plot."""
    exe = str(Path(sys.executable).with_name("flexlink"))
    scenario = SCENARIOS / "seed004_clamped_chain.toml"
    extra = tmp_path / "bench.toml"
    extra.write_text(scenario.read_text() + BENCH)
    plot = tmp_path / "bode.png"
    out = subprocess.run([exe, "lti", str(extra), "--inputs", "torque", "--outputs", "tip", "--json",
                          "--plot", str(plot)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    exact = analysis.analytic_modes(Experiment.from_file(extra).rig, "beam", 3).hz
    assert report["poles_hz"][:3] == pytest.approx(exact, rel=5e-3)  # the clamped-free beam
    assert report["damping"][:3] == pytest.approx([0.005, 0.0036, 0.003], rel=1e-3)
    assert len(report["dc_gain"]) == 1 and report["dc_gain"][0][0] > 0
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = tmp_path / "bad.png"
    out = subprocess.run([exe, "lti", str(extra), "--inputs", "torque", "--outputs", "nope", "--plot", str(bad)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "no sensor channel 'nope'" in out.stderr and not bad.exists()


def test_operating_point_equals_building_the_arm_there():
    """The two-link LSM linearised at elbow = -20 deg from its 90 deg start has the modes of the
    arm built at 70 deg and linearised at qpos0 (the configuration changes the coupled mass
    matrix: the elastic modes shift from those at 90 deg)."""
    name = SCENARIOS / "seed002_lsm_two_link_pd_chain.toml"
    shifted = lti.linearize(Experiment.from_file(name), ["elbow_drive"], ["gauge_127"], state={"elbow": np.radians(-20)})
    built = lti.linearize(Experiment.from_file(name, ["arm.elbow_deg=70"]), ["elbow_drive"], ["gauge_127"])
    at_90 = lti.linearize(Experiment.from_file(name), ["elbow_drive"], ["gauge_127"])

    def elastic(sys):
        s = lti.summary(sys)
        return np.array([f for f, z in zip(s["poles_hz"], s["damping"]) if f > 1.0 and z < 0.5][:3])

    np.testing.assert_allclose(elastic(shifted), elastic(built), rtol=1e-6)
    assert np.abs(elastic(at_90) / elastic(built) - 1).max() > 1e-4


# ---- the one linearisation and the one poles-to-modes map ---------------------------------
OSCILLATOR = """<mujoco><option gravity="0 0 0" timestep="1e-3"/><worldbody><body>
<joint name="hinge" type="hinge" stiffness="{k}" damping="{c}" frictionloss="5" springref="0"/>
<inertial pos="0 0 0" mass="1" diaginertia="{inertia} {inertia} {inertia}"/>
</body></worldbody></mujoco>"""


def test_differentiate_gives_the_oscillators_stiffness_and_damping():
    """A hinge with stiffness k, damping c and rotary inertia I: I q'' = -k q - c q', so
    dq''/d[q, q'] = [-k / I, -c / I]; its Coulomb friction is switched off while differentiating
    (with it, q'' at rest is not differentiable)."""
    k, c, inertia = 3.0, 0.2, 0.05
    model = mujoco.MjModel.from_xml_string(OSCILLATOR.format(k=k, c=c, inertia=inertia))
    J, _ = lti.differentiate(model, lambda d: d.qacc, 1e-6, [0])
    np.testing.assert_allclose(J, [[-k / inertia, -c / inertia]], rtol=1e-6)
    assert model.opt.disableflags == 0  # the flags are given back


def test_the_modal_tools_strain_feedback_and_lti_linearise_through_one_door(monkeypatch, seed001):
    """modal.linearise, the strain loop's sensor rows and lti.jacobians all call
    lti.differentiate, each with its own finite-difference step."""
    from flexlink import modal
    from flexlink.controllers import strain

    steps = []
    door = lti.differentiate
    monkeypatch.setattr(lti, "differentiate", lambda *a, **k: steps.append(a[2]) or door(*a, **k))
    modal.linearise(seed001.rig.model, seed001.rig.links["beam"].dofs)
    strain._sensor_row(seed001, "tip", seed001.rig.links["beam"].dofs)
    lti.linearize(seed001, ["pzt"], ["tip"])
    assert steps == [1e-7, strain.LINEAR_STEP, lti.STEP]


@pytest.mark.parametrize("zeta", [0.0, 0.02, 0.5, 0.999])
def test_modes_of_the_poles_of_a_second_order_system(zeta):
    """s^2 + 2 zeta w s + w^2 has the poles -zeta w +- j w sqrt(1 - zeta^2): natural frequency
    w / 2 pi and damping ratio zeta, for the continuous poles and for z = exp(s T) mapped back."""
    w, dt = 2 * np.pi * 12.5, 1e-3
    poles = np.roots([1.0, 2 * zeta * w, w * w])
    for p, t in ((poles, None), (np.exp(poles * dt), dt)):
        hz, damping = lti.modes(p, t)
        np.testing.assert_allclose(hz, [12.5, 12.5], rtol=1e-12)
        np.testing.assert_allclose(damping, [zeta, zeta], atol=1e-12)
    hz, damping = lti.modes(poles[0])  # one pole
    assert float(hz) == pytest.approx(12.5, rel=1e-12) and float(damping) == pytest.approx(zeta, abs=1e-12)
    assert lti.modes(0.0)[1] == 1.0 and lti.modes(-3.0)[1] == 1.0  # real poles: no oscillation
