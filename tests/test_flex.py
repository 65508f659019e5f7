"""Flexcomp discrete elastic rod: modes against analytic Euler–Bernoulli, convergence, damping,
and statics of a tip load and a moment pair against beam theory."""

import mujoco
import numpy as np
import pytest
from conftest import build

from flexlink import modal
from flexlink.analysis import mode_table


@pytest.fixture(scope="module")
def seed004():
    return build("seed004_clamped_flex")


@pytest.fixture(scope="module")
def lsm():
    return build("seed002_lsm_outer_flex")


@pytest.mark.parametrize("scenario", ["seed004_clamped_flex", "seed003_tube_flex"])
def test_clamped_modes_within_two_percent(scenario):
    r = build(scenario)
    (name,) = r.links
    table = mode_table(r, name, 3)
    assert np.all(np.abs(table["error_pct"]) < 2.0), table["error_pct"]


@pytest.mark.parametrize("link", ["free_hub", "locked_hub"])
def test_lsm_outer_link_with_hub_and_payload_within_one_percent(lsm, link):
    table = mode_table(lsm, link, 3)
    assert np.all(np.abs(table["error_pct"]) < 1.0), table["error_pct"]


def test_convergence_is_second_order():
    """Doubling the element count cuts every mode's error at least 3x (4x for second order)."""
    errors = []
    for n in (10, 20, 40):
        r = build("seed004_clamped_flex", f"links.beam.elements={n}")
        errors.append(np.abs(mode_table(r, "beam", 3)["error_pct"]))
    assert np.all(errors[0] / errors[1] >= 3.0) and np.all(errors[1] / errors[2] >= 3.0), errors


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


def _in_plane_decays(r, name, count):
    """Free decays of the first in-plane modes without gravity: the rod is 3D, and its weight
    couples in-plane bending to torsion (lateral-torsional coupling), which planar theory and
    the damping design leave out."""
    r.model.opt.gravity[:] = 0.0
    modes, bending = r.bending_modes(name)
    dofs = r.system_dofs(name)
    out = []
    for i in bending[:count]:
        period = 1.0 / modes.hz[i]
        out.append(modal.free_decay(r.model, dofs, modes.shapes[:, i], 1e-4, 12 * period, period / 100))
    return modes.hz[bending[:count]], out


def test_requested_damping_realised_by_free_decay():
    """Ten elements keep the run short; the tendon design does not depend on the count."""
    r = build("seed004_clamped_flex", "links.beam.elements=10")
    requested = r.scenario.links["beam"].damping_ratios
    hz, decays = _in_plane_decays(r, "beam", len(requested))
    for f, zeta, d in zip(hz, requested, decays):
        assert abs(d.damping_ratio / zeta - 1) < 0.05, (f, zeta, d)
        assert abs(d.frequency_hz / f - 1) < 1e-3, (f, d)


def test_numerical_damping_below_five_percent_of_smallest_request():
    """Same beam and timestep rule, damping off: what decays is numerical damping."""
    r = build("seed004_clamped_flex", "links.beam.elements=10", "links.beam.damping_ratios=[]")
    smallest = 0.003
    _, decays = _in_plane_decays(r, "beam", 3)
    for d in decays:
        assert abs(d.damping_ratio) < 0.05 * smallest, d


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
