"""The automatic timestep (a whole fraction of the sample period at 0.9 of semi-implicit Euler's
stability limit) and the damping of the modes above the listed ``damping_ratios``
(stiffness-proportional, continuing from the last listed ratio)."""

import mujoco
import numpy as np
import pytest
from conftest import SCENARIOS, build

from flexlink import modal
from flexlink.loop import Experiment
from flexlink.rig import DT_MARGIN, idle_stages, link_stability_limit, sample_period, stability_limit


def one_step_map(omega, zeta_e, zeta_i, h):
    """Semi-implicit Euler on x'' + 2 (zeta_e + zeta_i) omega x' + omega^2 x = 0, the zeta_i
    part implicit: v+ = (v - h (omega^2 x + 2 zeta_e omega v)) / (1 + 2 zeta_i omega h), x+ = x + h v+."""
    a = 1.0 / (1.0 + 2 * zeta_i * omega * h)
    v_row = a * np.array([-h * omega**2, 1 - 2 * zeta_e * omega * h])
    return np.array([[1.0, 0.0], [0.0, 0.0]]) + np.outer([h, 1.0], v_row)


@pytest.mark.parametrize("zeta_e, zeta_i", [(0.0, 0.0), (0.2, 0.0), (0.0, 0.2), (0.05, 0.3)])
def test_stability_limit_is_where_the_one_step_map_reaches_the_unit_circle(zeta_e, zeta_i):
    """One mode: the map written out by hand, and the closed form omega h = 2 (sqrt(1 + z^2) + z),
    z = zeta_i - zeta_e (|trace| < 1 + det of the map)."""
    omega = 1000.0
    c_e, c_i = 2 * zeta_e * omega, 2 * zeta_i * omega
    h = stability_limit(np.eye(1), np.array([[omega**2]]), np.array([[c_e + c_i]]), np.array([[c_i]]))
    z = zeta_i - zeta_e
    assert h == pytest.approx(2.0 / omega * (np.sqrt(1 + z**2) + z), rel=1e-6)  # radius <= 1 + 1e-6 (rigid modes)
    radius = [max(abs(np.linalg.eigvals(one_step_map(omega, zeta_e, zeta_i, f * h)))) for f in (0.99, 1.01)]
    assert radius[0] <= 1.0 + 1e-12 < radius[1], radius


def test_auto_timestep_is_the_largest_fraction_of_the_sample_period_within_the_margin():
    r = build("seed004_single_link_pd_chain")
    dt, period = r.model.opt.timestep, sample_period(r.scenario)
    assert period == pytest.approx(1e-3)  # PD at 1 kHz, recording at 1 kHz
    n = round(period / dt)
    assert n * dt == pytest.approx(period, rel=1e-12)
    assert dt <= DT_MARGIN * link_stability_limit(r, "beam") < period / (n - 1)
    # the bound holds with the (implicit) stiffness-proportional damping, above 2 / omega_max
    omega = modal.model_modes(modal.linearise(r.model, r.system_dofs("beam"))).omega
    assert dt > DT_MARGIN * 2.0 / omega.max()
    assert not _grows(r.model, dt)


def test_sample_period_is_the_common_divisor_of_the_clocks():
    r = build("seed004_clamped_chain", "simulation.record_rate=400")
    assert sample_period(r.scenario) == pytest.approx(2.5e-3)
    r = build("seed004_single_link_pd_chain", "controllers.hub_pd.rate=300", "simulation.record_rate=1000")
    assert sample_period(r.scenario) == pytest.approx(1.0 / 3000)


def _grows(model, dt, steps=20000):
    model.opt.timestep = dt
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0 + 1e-6 * np.random.default_rng(0).standard_normal(model.nq)
    mujoco.mj_step(model, data, nstep=steps)
    # MuJoCo resets a diverged state and counts the event
    return data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0 or not np.all(np.abs(data.qpos - model.qpos0) < 1e-3)


def test_undamped_chain_is_stable_just_below_the_limit_and_diverges_just_above():
    r = build("seed004_clamped_chain", "links.beam.damping_ratios=[]")
    omega = modal.model_modes(modal.linearise(r.model, r.system_dofs("beam"))).omega
    limit = 2.0 / omega.max()
    assert r.model.opt.timestep <= DT_MARGIN * limit
    assert not _grows(r.model, 0.97 * limit)
    assert _grows(r.model, 1.03 * limit)


