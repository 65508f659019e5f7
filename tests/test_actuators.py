"""Actuator kinds against statics of Mohamed 2005's beam and rigid-body dynamics of a hub."""

import json
import math

import mujoco
import numpy as np
import pytest
from conftest import experiment

from flexlink import modal
from flexlink.scenario import ScenarioError

# Mohamed 2005 section 2: spring-steel beam, 1 mm in the bending direction x 20 mm.
L, T, W, E, RHO = 0.5, 1e-3, 0.02, 209e9, 7850.0
EI = E * W * T**3 / 12
MU = RHO * W * T
HUB = "beam_hub_joint"


def table(section: str, name: str, **keys) -> str:
    return f"[{section}.{name}]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in keys.items())


def drive(actuator: str, value: float) -> str:
    """An open-loop controller holding ``value`` on ``actuator``."""
    return table("controllers", "drive", kind="open_loop", rate=1000.0, outputs=[actuator]) + (
        f"signal = {{ kind = \"constant\", value = {value} }}\n")


def static_tip(exp, actuator: str, command: float) -> tuple[float, float]:
    """Tip deflection and slope of the static equilibrium K q = Q(command): Q is the actuator's
    generalised force at qpos0, K the linearised stiffness (``modal.linearise``)."""
    m, d = exp.rig.model, exp.rig.data
    link = exp.rig.links["beam"]
    mujoco.mj_forward(m, d)
    qfrc = np.zeros(m.nv)
    exp.actuators[actuator].apply(d, command, qfrc)
    q = np.linalg.solve(modal.linearise(m, link.dofs).K, qfrc[link.dofs])
    d.qpos[m.jnt_qposadr[m.dof_jntid[link.dofs]]] += q
    mujoco.mj_forward(m, d)
    return link.deflection(d, L)[0], link.slope(d, L)[0]


# ---- PZT patches ------------------------------------------------------------------------------

def patch_moment_per_volt(ep: float, tp: float, d31: float, bp: float) -> float:
    """Crawley & Anderson (1990) consistent strain, patch pair on both faces of the bare beam:
    kappa (EI + 2 E_p S2) = 2 E_p S1 Lambda, Lambda = d31 V / t_p, S1 = b_p ((c+t_p)^2 - c^2)/2,
    S2 = b_p ((c+t_p)^3 - c^3)/3, c = t/2; the equivalent moment is M = EI w'' = -EI kappa."""
    c = T / 2
    s1 = bp * ((c + tp) ** 2 - c**2) / 2
    s2 = bp * ((c + tp) ** 3 - c**3) / 3
    return -EI * 2 * ep * s1 / (EI + 2 * ep * s2) * d31 / tp


# The 3-PRR paper's section 6: BM532, d31 = -270 pC/N, E = 63 GPa, 0.254 mm, 25.4 mm long, amplifier x30.
BM532 = dict(ep=6.3e10, tp=0.254e-3, d31=-270e-12)
# The tube paper's Table 3: MFC 06L18-044D, d31 = -210 pm/V, 0.3 mm, 103 mm long, +1500 / -500 V;
# E = 30.336 GPa from the MFC P1 datasheet.
MFC = dict(ep=30.336e9, tp=0.3e-3, d31=-210e-12)


@pytest.mark.parametrize("scenario", ["seed004_clamped_chain", "seed004_clamped_flex"])
@pytest.mark.parametrize("layer, constants, x1, x2, gain, limits, command, volts", [
    ({"material": "BM532"}, BM532, 0.0, 0.0254, 30.0, None, 1.0, 30.0),  # the 3-PRR paper's patch at the root
    ({"d31": -270e-12, "young": 6.3e10, "thickness": 0.254e-3}, BM532, 0.2, 0.2254, 30.0, None, -2.0, -60.0),
    # MFC behind an (assumed) x200 amplifier, saturating at its +1500 / -500 V
    ({"material": "MFC_P1"}, MFC, 0.1, 0.203, 200.0, [-500.0, 1500.0], 10.0, 1500.0),
    ({"material": "MFC_P1"}, MFC, 0.1, 0.203, 200.0, [-500.0, 1500.0], -5.0, -500.0),
])
def test_pzt_patch_bends_the_clamped_beam_like_a_uniform_moment(tmp_path, scenario, layer, constants, x1, x2, gain,
                                                                 limits, command, volts):
    """Clamped beam, moment M over [x1, x2]: w'' = M / EI there and zero outboard, so
    w'(L) = M (x2 - x1) / EI and w(L) = M (x2 - x1) (L - (x1 + x2) / 2) / EI. The bare beam's
    physics: ``mass = false`` leaves the patch's own mass and stiffness out (a flex rod has one
    EI); with them the induced curvature is the same (tests/test_rig_structure.py)."""
    keys = dict(kind="pzt_actuator", link="beam", x1=x1, x2=x2, width=W, gain=gain, mass=False, **layer)
    if limits:
        keys["voltage_limits"] = limits
    exp = experiment(tmp_path, scenario, table("actuators", "pzt", **keys))
    moment = patch_moment_per_volt(bp=W, **constants) * volts
    w, slope = static_tip(exp, "pzt", command)
    assert slope == pytest.approx(moment * (x2 - x1) / EI, rel=0.02)
    assert w == pytest.approx(moment * (x2 - x1) * (L - (x1 + x2) / 2) / EI, rel=0.02)


