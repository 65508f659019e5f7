"""Arms: every arm in both discretizations against the analytic modes of the case its links
declare, the 3-PRR's loop closures and inverse kinematics, the LSM's one-link configuration
beside the paper's Table 3, and Mohamed 2005's hub held by its gear friction."""

import math

import mujoco
import numpy as np
import pytest
from conftest import SCENARIOS, build, load

from flexlink import modal, rig
from flexlink.analysis import mode_table
from flexlink.loop import Experiment
from flexlink.scenario import ScenarioError

# scenario, link, mount joints: one scenario per arm kind; each declared case is exact there
ARMS = [
    ("seed004_single_link_pd_chain", "beam", ["hub"]),
    ("seed001_single_link_pid_chain", "beam", ["hub"]),
    ("seed002_lsm_two_link_pd_chain", "outer", ["shoulder", "elbow"]),
    ("seed000_3prr_circle_chain", "link1", ["revolute1"]),
    ("seed003_tube_chirp_chain", "tube", []),
]
# first two modes against the analytic ones: the discretizations' own accuracy (tests of chain
# and flex), 10 elements for the 3-PRR's chain
TOLERANCE_PCT = {"chain": 0.5, "flex": 2.0}
PRR = "seed000_3prr_circle_chain"
PRR_LINKS = ("link1", "link2", "link3")


PATCHES = ("pzt_patch", "pzt_actuator", "pvdf_modal")


def flex(scenario: str) -> list[str]:
    """Overrides that turn every link of a scenario into a flex rod (default elements). A flex
    rod has one EI, so its bonded patches leave their mass and stiffness out (``mass = false``);
    accelerometers stay, as point masses."""
    s = load(scenario)
    patches = [f"{section}.{name}.mass=false" for section in ("sensors", "actuators")
               for name, c in getattr(s, section).items() if c.kind in PATCHES]
    return [f"links.{n}.discretization=flex" for n in s.links] + [f"links.{n}.elements=24" for n in s.links] + patches


@pytest.mark.parametrize("discretization", ["chain", "flex"])
@pytest.mark.parametrize("scenario, link, joints", ARMS)
def test_arm_places_the_link_on_its_mount(scenario, link, joints, discretization):
    """The root sits on the mount at the root offset, the modal system takes the mount joints,
    and the first two modes match the analytic ones of the declared root and tip."""
    r = build(scenario, *(flex(scenario) if discretization == "flex" else []))
    spec = r.scenario.links[link]
    m, d = r.model, mujoco.MjData(r.model)
    mujoco.mj_kinematics(m, d)
    root = m.body(r.links[link].root_body).id
    mount = m.body(spec.mount).id
    assert m.body_parentid[root] == mount
    offset = spec.root.offset if spec.root.kind == "hub" else 0.0
    local = d.xmat[mount].reshape(3, 3).T @ (d.xpos[root] - d.xpos[mount])
    np.testing.assert_allclose(local, [offset, 0.0, 0.0], atol=1e-12)
    assert r.mount_joints[link] == joints
    table = mode_table(r, link, 2)
    assert np.all(np.abs(table.error_pct) < TOLERANCE_PCT[discretization]), table


@pytest.mark.parametrize("discretization", ["chain", "flex"])
def test_pinned_tip_on_the_bench_is_the_pinned_pinned_beam(discretization):
    """A bench link pinned at both ends (the connect constraint at the tip): the first two
    modes of the pinned-pinned beam, f_k = k^2 pi / (2 L^2) sqrt(EI / mu)."""
    r = build("seed004_clamped_chain", 'links.beam.root={kind="pinned"}', 'links.beam.tip={kind="pinned"}',
              f"links.beam.discretization={discretization}", "links.beam.elements=24")
    beam = r.links["beam"].beam
    exact = np.array([1, 4]) * math.pi / (2 * beam.length**2) * math.sqrt(beam.EI / beam.mu)
    modes, bending = r.bending_modes("beam")
    np.testing.assert_allclose(modes.hz[bending[:2]], exact, rtol=TOLERANCE_PCT[discretization] / 100)


# ---- 3-PRR ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def prr():
    return build(PRR)


