"""Sensor kinds against statics, analytic mode shapes and rigid-body kinematics (seeds 000-004)."""

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import quad

from flexlink import modal
from flexlink.loop import Experiment
from flexlink.scenario import ScenarioError

# Mohamed 2005 section 2: spring-steel beam, 1 mm in the bending direction x 20 mm.
L, T, W, E, RHO = 0.5, 1e-3, 0.02, 209e9, 7850.0
EI = E * W * T**3 / 12
MU = RHO * W * T
C_HALF = T / 2
# The 3-PRR paper's section 6: BM532, d31 = -270 pC/N, E = 63 GPa, 6.35 x 6.35 x 0.254 mm sensors.
BM532_D31, BM532_E, BM532_T, PATCH = -270e-12, 6.3e10, 0.254e-3, 6.35e-3
# The LSM paper's Table 2: PVDF film d31 = 23 pC/N, E_f = 2 GPa, 52 um; sensor 1B 31 nF; 1 MOhm input.
PVDF_D31, PVDF_E, PVDF_T, C_FILM, R_IN = 23e-12, 2.0e9, 52e-6, 31e-9, 1e6
C_INPUT = 100e-12  # follower input capacitance (assumed)
# The tube paper's Table 3: MFC d31 = -210 pm/V, 0.3 mm; E1 = 30.336 GPa (MFC P1 datasheet).
MFC_D31, MFC_E, MFC_T = -210e-12, 30.336e9, 0.3e-3
# Clamped-free beta L (Blevins, Formulas for Natural Frequency and Mode Shape).
CLAMPED_FREE_BETA_L = (1.875104, 4.694091, 7.854757)


def beam(elements: int = 20, root: str = '{ kind = "clamped" }', extra: str = "", discretization: str = "chain",
         gravity: str = "[0, 0, -9.81]") -> str:
    return f"""name = "sensors"
[links.beam]
discretization = "{discretization}"
length = {L}
material = {{ young = {E}, density = {RHO} }}
section = {{ kind = "rectangle", thickness = {T}, width = {W} }}
elements = {elements}
root = {root}
{extra}
[simulation]
seed = 0
gravity = {gravity}
"""


def experiment(path, text: str, *overrides: str) -> Experiment:
    path.write_text(text)
    return Experiment.from_file(path, list(overrides))


def clamped_free(j: int):
    """(phi', phi'') of clamped-free mode j: phi = cosh bx - cos bx - s (sinh bx - sin bx),
    s = (cosh bL + cos bL) / (sinh bL + sin bL), signed so that phi(L) > 0."""
    bl = CLAMPED_FREE_BETA_L[j - 1]
    b = bl / L
    s = (math.cosh(bl) + math.cos(bl)) / (math.sinh(bl) + math.sin(bl))
    sign = math.copysign(1.0, math.cosh(bl) - math.cos(bl) - s * (math.sinh(bl) - math.sin(bl)))

    def d1(x):
        return sign * b * (np.sinh(b * x) + np.sin(b * x) - s * (np.cosh(b * x) - np.cos(b * x)))

    def d2(x):
        return sign * b**2 * (np.cosh(b * x) + np.cos(b * x) - s * (np.sinh(b * x) + np.sin(b * x)))

    return d1, d2


def set_hinges(exp: Experiment, angles: np.ndarray) -> None:
    m = exp.rig.model
    link = exp.rig.links["beam"]
    exp.rig.data.qpos[m.jnt_qposadr[m.dof_jntid[link.dofs]]] = angles


def modal_hinges(j: int, link) -> np.ndarray:
    """Chain hinge k lumps its cell [b_k, b_k+1]: q_k = int phi_j'' over it; the clamp closure's
    hinge, off its cell's centre, carries the moment at its point: q_0 = phi_j''(x_0) EI / k_0."""
    d1, d2 = clamped_free(j)
    q = np.diff(d1(link.cell_bounds))
    q[0] = d2(link.hinge_x[0]) * link.beam.EI / link.hinge_stiffness[0]
    return q


