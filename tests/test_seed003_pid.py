"""The tube paper's discrete PID (eq. 2, Table 5) on the collocated MFC 2 pair: the pid kind is eq. 2,
and the scenario's assumed sensor conditioning leaves the sampled loop a 6 dB gain margin."""

import control
import mujoco
import numpy as np
import pytest
from conftest import SCENARIOS
from scipy import signal

from flexlink.loop import Experiment

P, I, D, TS = 5.5, 4.0, 5.0, 1e-4  # Table 5; 10 kS/s


def eq2(kp, ti, td, ts):
    """G_PID(z) = K_p (1 + T_s / T_i / (1 - z^-1) + T_d / T_s (1 - z^-1)) as (b, a) in z^-1."""
    b = kp * (np.array([1.0, -1.0, 0.0]) + np.array([ts / ti, 0.0, 0.0]) + td / ts * np.array([1.0, -2.0, 1.0]))
    return b, np.array([1.0, -1.0, 0.0])


def test_pid_kind_is_eq2_with_table5_gains(tmp_path):
    """Parallel gains P, I, D are eq. 2's K_p = P, T_i = P / I, T_d = D / P: the controller's
    response to an error sequence (zero reference, y = -e) equals scipy's lfilter of eq. 2."""
    exp = Experiment.from_file(SCENARIOS / "seed003_tube_pid_chain.toml", [])
    pid = exp.controllers["pid"]
    pid.reset()
    e = np.random.default_rng(0).normal(size=200)
    e[0] = 0.0  # the controller's first difference starts from its first sample, lfilter's from 0
    u = np.array([pid.step(k * TS, np.array([-ek]))[0] for k, ek in enumerate(e)])
    b, a = eq2(P, P / I, D / P, TS)
    np.testing.assert_allclose(u, signal.lfilter(b, a, e), rtol=1e-9, atol=1e-9)


def loop_radius(exp, factor: float) -> float:
    """Spectral radius of the tube (every other dof held) under the scenario's PID on MFC 2,
    ZOH at 10 kS/s, its gains times ``factor``: linearised rig, actuator and sensor as the loop
    applies and reads them (the sensor's electrical gain included)."""
    rig, dofs = exp.rig, exp.rig.links["tube"].dofs
    lin = rig.linearise("tube")
    n = len(dofs)
    data = mujoco.MjData(rig.model)
    mujoco.mj_forward(rig.model, data)
    qfrc = np.zeros(rig.model.nv)
    exp.actuators["mfc2"].apply(data, 1.0, qfrc)
    sensor = exp.sensors["mfc2"]
    qadr = [rig.model.jnt_qposadr[rig.model.dof_jntid[d]] for d in dofs]
    c = np.zeros(n)
    for k, adr in enumerate(qadr):
        probe = mujoco.MjData(rig.model)
        probe.qpos[adr] = 1e-6
        c[k] = sensor.measure(probe) / 1e-6 * sensor.config.electrical.gain
    Minv = np.linalg.inv(lin.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ lin.K, -Minv @ lin.C]])
    plant = control.c2d(control.ss(A, np.concatenate([np.zeros(n), Minv @ qfrc[dofs]])[:, None],
                                   np.concatenate([c, np.zeros(n)])[None, :], 0), TS, "zoh")
    z = control.tf("z")
    pid = exp.controllers["pid"].config
    law = factor * (pid.kp + pid.ki * TS * z / (z - 1) + pid.kd * (z - 1) / (TS * z))
    closed = control.feedback(plant, control.ss(law), sign=-1)
    poles = np.linalg.eigvals(closed.A)
    return float(np.max(np.abs(poles[np.abs(poles - 1) > 1e-9])))


def test_conditioning_leaves_a_6db_gain_margin():
    """The assumed sensor conditioning (scenario comment) is half the loop's stability limit,
    within 2 %; the failure message gives the value the rule asks for on the model as built."""
    exp = Experiment.from_file(SCENARIOS / "seed003_tube_pid_chain.toml", [])
    assert loop_radius(exp, 1.0) < 1.0
    lo, hi = 1.0, 100.0  # gain factors: stable, unstable
    assert loop_radius(exp, hi) > 1.0
    while hi / lo > 1.001:
        mid = (lo * hi) ** 0.5
        lo, hi = (mid, hi) if loop_radius(exp, mid) < 1.0 else (lo, mid)
    gain = exp.sensors["mfc2"].config.electrical.gain
    assert lo == pytest.approx(2.0, rel=0.02), f"6 dB rule: sensors.mfc2.electrical.gain = {gain * lo / 2:.4g}"
