"""Flexcomp discrete elastic rod: the payload's inertia, and statics of a tip load and a moment
pair against beam theory (modes and damping: tests/test_modes.py)."""

import mujoco
import numpy as np
import pytest
from conftest import build



@pytest.fixture(scope="module")
def seed004():
    return build("seed004_clamped_flex")


@pytest.fixture(scope="module")
def lsm():
    return build("seed002_lsm_outer_flex")


def test_payload_rotary_inertia_about_the_hub_axis(lsm):
    """The free hub's diagonal mass is the bench's inertia about the axis: hub, beam
    (mu int (a_h + x)^2 dx) and payload (m_t (a_h + L + a_t)^2 + I_t - m_t a_t^2)."""
    spec = lsm.scenario.links["free_hub"]
    L, mu, a = spec.length, lsm.links["free_hub"].beam.mu, spec.root.offset
    tip = spec.tip
    expected = (spec.root.inertia + mu * ((a + L) ** 3 - a**3) / 3
                + tip.mass * (a + L + tip.offset) ** 2 + tip.inertia - tip.mass * tip.offset**2)
    d = mujoco.MjData(lsm.model)
    mujoco.mj_forward(lsm.model, d)
    hub = lsm.model.joint("free_hub_hub_joint").dofadr[0]
    full = np.zeros((lsm.model.nv, lsm.model.nv))
    mujoco.mj_fullM(lsm.model, d, full)
    assert full[hub, hub] == pytest.approx(expected, rel=1e-3)


def _static(r, name, qfrc):
    """Static equilibrium of the linearised bench under the generalised force qfrc."""
    lin = r.linearise(name)
    model = r.model
    data = mujoco.MjData(model)
    data.qpos[model.jnt_qposadr[model.dof_jntid[lin.dofs]]] += np.linalg.solve(lin.K, qfrc[lin.dofs])
    mujoco.mj_forward(model, data)
    return data


def test_static_tip_load_matches_cantilever_theory(seed004):
    """Transverse tip force P: curvature P (L - x) / EI and tip deflection P L^3 / (3 EI)."""
    link = seed004.links["beam"]
    L, EI = link.beam.length, link.beam.EI
    P = 3 * EI * 1e-3 * L / L**3  # tip deflection L / 1000
    model = seed004.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tip = model.body(f"{link.rod}_{link.elements + 1}").id
    qfrc = np.zeros(model.nv)
    force = P * data.xmat[link.root_id].reshape(3, 3)[:, 1]
    mujoco.mj_applyFT(model, data, force, np.zeros(3), data.xpos[tip], tip, qfrc)
    data = _static(seed004, "beam", qfrc)
    x = np.array([0.0, 0.15, 0.4, 0.65, 0.9]) * L
    np.testing.assert_allclose(link.curvature(data, x), P * (L - x) / EI, rtol=0.03)
    assert link.deflection(data, L)[0] == pytest.approx(P * L**3 / (3 * EI), rel=0.02)
    assert link.slope(data, L)[0] == pytest.approx(P * L**2 / (2 * EI), rel=0.02)


def test_static_moment_pair_matches_beam_theory(seed004):
    """A moment pair M over [x1, x2] bends only [x1, x2], with curvature M / EI: tip slope
    M (x2 - x1) / EI and tip deflection M (x2 - x1) (L - (x1 + x2) / 2) / EI."""
    link = seed004.links["beam"]
    L, EI = link.beam.length, link.beam.EI
    x1, x2 = 0.2 * L, 0.6 * L
    M = 1e-3 * EI / (x2 - x1)  # tip slope 1 mrad
    data = mujoco.MjData(seed004.model)
    mujoco.mj_forward(seed004.model, data)
    data = _static(seed004, "beam", link.moment_pair_qfrc(data, x1, x2, M))
    assert link.slope(data, L)[0] == pytest.approx(M * (x2 - x1) / EI, rel=0.02)
    assert link.deflection(data, L)[0] == pytest.approx(M * (x2 - x1) * (L - (x1 + x2) / 2) / EI, rel=0.02)
    assert link.curvature(data, 0.4 * L)[0] == pytest.approx(M / EI, rel=0.02)
    np.testing.assert_allclose(link.curvature(data, np.array([0.05, 0.9]) * L), 0.0, atol=1e-3 * M / EI)


def test_moment_pair_reaching_the_payload(lsm):
    """Locked hub, pair over [x1, L]: the payload turns by M (L - x1) / D and the tip deflects
    M (L - x1)^2 / (2 D) (statics do not see the payload's mass)."""
    link = lsm.links["locked_hub"]
    L, D = link.beam.length, link.beam.EI
    x1 = 0.5 * L
    M = 1e-3 * D / (L - x1)
    data = mujoco.MjData(lsm.model)
    mujoco.mj_forward(lsm.model, data)
    data = _static(lsm, "locked_hub", link.moment_pair_qfrc(data, x1, L, M))
    turn = data.qpos[lsm.model.joint(f"{link.name}_payload_rz").qposadr[0]]
    assert turn == pytest.approx(M * (L - x1) / D, rel=0.02)
    assert link.slope(data, L)[0] == pytest.approx(M * (L - x1) / D, rel=0.02)
    assert link.deflection(data, L)[0] == pytest.approx(M * (L - x1) ** 2 / (2 * D), rel=0.02)


def test_moment_pair_exerts_no_torque_on_a_free_hub(lsm):
    """The pair is internal to the link: it does no work on a rigid rotation of the bench, in
    the reference and in a randomly deformed (3D) configuration."""
    link = lsm.links["free_hub"]
    hub = lsm.model.joint("free_hub_hub_joint").dofadr[0]
    data = mujoco.MjData(lsm.model)
    for deform in (0.0, 1e-3):
        qadr = lsm.model.jnt_qposadr[lsm.model.dof_jntid[link.dofs]]
        data.qpos[qadr] = deform * np.random.default_rng(0).standard_normal(len(qadr))
        mujoco.mj_forward(lsm.model, data)
        qfrc = link.moment_pair_qfrc(data, 0.3 * link.beam.length, link.beam.length, 1.0)
        assert abs(qfrc[hub]) < 1e-9 * np.abs(qfrc).max(), deform