# ---- exciter ----------------------------------------------------------------------------------

@pytest.mark.parametrize("x, gain, force_limit, command", [
    (L, 1.0, None, 0.01),    # force command at the tip
    (0.25, 2.0, None, 0.005),  # voltage command through 2 N/V at mid-span
    (L, 1.0, 0.01, 1.0),     # saturated at the shaker's limit
])
def test_exciter_point_force_gives_the_cantilever_deflection(tmp_path, x, gain, force_limit, command):
    """Clamped beam, transverse force F = 0.01 N at a: w'(L) = F a^2 / (2 EI),
    w(L) = F a^2 (3 L - a) / (6 EI). Hinge j carries the exact moment F (a - x_j) (statics of the
    rigid pieces), so w'(L) = sum_j F (a - x_j)+ c_j / EI over the hinge cells c_j (checked to
    1e-6), within O(l^2) of the analytic slope: the midpoint rule on every cell but the clamp
    closure's (its hinge 0.046 l before the cell centre) and the one holding a."""
    keys = dict(kind="exciter", link="beam", x=x, gain=gain)
    if force_limit:
        keys["force_limit"] = force_limit
    exp = experiment(tmp_path, "seed004_clamped_chain", table("actuators", "shaker", **keys))
    force = 0.01
    w, slope = static_tip(exp, "shaker", command)
    link = exp.rig.links["beam"]
    hinge_moments = force * np.clip(x - link.hinge_x, 0.0, None)
    assert slope == pytest.approx(np.sum(hinge_moments / link.hinge_stiffness), rel=1e-6)
    assert slope == pytest.approx(force * x**2 / (2 * EI), rel=2 * (link.spacing / x) ** 2)
    assert w == pytest.approx(force * x**2 * (3 * L - x) / (6 * EI), rel=2e-3)


def test_exciter_on_the_flex_rod_gives_the_lumped_rod_deflection(tmp_path):
    """Tip force on the clamped flex rod: its vertex hinges integrate the bending moment by the
    trapezoid rule (half region at the clamp), so w(L) = F L^3 / (3 EI) (1 + l^2 / (2 L^2)); at
    x = L/2 + l/2 the force is split between the two neighbouring vertices, and the deflection at
    the tip lies between those of the force at either vertex."""
    force, n = 0.01, 24
    l = L / n
    exp = experiment(tmp_path, "seed004_clamped_flex", table("actuators", "shaker", kind="exciter", link="beam", x=L))
    w, _ = static_tip(exp, "shaker", force)
    assert w == pytest.approx(force * L**3 / (3 * EI) * (1 + l**2 / (2 * L**2)), rel=1e-4)
    exp = experiment(tmp_path, "seed004_clamped_flex", table("actuators", "shaker", kind="exciter", link="beam",
                                                              x=L / 2 + l / 2))
    w, _ = static_tip(exp, "shaker", force)
    tip = [force * a**2 * (3 * L - a) / (6 * EI) for a in (L / 2, L / 2 + l)]
    assert tip[0] < w < tip[1]


# ---- hub motor --------------------------------------------------------------------------------

HUB_INERTIA = 0.01  # kg m^2
GEAR, ROTOR = 50.0, 3.3e-6  # Mohamed 2005's 50:1 harmonic drive; a small servo's rotor (assumed)
# A hub-mounted Mohamed 2005 beam made 10^4 times stiffer, so that over the run (50 ms) it turns as a
# rigid body: its first mode is ~100x higher than the real beam's few Hz.
RIGID_HUB = (f'links.beam.root={{ kind = "hub", inertia = {HUB_INERTIA} }}', "links.beam.material.young=209e13",
             "links.beam.elements=4")
I_LINK = MU * L**3 / 3  # rigid beam about the hub axis


def hub_drive(tmp_path, actuator: dict, command: float):
    """The rigid hub link with ``actuator`` on its hub joint, held at ``command``."""
    exp = experiment(tmp_path, "seed004_clamped_chain", table("actuators", "hub", **actuator) + drive("hub", command),
                     *RIGID_HUB)
    return exp, exp.rig.model.joint(HUB)


MOTOR = dict(kind="motor", joint=HUB, gear_ratio=GEAR, rotor_inertia=ROTOR)