# ---- static tip load ----------------------------------------------------------------------
# the uniform beam's statics: the transducers' own mass and stiffness are left out (mass = false)
STATIC = beam(extra=f"""
[sensors.sg_root]
kind = "strain_gauge"
link = "beam"
x = 0.045
gauge_factor = 2.1
excitation_v = 5.0
amplifier_gain = 100.0
[sensors.sg_mid]
kind = "strain_gauge"
link = "beam"
x = 0.18
K_s = 1.0
[sensors.sg_out]
kind = "strain_gauge"
link = "beam"
x = 0.32
gauge_factor = 2.0
excitation_v = 10.0
bridge = "full"
[sensors.psd]
kind = "tip_position"
link = "beam"
gain = 1000.0
[sensors.pzt_top]
kind = "pzt_patch"
mass = false
link = "beam"
x1 = 0.045
x2 = {0.045 + PATCH}
width = {PATCH}
material = "BM532"
capacitance = 2.5e-9
[sensors.pzt_bottom]
kind = "pzt_patch"
mass = false
link = "beam"
x1 = 0.045
x2 = {0.045 + PATCH}
width = {PATCH}
material = "BM532"
capacitance = 2.5e-9
face = "-y"
[sensors.mfc]
kind = "pzt_patch"
mass = false
link = "beam"
x1 = 0.2
x2 = 0.3
width = 0.015
d31 = {MFC_D31}
young = {MFC_E}
thickness = {MFC_T}
capacitance = 5e-9
[sensors.film]
kind = "pvdf_modal"
mass = false
link = "beam"
width_profile = "uniform"
capacitance = {C_FILM}
""")


def apply_static_tip_load(exp: Experiment, P: float) -> None:
    """Linear static equilibrium K q = J^T F of a tip force P along the root frame's y axis."""
    m, d = exp.rig.model, exp.rig.data
    dofs = exp.rig.links["beam"].dofs
    K = modal.linearise(m, dofs).K
    mujoco.mj_forward(m, d)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jac, None, m.site("beam_tip").id)
    set_hinges(exp, np.linalg.solve(K, P * jac[1, dofs]))
    mujoco.mj_kinematics(m, d)


def test_static_tip_load(tmp_path):
    """Cantilever with tip load P: w'' = P (L - x) / EI, w' = P (L x - x^2 / 2) / EI,
    w(L) = P L^3 / (3 EI). Strain gauges V = K_s w'' (Mohamed 2005 eq. 1) with a bridge of n active
    gauges K_s = (n / 4) GF V_ex G c; patches and film V = -z e31 b (w'(x2) - w'(x1)) / C (the LSM paper
    eq. 1 with constant b, e31 = d31 E, z = c + t / 2); the PSD reads w(L)."""
    P = 0.01
    exp = experiment(tmp_path / "static.toml", STATIC)
    apply_static_tip_load(exp, P)
    d = exp.rig.data
    read = {name: s.measure(d) for name, s in exp.sensors.items()}

    def curvature(x):
        return P * (L - x) / EI

    def slope(x):
        return P * (L * x - x**2 / 2) / EI

    gauges = {"sg_root": (0.045, 2.1 * 5.0 * 100.0 * C_HALF / 4), "sg_mid": (0.18, 1.0),
              "sg_out": (0.32, 2.0 * 10.0 * C_HALF)}
    for name, (x, K_s) in gauges.items():
        assert read[name] == pytest.approx(K_s * curvature(x), rel=0.01), name
    assert read["psd"] == pytest.approx(1000.0 * P * L**3 / (3 * EI), rel=0.01)
    z = C_HALF + BM532_T / 2
    patch = -z * BM532_D31 * BM532_E * PATCH * (slope(0.045 + PATCH) - slope(0.045)) / 2.5e-9
    assert read["pzt_top"] == pytest.approx(patch, rel=0.01)
    assert read["pzt_bottom"] == pytest.approx(-patch, rel=0.01)
    mfc = -(C_HALF + MFC_T / 2) * MFC_D31 * MFC_E * 0.015 * (slope(0.3) - slope(0.2)) / 5e-9
    assert read["mfc"] == pytest.approx(mfc, rel=0.01)
    film = -(C_HALF + PVDF_T / 2) * PVDF_D31 * PVDF_E * W * (slope(L) - slope(0.0)) / C_FILM
    assert read["film"] == pytest.approx(film, rel=0.01)


