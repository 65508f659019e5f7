"""The rig as built: point bodies, segments and bonded patches along a link, a compliant clamp
and a compliant drive, each against Euler-Bernoulli physics written out here, independently of
``flexlink.analytic``'s transfer matrices (which ``flexlink modes`` uses as its reference)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from conftest import SCENARIOS, build, experiment
from flexlink import analytic
from flexlink.analysis import mode_table
from flexlink.scenario import load

E, RHO, T, B, L = 209e9, 7850.0, 0.001, 0.02, 0.5  # Mohamed 2005's strip (scenarios/seed004_clamped_*.toml)
EI, MU = E * B * T**3 / 12, RHO * B * T
FAST = ("links.beam.damping_ratios=[]", "simulation.dt=1e-5")  # modes only: no damper design, no dt search


def span_functions(beta: float, s: float) -> np.ndarray:
    """Rows (w, w', w'', w''') of the basis cos, sin, cosh, sinh of beta s."""
    c, n, ch, sh = math.cos(beta * s), math.sin(beta * s), math.cosh(beta * s), math.sinh(beta * s)
    return np.array([[c, n, ch, sh], [-n, c, sh, ch], [-c, -n, ch, sh], [n, -c, sh, ch]]) * beta ** np.arange(4)[:, None]


def multi_span_hz(spans, masses=(), root_spring=None, n=3) -> np.ndarray:
    """First n frequencies [Hz] of a cantilever of uniform spans [(length, EI, mu)] with point
    bodies [(junction index k, mass, rotary inertia)] between span k - 1 and k, clamped (or on
    a rotational spring k_r) at x = 0 and free at the tip: the global determinant of the
    4-per-span coefficients of cos, sin, cosh, sinh (beta_i^4 = mu_i omega^2 / EI_i) under
    w = 0 and EI w'' = k_r w' (or w' = 0) at the root; continuity of w, w' and, with the
    body's jumps, of EI w'' - omega^2 J w' ... and (EI w'')' + omega^2 m w at each junction;
    EI w'' = (EI w'')' = 0 at the tip. Roots bracketed on a grid, refined by brentq."""
    at = {k: (m, j) for k, m, j in masses}

    def det(omega):
        size = 4 * len(spans)
        A = np.zeros((size, size))
        betas = [(mu * omega**2 / ei) ** 0.25 for _, ei, mu in spans]
        f0 = span_functions(betas[0], 0.0)
        A[0, :4] = f0[0]
        A[1, :4] = f0[1] if root_spring is None else spans[0][1] * f0[2] - root_spring * f0[1]
        row = 2
        for k in range(1, len(spans)):
            left = span_functions(betas[k - 1], spans[k - 1][0]) * np.array([1, 1, spans[k - 1][1], spans[k - 1][1]])[:, None]
            right = span_functions(betas[k], 0.0) * np.array([1, 1, spans[k][1], spans[k][1]])[:, None]
            m, j = at.get(k, (0.0, 0.0))
            jump = left.copy()
            jump[2] -= omega**2 * j * left[1]  # M+ = M- - omega^2 J w'
            jump[3] += omega**2 * m * left[0]  # V+ = V- + omega^2 m w
            A[row:row + 4, 4 * (k - 1):4 * k] = jump
            A[row:row + 4, 4 * k:4 * k + 4] = -right
            row += 4
        tip = span_functions(betas[-1], spans[-1][0])
        A[row, -4:], A[row + 1, -4:] = tip[2], tip[3]
        return np.linalg.det(A / np.abs(A).max(axis=1, keepdims=True))

    grid = np.geomspace(0.5, 300.0, 1500) * 2 * math.pi
    values = np.array([det(w) for w in grid])
    k = np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))
    return np.array([brentq(det, grid[i], grid[i + 1], xtol=1e-10) for i in k[:n]]) / (2 * math.pi)


def model_hz(rig, link="beam", n=3) -> np.ndarray:
    modes, bending = rig.bending_modes(link)
    return modes.hz[bending[:n]]


@pytest.mark.parametrize("discretization, inertia, tol", [("chain", 5e-6, 0.5e-2), ("flex", 0.0, 2e-2)])
def test_point_body_at_x_on_a_cantilever(discretization, inertia, tol):
    """A 50 g body (on the chain with a rotary inertia J = 5e-6 kg m^2, 1 cm radius of
    gyration; a point mass on the flex rod, whose vertices only translate) at x = 0.31 m of
    Mohamed 2005's clamped strip: two spans with the jumps of shear and moment at x. The flex rod's frequencies are within its 2 %, the
    chain's within 0.5 %, and ``flexlink modes``' transfer-matrix reference within 1e-6."""
    x, m = 0.31, 0.05
    rig = build(f"seed004_clamped_{discretization}", f"links.beam.masses=[{{ x = {x}, mass = {m}, inertia = {inertia} }}]", *FAST)
    exact = multi_span_hz([(x, EI, MU), (L - x, EI, MU)], [(1, m, inertia)])
    assert exact[0] < 0.8 * 3.9930  # the body matters: bare strip's mode 1 is 3.993 Hz
    np.testing.assert_allclose(model_hz(rig), exact, rtol=tol)
    np.testing.assert_allclose(mode_table(rig, "beam").reference_hz, exact, rtol=1e-6)