@pytest.mark.parametrize("actuator, command, torque, reflected", [
    (MOTOR, 0.01, GEAR * 0.01, GEAR**2 * ROTOR),
    ({**MOTOR, "torque_limit": 0.01}, 0.05, GEAR * 0.01, GEAR**2 * ROTOR),
    ({**MOTOR, "command": "current", "torque_constant": 0.1}, 0.1, GEAR * 0.1 * 0.1, GEAR**2 * ROTOR),
    ({**MOTOR, "command": "current", "torque_constant": 0.1, "current_limit": 0.1}, 0.5, GEAR * 0.01,
     GEAR**2 * ROTOR),
    ({**MOTOR, "coulomb_friction": 0.2}, 0.01, GEAR * 0.01 - 0.2, GEAR**2 * ROTOR),  # sliding friction
    (dict(kind="joint_force", joint=HUB, limit=0.5), 2.0, 0.5, 0.0),
])
def test_hub_torque_accelerates_the_rigid_inertia(tmp_path, actuator, command, torque, reflected):
    """theta'' = (N tau_m - tau_c) / (I_h + N^2 J_r + mu L^3 / 3). Semi-implicit Euler from rest
    under a constant acceleration a gives theta(T) = a T (T + dt) / 2 exactly."""
    exp, joint = hub_drive(tmp_path, actuator, command)
    result = exp.run(0.05)
    accel = torque / (HUB_INERTIA + reflected + I_LINK)
    dt = exp.dt
    assert result.qpos[joint.qposadr[0]] == pytest.approx(accel * result.time * (result.time + dt) / 2, rel=0.01)


def test_coulomb_friction_above_the_drive_torque_holds_the_hub(tmp_path):
    """N tau_m = 0.5 N m against tau_c = 1 N m: static friction holds, the hub stays put (less
    than 1e-6 of the frictionless travel)."""
    exp, joint = hub_drive(tmp_path, {**MOTOR, "coulomb_friction": 1.0}, 0.01)
    result = exp.run(0.05)
    free = GEAR * 0.01 / (HUB_INERTIA + GEAR**2 * ROTOR + I_LINK) * result.time**2 / 2
    assert abs(result.qpos[joint.qposadr[0]]) < 1e-6 * free


def test_viscous_friction_sets_the_terminal_rate(tmp_path):
    """I theta'' = N tau_m - b theta': theta' -> N tau_m / b with time constant I / b = 5 ms.
    The mean rate over 15 to 20 time constants is the terminal one (transient e^-15); the mean
    also cancels the ripple of the stiff link's elastic mode."""
    inertia = HUB_INERTIA + GEAR**2 * ROTOR + I_LINK
    b = inertia / 0.005
    seen = []
    exp, joint = hub_drive(tmp_path, {**MOTOR, "viscous_friction": b}, 0.01)
    exp.run(0.1, lambda t, d: seen.append((t, d.qpos[joint.qposadr[0]])))
    t, theta = np.array(seen).T
    late = t >= 0.075
    rate = np.polyfit(t[late], theta[late], 1)[0]
    assert rate == pytest.approx(GEAR * 0.01 / b, rel=1e-4)


def test_current_loop_bandwidth_gives_a_first_order_rise(tmp_path):
    """tau_m(t) = tau_cmd (1 - exp(-t / tau)), tau = 1 / (2 pi f_c): 63 % at t = tau. The
    actuator state is MuJoCo's exactly discretised first-order filter."""
    fc = 50.0
    seen = []
    exp, _ = hub_drive(tmp_path, {**MOTOR, "current_bandwidth_hz": fc}, 0.01)
    exp.run(0.02, lambda t, d: seen.append((t, d.act[0])))
    t, torque = np.array(seen).T
    tau = 1 / (2 * math.pi * fc)
    np.testing.assert_allclose(torque / 0.01, 1 - np.exp(-t / tau), atol=1e-9)


# ---- configuration errors ---------------------------------------------------------------------

PZT = dict(kind="pzt_actuator", link="beam", x1=0.1, x2=0.2, width=W, material="BM532")


@pytest.mark.parametrize("name, keys, key", [
    ("pzt", {**PZT, "x2": 0.6}, "actuators.pzt.x2"),  # beyond the tip
    ("pzt", {**PZT, "x1": 0.2, "x2": 0.1}, "actuators.pzt.x2"),
    ("pzt", {**PZT, "width": 0.03}, "actuators.pzt.width"),
    ("pzt", {**PZT, "link": "arm"}, "actuators.pzt.link"),
    ("pzt", {**PZT, "voltage_limits": [100.0, -100.0]}, "actuators.pzt.voltage_limits"),
    ("motor", {**MOTOR, "joint": "nope"}, "actuators.motor.joint"),
    ("motor", {**MOTOR, "current_limit": 1.0}, "actuators.motor.current_limit"),
    ("shaker", dict(kind="exciter", link="beam", x=0.7), "actuators.shaker.x"),
])
def test_invalid_actuator_is_a_one_line_error_naming_the_key(tmp_path, name, keys, key):
    with pytest.raises(ScenarioError) as err:
        experiment(tmp_path, "seed004_clamped_chain", table("actuators", name, **keys),
                   'links.beam.root={ kind = "hub", inertia = 0.01 }')
    message = str(err.value)
    assert message.startswith(f"{tmp_path / 'seed004_clamped_chain.toml'}: {key}: ") and "\n" not in message