@pytest.mark.parametrize("discretization, tolerance", [("chain", 0.01), ("flex", 0.03)])
def test_strain_gauges_under_a_static_tip_load(tmp_path, discretization, tolerance):
    """Tip force P from an exciter, static equilibrium K q = Q of the linearised link: each gauge
    reads V = K_s P (L - x) / EI (Mohamed 2005 eq. 1), on both discretizations."""
    P, K_s = 0.01, 3.0
    gauges = "".join(f"""
[sensors.sg{k}]
kind = "strain_gauge"
link = "beam"
x = {x}
K_s = {K_s}
""" for k, x in enumerate((0.045, 0.18, 0.32)))
    exp = experiment(tmp_path / "gauges.toml", beam(discretization=discretization, extra=gauges + """
[actuators.shaker]
kind = "exciter"
link = "beam"
x = 0.5
"""))
    m, d = exp.rig.model, exp.rig.data
    dofs = exp.rig.links["beam"].dofs
    mujoco.mj_forward(m, d)
    qfrc = np.zeros(m.nv)
    exp.actuators["shaker"].apply(d, P, qfrc)
    d.qpos[m.jnt_qposadr[m.dof_jntid[dofs]]] += np.linalg.solve(modal.linearise(m, dofs).K, qfrc[dofs])
    mujoco.mj_forward(m, d)
    for k, x in enumerate((0.045, 0.18, 0.32)):
        assert exp.sensors[f"sg{k}"].measure(d) == pytest.approx(K_s * P * (L - x) / EI, rel=tolerance)


# ---- shaped PVDF modal sensors ------------------------------------------------------------
MODAL = beam(extra=f"""
[sensors.mode1]
kind = "pvdf_modal"
link = "beam"
mode = 1
capacitance = {C_FILM}
input_capacitance = {C_INPUT}
input_resistance = {R_IN}
[sensors.mode2]
kind = "pvdf_modal"
link = "beam"
mode = 2
width_fraction = 0.5
capacitance = {C_FILM}
input_capacitance = {C_INPUT}
""")


@pytest.fixture(scope="module")
def modal_experiment(tmp_path_factory):
    return experiment(tmp_path_factory.mktemp("modal") / "modal.toml", MODAL)


@pytest.mark.parametrize("i, fraction", [(1, 1.0), (2, 0.5)])
def test_pvdf_modal_gain_and_spillover(modal_experiment, i, fraction):
    """Film b(x) = fraction W phi_i'' / max|phi_i''| on the beam deflected into mode j:
    V = -z e31 int b phi_j'' dx / (C_film + C_in) (the LSM paper's eq. 1, V = Q / C), which vanishes for
    j != i by the secondary orthogonality int phi_i'' phi_j'' dx = 0 (the LSM paper's eq. 3)."""
    exp = modal_experiment
    sensor = exp.sensors[f"mode{i}"]
    _, d2 = clamped_free(i)
    peak = np.abs(d2(np.linspace(0.0, L, 200001))).max()
    integral, _ = quad(lambda x: fraction * W * d2(x) ** 2 / peak, 0.0, L, limit=200)
    amplitude = 1e-3
    expected = -amplitude * (C_HALF + PVDF_T / 2) * PVDF_D31 * PVDF_E * integral / (C_FILM + C_INPUT)
    out = {}
    for j in (1, 2, 3):
        set_hinges(exp, amplitude * modal_hinges(j, exp.rig.links["beam"]))
        out[j] = sensor.measure(exp.rig.data)
    assert out[i] == pytest.approx(expected, rel=0.02)
    for j in {1, 2, 3} - {i}:
        assert abs(out[j]) <= 0.03 * abs(out[i]), (j, out)