def _pin_residuals(model, data, pins) -> np.ndarray:
    return np.array([np.linalg.norm(data.site_xpos[model.site(a).id] - data.site_xpos[model.site(b).id])
                     for a, b in pins])


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (-0.03, 0.03, 0.0), (-0.06, 0.0, 0.0), (0.01, -0.02, 0.1)])
def test_prr_inverse_kinematics_closes_the_loops(prr, pose):
    """Sliders at the closed-form IK of a platform pose, the revolutes turned to aim each
    straight link at its platform joint: every pin closes (geometry, no dynamics)."""
    m, geo = prr.model, prr.arm.geometry
    d = mujoco.MjData(m)
    p, phi = np.array(pose[:2]), pose[2]
    s = geo.sliders(p, phi)
    C = geo.joints(p, phi)
    d.qpos[:] = m.qpos0
    for i in range(3):
        A, A0 = geo.guide_points[i] + s[i] * geo.guide_dirs[i], geo.guide_points[i] + geo.home[i] * geo.guide_dirs[i]
        C0 = geo.joints((0.0, 0.0), 0.0)[i]
        d.qpos[m.joint(f"slider{i + 1}").qposadr[0]] = s[i] - geo.home[i]
        turn = math.atan2(*(C[i] - A)[::-1]) - math.atan2(*(C0 - A0)[::-1])
        d.qpos[m.joint(f"revolute{i + 1}").qposadr[0]] = turn
    for name, value in zip(("platform_x", "platform_y", "platform_rz"), (*p, phi)):
        d.qpos[m.joint(name).qposadr[0]] = value
    mujoco.mj_kinematics(m, d)
    assert np.all(_pin_residuals(m, d, prr.arm.pins) < 1e-12)


def test_prr_link_modes_near_the_seed_frequencies(prr):
    """The 3-PRR paper's section 6: 75 Hz and 235 Hz; our chosen link, in the assembled mechanism with
    the sliders held, within 10 %."""
    for link in PRR_LINKS:
        modes, bending = prr.bending_modes(link)
        f1, f2 = modes.hz[bending[:2]]
        print(f"{link}: {f1:.2f} Hz, {f2:.2f} Hz (the 3-PRR paper: 75, 235 Hz)")
        assert abs(f1 / 75.0 - 1) < 0.10 and abs(f2 / 235.0 - 1) < 0.10


def _held_dynamics_hz(model, held: list[str], count: int) -> np.ndarray:
    """Lowest damped natural frequencies of the linearised dynamics with the joints ``held``
    fixed, MuJoCo's soft constraints as they act (no symmetrisation, no projection):
    M x_tt = F(x, x_t) on the other dofs, F = M qacc by central differences."""
    held_dofs = {model.joint(j).dofadr[0] for j in held}
    dofs = np.array([k for k in range(model.nv) if k not in held_dofs])
    qadr = model.jnt_qposadr[model.dof_jntid[dofs]]
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    n, eps = len(dofs), 1e-7
    blocks = []
    for array, index in (("qpos", qadr), ("qvel", dofs)):
        D = np.zeros((n, n))
        for k in range(n):
            acc = []
            for sign in (1.0, -1.0):
                data.qpos[:], data.qvel[:] = model.qpos0, 0.0
                getattr(data, array)[index[k]] += sign * eps
                mujoco.mj_forward(model, data)
                acc.append(data.qacc.copy())
            D[:, k] = full[dofs] @ (acc[0] - acc[1]) / (2 * eps)
        blocks.append(np.linalg.solve(full[np.ix_(dofs, dofs)], D))
    A = np.block([[np.zeros((n, n)), np.eye(n)], blocks])
    s = np.linalg.eigvals(A)
    s = s[(s.imag > 1.0) & (-s.real < 0.5 * np.abs(s))]  # oscillatory modes
    return np.sort(np.abs(s))[:count] / (2 * math.pi)


def test_prr_pins_are_stiff_enough_not_to_change_the_link_modes(prr):
    """The whole mechanism, sliders held, soft pins as simulated: halving the constraint time
    constant moves the first two link frequencies (each three-fold, one per link) by < 1 %,
    and they are the per-link modes of ``rig.bending_modes``, where the pins are exact."""
    held = ["slider1", "slider2", "slider3"]
    tc = prr.arm.config.constraint_timeconst
    soft = _held_dynamics_hz(prr.model, held, 6)
    stiffer = _held_dynamics_hz(build(PRR, f"arm.constraint_timeconst={tc / 2}").model, held, 6)
    print("link modes, soft pins:", soft.round(3), "tc / 2:", stiffer.round(3))
    assert np.all(np.abs(stiffer / soft - 1) < 0.01)
    modes, bending = prr.bending_modes("link1")
    np.testing.assert_allclose(soft, np.repeat(modes.hz[bending[:2]], 3), rtol=0.01)


def test_prr_circle_keeps_the_loops_closed_within_the_slider_limits():
    """The 3-PRR paper: a 30 mm circle with the sliders at most 0.1 m/s and 50 m/s^2. The references
    keep the limits, and over the start of the circle (the acceleration step included) the
    pins stay closed within 1 um."""
    exp = Experiment.from_file(SCENARIOS / f"{PRR}.toml")
    ctrl = exp.controllers["sliders"]
    h = 1e-5
    t = np.arange(0.0, 0.2, h)
    v = np.array([ctrl.slider_references(tk)[1] for tk in t])
    assert np.abs(v).max() <= 0.1 * (1 + 1e-9)
    assert np.abs(np.diff(v, axis=0) / h).max() <= 50.0 * (1 + 1e-3)
    m, pins, worst = exp.rig.model, exp.rig.arm.pins, []
    exp.run(0.15, on_sample=lambda t, d: worst.append(_pin_residuals(m, d, pins).max()))
    print(f"largest pin residual on the circle: {max(worst):.2e} m")
    assert max(worst) < 1e-6