def spring_hinged_roots(kappa: float, n: int = 3) -> np.ndarray:
    """beta L of the cantilever on a rotational root spring k, kappa = k L / EI:
    (1 + cos bL cosh bL) + (bL / kappa)(cos bL sinh bL - sin bL cosh bL) = 0, divided by
    cosh bL (same roots, bounded)."""
    def f(b):
        return (1 / math.cosh(b) + math.cos(b)) + (b / kappa) * (math.cos(b) * math.tanh(b) - math.sin(b))

    grid = np.arange(0.05, 12.0, 0.01)
    values = np.array([f(b) for b in grid])
    k = np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))
    return np.array([brentq(f, grid[i], grid[i + 1], xtol=1e-13) for i in k[:n]])


def test_spring_hinged_equation_limits():
    """The sign convention: k -> inf gives the clamped-free roots (1 + cos cosh = 0), k -> 0 the
    pinned-free ones (tan bL = tanh bL), here at kappa = 1e7 and 1e-5."""
    clamped = [1.8751040687, 4.6940911330, 7.8547574382]
    np.testing.assert_allclose(spring_hinged_roots(1e7), clamped, rtol=1e-6)
    pinned = [brentq(lambda b: math.tan(b) - math.tanh(b), (k + 0.2) * math.pi, (k + 0.3) * math.pi) for k in (1, 2, 3)]
    soft = spring_hinged_roots(1e-5, 4)  # the first: the beam turning on the soft spring
    assert soft[0] < 0.1
    np.testing.assert_allclose(soft[1:], pinned, rtol=1e-4)


@pytest.mark.parametrize("discretization, tol", [("chain", 0.5e-2), ("flex", 2e-2)])
@pytest.mark.parametrize("kappa", [2.0, 20.0])
def test_root_rotational_spring(discretization, tol, kappa):
    """Mohamed 2005's strip on a root spring k = kappa EI / L, modes 1-3 against the roots of the
    spring-hinged cantilever's equation; the analytic reference (``analytic.Spring``) to 1e-8."""
    k = kappa * EI / L
    rig = build(f"seed004_clamped_{discretization}", f"links.beam.root_spring={{ stiffness = {k} }}", *FAST)
    exact = spring_hinged_roots(kappa) ** 2 / L**2 * math.sqrt(EI / MU) / (2 * math.pi)
    np.testing.assert_allclose(model_hz(rig), exact, rtol=tol)
    np.testing.assert_allclose(mode_table(rig, "beam").reference_hz, exact, rtol=1e-8)


PATCH = """
[actuators.pzt]
kind = "pzt_actuator"
link = "beam"
x1 = 0.06
x2 = 0.16
width = 0.02
material = "BM532"
faces = "both"
"""


def test_bonded_patch_pair_adds_stiffness_and_mass(tmp_path):
    """A BM532 pair (E_p = 63 GPa, rho_p = 7500, t_p = 0.254 mm, full width) bonded over
    [0.06, 0.16] m of Mohamed 2005's clamped strip: a stepped beam of three spans, the middle one
    with EI + 2 E_p b t_p ((t + t_p)^2 / 4 + t_p^2 / 12) and mu + 2 rho_p b t_p. The chain
    within 0.5 % of it (the patch moves mode 1 by several %); ``mass = false`` gives the bare
    strip back."""
    x1, x2, tp = 0.06, 0.16, 0.254e-3
    ei = EI + 2 * 63e9 * B * tp * ((T + tp) ** 2 / 4 + tp**2 / 12)
    mu = MU + 2 * 7500.0 * B * tp
    exact = multi_span_hz([(x1, EI, MU), (x2 - x1, ei, mu), (L - x2, EI, MU)])
    rig = experiment(tmp_path, "seed004_clamped_chain", PATCH).rig
    np.testing.assert_allclose(model_hz(rig), exact, rtol=0.5e-2)
    np.testing.assert_allclose(mode_table(rig, "beam").reference_hz, exact, rtol=1e-6)
    bare = analytic.modes(rig.scenario.links["beam"].bare_beam(), analytic.Clamped(), analytic.Free(), 3).hz
    assert abs(exact[0] / bare[0] - 1) > 0.02
    off = experiment(tmp_path, "seed004_clamped_chain", PATCH, "actuators.pzt.mass=false").rig
    np.testing.assert_allclose(model_hz(off), bare, rtol=0.5e-2)
    assert off.links["beam"].beam.uniform