def test_pvdf_follower_corner(modal_experiment):
    """Film capacitance into the input resistance R: first-order high pass with corner
    f_c = 1 / (2 pi R (C_film + C_in)) (the LSM paper, "Modal Sensor Output Gains"). Driven at f_c with
    a sinusoidal modal coordinate, |H| = (f / f_c') / sqrt(1 + (f / f_c')^2) gives the realised
    corner f_c' = f sqrt(1 / |H|^2 - 1)."""
    exp = modal_experiment
    sensor = exp.sensors["mode1"]
    fc = 1.0 / (2 * math.pi * R_IN * (C_FILM + C_INPUT))
    fs, n = 1000.0, 3000
    sensor.realise(fs, np.random.default_rng(0))
    shape = 1e-3 * modal_hinges(1, exp.rig.links["beam"])
    t = np.arange(n) / fs
    raw, out = np.empty(n), np.empty(n)
    for k in range(n):
        set_hinges(exp, math.sin(2 * math.pi * fc * t[k]) * shape)
        raw[k] = sensor.measure(exp.rig.data)
        out[k] = sensor.sample(exp.rig.data)
    steady = t >= 1.0  # 30 time constants R C after the start
    basis = np.column_stack([np.sin(2 * math.pi * fc * t[steady]), np.cos(2 * math.pi * fc * t[steady])])
    gain = [np.hypot(*np.linalg.lstsq(basis, y[steady], rcond=None)[0]) for y in (raw, out)]
    H = gain[1] / gain[0]
    assert fc * math.sqrt(1 / H**2 - 1) == pytest.approx(fc, rel=0.02)


# ---- accelerometer ------------------------------------------------------------------------
HUB_INERTIA, HUB_OFFSET = 0.01, 0.075  # Mohamed 2005: hub radius r = 0.075 m
HUB = f'{{ kind = "hub", inertia = {HUB_INERTIA}, offset = {HUB_OFFSET} }}'
ACCELEROMETERS = """
[sensors.tip]
kind = "accelerometer"
mass = false
link = "beam"
axes = ["x", "y"]
K_a = 2.0
[sensors.inner]
kind = "accelerometer"
mass = false
link = "beam"
x = 0.2
"""
HUB_TOTAL_INERTIA = HUB_INERTIA + MU * ((HUB_OFFSET + L) ** 3 - HUB_OFFSET**3) / 3


@pytest.mark.parametrize("discretization", ["chain", "flex"])
def test_accelerometer_reads_hub_angular_acceleration(tmp_path, discretization):
    """Constant hub torque tau, all four in-plane modes of a 4-element link damped out: the link
    turns rigidly with theta_tt = tau / (I_h + mu ((r + L)^3 - r^3) / 3), and the accelerometer at
    x reads K_a theta_tt (r + x) (Mohamed 2005 eq. 2 with w_tt = 0). The quasi-static bend under the
    inertial load tilts the sensor by w' ~ 4e-4 rad, which mixes in omega^2 (r + x) w', ~ 4e-5 of
    the reading after 1 s."""
    tau = 0.002
    # gravity off: it would sag the 3D flex rod out of its plane, and the sag couples the hub's
    # rotation into twist (lateral-torsional coupling), which planar rigid rotation leaves out
    exp = experiment(tmp_path / "torque.toml", beam(elements=4, root=HUB, discretization=discretization,
                                                    gravity="[0, 0, 0]", extra=f"""
damping_ratios = [0.7, 0.7, 0.7, 0.7]
{ACCELEROMETERS}
[actuators.hub]
kind = "joint_force"
joint = "beam_hub_joint"
[controllers.torque]
kind = "open_loop"
rate = 1000
outputs = ["hub"]
signal = {{ kind = "constant", value = {tau} }}
"""))
    result = exp.run(1.0)
    # the chain's rigid pieces carry the exact rotary inertia; the flex rod lumps mu l/2, mu l,
    # ..., mu l/2 at its vertices x_i = i l (flexlink.links.flex)
    x = np.linspace(0.0, L, 5)
    lumped = HUB_INERTIA + np.sum(MU * L / 4 * np.array([0.5, 1, 1, 1, 0.5]) * (HUB_OFFSET + x) ** 2)
    theta_tt = tau / (HUB_TOTAL_INERTIA if discretization == "chain" else lumped)
    assert result["sensors/tip.y"][-1] == pytest.approx(2.0 * theta_tt * (HUB_OFFSET + L), rel=1e-3)
    assert result["sensors/inner.y"][-1] == pytest.approx(theta_tt * (HUB_OFFSET + 0.2), rel=1e-3)