def test_listed_ratios_exact_and_higher_modes_stiffness_proportional():
    """Linearised: modes 1-3 carry the requested ratios, modes above zeta_3 omega_i / omega_3
    plus the top-mode hinge damper's d phi_ij^2 / (2 omega_i), which makes the top mode about
    critical and leaves the modes that resolve the beam (at 20 elements, 4-6) within 1 %."""
    r = build("seed004_clamped_chain")
    modes, bending = r.bending_modes("beam")
    zeta, omega = modes.damping_ratio[bending], modes.omega[bending]
    requested = np.array(r.scenario.links["beam"].damping_ratios)
    assert np.allclose(zeta[:3], requested, rtol=1e-6)
    proportional = requested[-1] * omega[3:] / omega[2]
    assert np.all(zeta[3:] >= proportional * (1 - 1e-6))
    assert np.allclose(zeta[3:6], proportional[:3], rtol=1e-2)
    assert zeta[-1] == pytest.approx(1.0, abs=0.25)


def test_unlisted_modes_decay_at_the_stiffness_proportional_rate():
    """Free decay of modes 4 and 6 (listed: 1-3) at the auto timestep."""
    r = build("seed004_clamped_chain")
    modes, bending = r.bending_modes("beam")
    zeta_3 = r.scenario.links["beam"].damping_ratios[-1]
    for i in (3, 5):
        k = bending[i]
        period = 1.0 / modes.hz[k]
        found = modal.free_decay(r.model, r.system_dofs("beam"), modes.shapes[:, k], 1e-5, 12 * period, period / 100)
        expected = zeta_3 * modes.omega[k] / modes.omega[bending[2]]
        assert abs(found.damping_ratio / expected - 1) < 0.05, (i + 1, found, expected)


def test_free_hub_rigid_mode_stays_undamped():
    """Neither the stiffness-proportional part nor the modal tendons damp a free hub's rotation."""
    r = build("seed002_lsm_outer_chain")
    modes = modal.model_modes(r.linearise("free_hub"))
    rigid = modes.omega < 1e-6 * modes.omega.max()
    assert rigid.sum() == 1
    shape = modes.shapes[:, rigid][:, 0]
    assert abs(shape @ modes.lin.C @ shape) < 1e-9 * np.abs(modes.lin.C).max()


@pytest.mark.parametrize("scenario, skipped", [
    ("seed004_clamped_chain", mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT),
    ("seed004_single_link_pd_chain", mujoco.mjtDisableBit.mjDSBL_CONTACT),  # the drive's friction is a constraint
])
def test_idle_stages_are_skipped_without_changing_a_bit(scenario, skipped):
    exp = Experiment.from_file(SCENARIOS / f"{scenario}.toml")
    assert exp.rig.model.opt.disableflags == skipped
    a = exp.run(duration=0.2)
    exp.rig.model.opt.disableflags = 0
    b = exp.run(duration=0.2)
    assert all(np.array_equal(a[k], b[k]) for k in a.keys())
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel)


def test_a_model_that_can_touch_keeps_collision_and_constraints():
    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="1"/><body><freejoint/>'
                                       '<geom size="0.1" pos="0 0 2"/></body></worldbody></mujoco>')
    assert idle_stages(m) == 0


def test_damped_coarse_chain_is_stable_just_below_its_exact_limit_and_diverges_just_above():
    """7 elements with the top-mode hinge damper (which couples the modes): the bisected limit
    of the one-step map is the one MuJoCo shows, and it lets the chain step at 1 ms."""
    r = build("seed004_clamped_chain", "links.beam.elements=7")
    limit = link_stability_limit(r, "beam")
    assert r.model.opt.timestep == pytest.approx(1e-3) and 1e-3 <= DT_MARGIN * limit
    assert not _grows(r.model, 0.97 * limit)
    assert _grows(r.model, 1.03 * limit)


@pytest.mark.parametrize("overrides", [
    ("links.beam.elements=7",),
    ("links.beam.elements=20",),
    # stiff and coarse: the top mode far above the listed ones, the hinge damper capped
    ('links.beam.root={ kind = "hub", inertia = 0.01 }', "links.beam.material.young=209e13", "links.beam.elements=4"),
])
def test_the_dampers_together_are_passive_and_the_listed_ratios_exact(overrides):
    """The linearised damping matrix (hinge dampers, tendons) is positive semidefinite: the
    dampers never feed energy in, whatever the modes do together."""
    r = build("seed004_clamped_chain", *overrides)
    lin = modal.linearise(r.model, r.system_dofs("beam"))
    # at the cap it is singular; finite differences (eps 1e-7) leave ~1e-9 of the entries
    assert np.linalg.eigvalsh(lin.C)[0] >= -1e-8 * np.abs(lin.C).max()
    modes, bending = r.bending_modes("beam")
    assert np.allclose(modes.damping_ratio[bending[:3]], r.scenario.links["beam"].damping_ratios, rtol=1e-6)