def test_segments_and_masses_keys_stepped_beam():
    """A scenario segment (``young``, ``density`` over [0.2, 0.35] m) and a mass at the tip:
    the chain against the three-span determinant with the tip body at the last junction's end
    (written as a fourth, vanishing span)."""
    rig = build("seed004_clamped_chain", "links.beam.segments=[{ start = 0.2, end = 0.35, young = 70e9, density = 2700 }]",
                "links.beam.masses=[{ x = 0.5, mass = 0.01 }]")
    soft, light = 70e9 * B * T**3 / 12, 2700 * B * T
    exact = multi_span_hz([(0.2, EI, MU), (0.15, soft, light), (0.15 - 1e-9, EI, MU), (1e-9, EI, MU)], [(3, 0.01, 0.0)])
    np.testing.assert_allclose(model_hz(rig), exact, rtol=0.5e-2)


def test_compliant_drive_two_inertia_limit():
    """Mohamed 2005's arm with a drive spring k_d = 10 N m/rad between the motor (reflected inertia
    J_m = N^2 J_r) and the hub, the gear's friction off and the beam made 1e4 x stiffer: the
    first elastic mode is the two-inertia one, omega^2 = k_d (1 / J_m + 1 / J_h), with J_h the hub,
    beam (mu int (r + x)^2 dx) about the axis; within 0.5 %."""
    k = 10.0
    rig = experiment_rig("seed004_single_link_pd_chain", f"arm.drive_stiffness={k}", "actuators.drive.coulomb_friction=0",
                         "links.beam.material.young=2.09e15", "sensors.tip_accel.mass=false")
    r, j_m = 0.075, 50.0**2 * 1e-5
    j_h = 1.34e-3 + MU * ((r + L) ** 3 - r**3) / 3
    expected = math.sqrt(k * (1 / j_m + 1 / j_h)) / (2 * math.pi)
    assert model_hz(rig, n=1)[0] == pytest.approx(expected, rel=0.5e-2)


def test_compliant_drive_held_motor_against_the_hub_on_a_spring():
    """The same drive spring with the gear's friction holding the motor side: the hub turns on
    k_d against the ground, EI (w''(0) - r w'''(0)) = (k_d - omega^2 I_h) w'(0); the chain
    within 0.5 % of that analytic case, whose limits are the locked hub (k_d -> inf) and the
    free hub (k_d -> 0: the spring's mode near 0 Hz, then the free hub's)."""
    rig = experiment_rig("seed004_single_link_pd_chain", "arm.drive_stiffness=10")
    table = mode_table(rig, "beam")
    assert "drive's spring" in table.analytic_case
    np.testing.assert_allclose(table.model_hz, table.reference_hz, rtol=0.5e-2)
    bare, inertia, offset = rig.scenario.links["beam"].bare_beam(), 1.34e-3, 0.075
    clamped = analytic.modes(bare, analytic.Clamped(), analytic.Free(), 3).hz
    stiff = analytic.modes(bare, analytic.Hub(inertia, offset, stiffness=1e9), analytic.Free(), 3).hz
    np.testing.assert_allclose(stiff, clamped, rtol=1e-4)
    free = analytic.modes(bare, analytic.Hub(inertia, offset), analytic.Free(), 3).hz
    soft = analytic.modes(bare, analytic.Hub(inertia, offset, stiffness=1e-6), analytic.Free(), 4).hz
    assert soft[0] < 0.01
    np.testing.assert_allclose(soft[1:], free, rtol=1e-4)


def experiment_rig(name, *overrides):
    from flexlink.loop import Experiment

    return Experiment(load(SCENARIOS / f"{name}.toml", list(overrides))).rig


def test_stiffened_patch_pair_keeps_the_induced_curvature(tmp_path):
    """With the pair's stiffness in the chain, its moment acts on the stiffened section: the
    static tip slope under a command is still the induced curvature of Crawley & Anderson's
    consistent-strain model over the span, w'(L) = -kappa (x2 - x1) with
    kappa (EI + 2 E_p S2) = 2 E_p S1 Lambda, Lambda = d31 V / t_p (``piezo.patch_moment_per_volt``'s
    convention, kappa = -w''), to 1 %."""
    from test_actuators import static_tip

    exp = experiment(tmp_path, "seed004_clamped_chain", PATCH, *FAST)
    x1, x2, tp, c = 0.06, 0.16, 0.254e-3, T / 2
    s1, s2 = B * ((c + tp) ** 2 - c**2) / 2, B * ((c + tp) ** 3 - c**3) / 3
    volts = 30.0  # command 1 V through the default gain 30
    kappa = 2 * 63e9 * s1 * (-270e-12 * volts / tp) / (EI + 2 * 63e9 * s2)
    _, slope = static_tip(exp, "pzt", 1.0)
    assert slope == pytest.approx(-kappa * (x2 - x1), rel=0.01)