def test_accelerometer_reads_centripetal_acceleration(tmp_path):
    """A straight link spinning at constant omega is a relative equilibrium (the centrifugal load
    is axial, no hinge moment): the point at x accelerates by -omega^2 (r + x) along the link and
    not across it."""
    exp = experiment(tmp_path / "spin.toml", beam(root=HUB, extra=ACCELEROMETERS))
    m, d = exp.rig.model, exp.rig.data
    omega = 3.0
    d.qvel[m.joint("beam_hub_joint").dofadr[0]] = omega
    mujoco.mj_forward(m, d)
    ax, ay = exp.sensors["tip"].measure(d)
    assert ax == pytest.approx(-2.0 * omega**2 * (HUB_OFFSET + L), rel=1e-9)
    assert abs(ay) < 1e-9 * abs(ax)
    assert exp.sensors["inner"].channel_names() == ["inner.y"]
    assert exp.sensors["tip"].channel_names() == ["tip.x", "tip.y"]


# ---- encoder and noise --------------------------------------------------------------------
def test_encoder_floors_to_whole_counts(tmp_path):
    """The hub-angle paper: least count 0.072 deg (5000 counts/rev); an incremental count is the floor of
    theta / count, also below zero."""
    exp = experiment(tmp_path / "encoder.toml", beam(root=HUB, extra="""
[sensors.enc]
kind = "encoder"
joint = "beam_hub_joint"
"""))
    count = math.radians(0.072)
    adr = exp.rig.model.joint("beam_hub_joint").qposadr[0]
    for k, fraction in [(0, 0.0), (0, 0.99), (1, 0.0), (139, 0.4), (625, 0.5), (-1, 0.7), (-3, 0.0)]:
        exp.rig.data.qpos[adr] = (k + fraction) * count
        assert exp.sensors["enc"].measure(exp.rig.data) == k * count, (k, fraction)


NOISY = beam(elements=4, extra="""
[sensors.sg]
kind = "strain_gauge"
link = "beam"
x = 0.045
K_s = 1.0
electrical = { noise_std = 0.01 }
""")


def test_noise_is_seeded(tmp_path):
    """The same simulation.seed gives the same noise; another seed, other noise."""
    path = tmp_path / "noisy.toml"
    runs = [experiment(path, NOISY, f"simulation.seed={seed}").run(0.02)["sensors/sg"] for seed in (7, 7, 8)]
    assert np.array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])


# ---- invalid configurations ---------------------------------------------------------------
PATCH_TABLE = """
[sensors.p]
kind = "pzt_patch"
link = "beam"
material = "BM532"
x1 = 0.1
x2 = 0.2
width = 0.005
capacitance = 2e-9
"""


@pytest.mark.parametrize("table, key", [
    (PATCH_TABLE.replace("x2 = 0.2", "x2 = 0.6"), "sensors.p.x2"),
    (PATCH_TABLE.replace("width = 0.005", "width = 0.03"), "sensors.p.width"),
    (PATCH_TABLE.replace("capacitance = 2e-9", "capacitance = -2e-9"), "sensors.p.capacitance"),
    (PATCH_TABLE.replace('link = "beam"', 'link = "arm"'), "sensors.p.link"),
    ('[sensors.sg]\nkind = "strain_gauge"\nlink = "beam"\nx = 0.51\nK_s = 1.0\n', "sensors.sg.x"),
    ('[sensors.a]\nkind = "accelerometer"\nlink = "beam"\nx = 0.7\n', "sensors.a.x"),
    ('[sensors.f]\nkind = "pvdf_modal"\nlink = "beam"\nmode = 1\ncapacitance = 3e-8\n'
     'input_resistance = 1e6\nelectrical = { highpass_hz = 1.0 }\n', "sensors.f.electrical.highpass_hz"),
    ('[sensors.s]\nkind = "laser"\n', "sensors.s.kind"),
])
def test_invalid_sensor_rejected_naming_the_key(tmp_path, table, key):
    path = tmp_path / "bad.toml"
    with pytest.raises(ScenarioError) as info:
        experiment(path, beam(elements=4, extra=table))
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: ") and "\n" not in message, message