# ---- LSM ------------------------------------------------------------------------------------
def test_lsm_one_link_configuration_matches_the_hub_beam_payload_solution():
    """Shoulder locked (the LSM paper's one-link experiment): the outer link on the elbow with the
    payload, against our analytic solution; Table 3 printed beside it."""
    r = build("seed002_lsm_one_link_pd_chain")
    table = mode_table(r, "outer", 3)
    paper = [2.02, 9.4, 34.8]  # Table 3, MIT beam
    for k, (fm, fa, fp) in enumerate(zip(table.model_hz, table.analytic_hz, paper), 1):
        print(f"mode {k}: model {fm:.3f} Hz, analytic {fa:.3f} Hz, paper {fp} Hz")
    assert r.mount_joints["outer"] == ["elbow"]
    assert np.all(np.abs(table.error_pct) < TOLERANCE_PCT["chain"]), table


# ---- Mohamed 2005: the hub held by the gear friction -------------------------------------------
def _free_vibration(*overrides: str):
    """Mohamed 2005 free scenario for 1 s: the hub angle and the torque the friction exerts on the
    hub at every sample, and the 4.5 cm gauge."""
    exp = Experiment.from_file(SCENARIOS / "seed004_single_link_free_chain.toml", list(overrides))
    m = exp.rig.model
    hub = m.joint("hub")
    log = []
    res = exp.run(1.0, on_sample=lambda t, d: log.append((d.qpos[hub.qposadr[0]], d.qfrc_constraint[hub.dofadr[0]])))
    angle, torque = np.array(log).T
    return angle, torque, res["sensors/gauge_045"]


def test_seed004_hub_does_not_turn_in_free_vibration():
    """Mohamed 2005 section 2: the 50:1 drive's friction holds the hub while the beam vibrates; the
    torque the beam puts on the hub stays below the Coulomb level, and with a friction below
    that torque the hub slips."""
    friction = load("seed004_single_link_free_chain").actuators["drive"].coulomb_friction
    angle, torque, gauge = _free_vibration()
    holding = np.abs(torque).max()
    print(f"largest torque on the hub {holding:.3f} N m, Coulomb friction {friction} N m")
    assert holding < 0.9 * friction
    assert np.ptp(gauge) > 1.0  # the beam vibrates: volts of strain signal
    assert np.abs(angle).max() < 1e-6
    slipping, _, _ = _free_vibration(f"actuators.drive.coulomb_friction={holding / 2}")
    assert np.abs(slipping).max() > 1e3 * np.abs(angle).max()


# ---- scenario errors ------------------------------------------------------------------------
@pytest.mark.parametrize("scenario, overrides, key", [
    ("seed004_single_link_pd_chain", ['links.beam.mount="shoulder"'], "links.beam.mount"),
    ("seed004_clamped_chain", ['links.beam.mount="hub"'], "links.beam.mount"),
    ("seed004_single_link_pd_chain", ['links.beam.root={kind="clamped"}'], "links.beam.root"),
    ("seed003_tube_chirp_chain", ['links.tube.root={kind="hub", inertia=1.0}'], "links.tube.root"),
    (PRR, ['links.link2.tip={kind="free"}'], "links.link2.tip"),
    (PRR, ['links.link3.mount="revolute1"'], "links.link3.mount"),
    ("seed004_single_link_pd_chain", ['arm.kind="scara"'], "arm.kind"),
    (PRR, ["arm.guide_distance=0.5"], "arm.guide_distance"),
])
def test_bad_arm_input_is_one_line_naming_file_and_key(scenario, overrides, key):
    with pytest.raises(ScenarioError) as err:
        rig.build(load(scenario, *overrides))
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{SCENARIOS / scenario}.toml: {key}: "), message


def test_seed004_rotary_arm_realises_the_requested_damping_with_its_drive_attached():
    """The dampers are designed for the rig as it runs (drive attached, friction holding the
    hub): each requested ratio of Mohamed 2005 (0.005, 0.0036, 0.003) is realised within 5 % in a
    free decay of the model mode."""
    arm = Experiment.from_file(SCENARIOS / "seed004_single_link_free_chain.toml").rig
    modes, bending = arm.bending_modes("beam")
    requested = arm.scenario.links["beam"].damping_ratios
    for i, zeta in zip(bending, requested):
        period = 1.0 / modes.hz[i]
        decay = modal.free_decay(arm.model, arm.system_dofs("beam"), modes.shapes[:, i], 1e-4, 12 * period, period / 100)
        assert decay.damping_ratio == pytest.approx(zeta, rel=0.05)
