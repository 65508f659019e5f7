import math

import numpy as np
import pytest
from scipy.optimize import brentq

from flexlink.beam import Beam, Material, Rectangle
from flexlink.instruments.piezo import (
    BM532,
    MFC_P1,
    PVDF,
    PiezoMaterial,
    PiezoPatch,
    follower_corner_hz,
    modal_electrode_width,
    patch_moment_per_volt,
    patch_sensor_charge,
    patch_sensor_voltage,
    pvdf_charge,
    strain_gauge_gain,
)

E_AL = 70e9
T_B, B = 3.18e-3, 0.076  # the LSM paper's Table 1 beam section
EPS0 = 8.8541878128e-12


def beam(young=E_AL, thickness=T_B, width=B):
    return Beam(0.736, Material(young, 2700.0), Rectangle(thickness, width))


def curvature_per_volt(bm, patch, **kw):
    """kappa / V = -w'' / V = -(M / V) / EI_b (kappa > 0 when the +z face extends)."""
    return -patch_moment_per_volt(bm, patch, **kw) / bm.EI


def test_presets_carry_the_seed_data():
    assert (BM532.d31, BM532.young, BM532.thickness) == (-270e-12, 6.3e10, 0.254e-3)  # the 3-PRR paper s. 6
    assert (PVDF.d31, PVDF.young, PVDF.thickness) == (23e-12, 2.0e9, 52e-6)  # the LSM paper's Table 2
    assert (MFC_P1.d31, MFC_P1.thickness) == (-210e-12, 0.3e-3)  # the tube paper's Table 3
    assert PVDF.e31 == pytest.approx(23e-12 * 2.0e9, rel=1e-15)


def test_free_strain_is_d31_v_over_t():
    """BM532 at 100 V: Lambda = -270e-12 * 100 / 0.254e-3 = -1.063e-4."""
    assert BM532.free_strain(100.0) == pytest.approx(-270e-12 * 100.0 / 0.254e-3, rel=1e-15)


@pytest.mark.parametrize("bridge", ["quarter", "half", "full"])
def test_strain_gauge_gain_matches_the_wheatstone_bridge(bridge):
    """Bridge of four R; an active gauge reads R (1 +- GF eps). Output V_ex (R1/(R1+R2) - R4/(R3+R4)):
    quarter R1 = R(1+GF eps); half R1 = R(1+GF eps), R2 = R(1-GF eps); full also R3 = R(1+GF eps),
    R4 = R(1-GF eps). Surface strain eps = c w''; V = G * bridge output. The quarter bridge is
    linear only for GF eps << 1, here GF eps = 2e-6."""
    gf, vex, gain, c, curvature = 2.1, 5.0, 500.0, 0.5e-3, 2e-3
    d = gf * c * curvature
    r1, r2, r3, r4 = {
        "quarter": (1 + d, 1, 1, 1),
        "half": (1 + d, 1 - d, 1, 1),
        "full": (1 + d, 1 - d, 1 + d, 1 - d),
    }[bridge]
    exact = gain * vex * (r1 / (r1 + r2) - r4 / (r3 + r4))
    k_s = strain_gauge_gain(gf, vex, gain, c, bridge=bridge)
    assert k_s * curvature == pytest.approx(exact, rel=1e-5)


@pytest.mark.parametrize("width", [B, B / 2])
def test_pin_force_pair_gives_crawley_de_luis_surface_strain(width):
    """Crawley & de Luis (1987), perfect bond: surface strain of the beam under a symmetric pair
    driven in bending is 6 Lambda / (psi + 6), psi = E_b b t_b / (E_p b_p t_p) (the widths enter
    through the force balance F = E_p b_p t_p (Lambda - eps), M = F t_b, eps = 6 M / (E_b b t_b^2))."""
    bm = beam()
    patch = PiezoPatch(BM532, 0.1, 0.125, width)
    psi = E_AL * B * T_B / (BM532.young * width * BM532.thickness)
    lam = BM532.free_strain(1.0)
    surface = curvature_per_volt(bm, patch, model="pin_force") * T_B / 2
    assert surface == pytest.approx(6 * lam / (psi + 6), rel=1e-12)


def test_pin_force_single_patch_bending_strain():
    """One patch, force F at the bond line: beam extension F/(E_b b t_b) plus bending
    6 F/(E_b b t_b^2) at the surface; F = E_p b t_p (Lambda - eps_surface) gives
    F = E_p b t_p Lambda psi/(psi + 4), so the bending part of the surface strain is
    kappa t_b/2 = 3 Lambda / (psi + 4)."""
    bm = beam()
    patch = PiezoPatch(BM532, 0.1, 0.125, B)
    psi = E_AL * T_B / (BM532.young * BM532.thickness)
    lam = BM532.free_strain(1.0)
    surface = curvature_per_volt(bm, patch, faces="one", model="pin_force") * T_B / 2
    assert surface == pytest.approx(3 * lam / (psi + 4), rel=1e-12)


def test_euler_bernoulli_pair_closed_form():
    """Consistent strain through beam and pair: kappa (EI_b + EI_p) = E_p b t_p (t_b + t_p) Lambda,
    EI_p = (2/3) E_p b ((t_b/2 + t_p)^3 - (t_b/2)^3). Dividing by E_p b t_p t_b^2 / 12, with
    T = t_b / t_p: kappa t_b / 2 = 6 (1 + 1/T) Lambda / (psi + 6 + 12/T + 8/T^2)."""
    bm = beam()
    patch = PiezoPatch(BM532, 0.1, 0.125, B)
    psi = E_AL * T_B / (BM532.young * BM532.thickness)
    ratio = T_B / BM532.thickness
    lam = BM532.free_strain(1.0)
    surface = curvature_per_volt(bm, patch) * T_B / 2
    assert surface == pytest.approx(6 * (1 + 1 / ratio) * lam / (psi + 6 + 12 / ratio + 8 / ratio**2), rel=1e-12)


def test_euler_bernoulli_pair_on_a_beam_of_the_patch_material():
    """E_p = E_b: the laminate is one homogeneous beam of depth t_b + 2 t_p, stiffness
    E b (t_b + 2 t_p)^3 / 12, loaded by the eigenstrain moment E b t_p (t_b + t_p) Lambda."""
    pzt = PiezoMaterial(d31=-270e-12, young=E_AL, thickness=0.5e-3)
    bm = beam()
    patch = PiezoPatch(pzt, 0.0, 0.05, B)
    lam = pzt.free_strain(1.0)
    tp = pzt.thickness
    expected = E_AL * B * tp * (T_B + tp) * lam / (E_AL * B * (T_B + 2 * tp) ** 3 / 12)
    assert curvature_per_volt(bm, patch) == pytest.approx(expected, rel=1e-12)


def test_euler_bernoulli_single_patch_is_timoshenkos_bimetal():
    """Timoshenko (1925) bi-layer with mismatch strain Lambda, thicknesses t1, t2, moduli E1, E2:
    kappa = 6 Lambda (1 + m)^2 / (h (3 (1 + m)^2 + (1 + m n)(m^2 + 1/(m n)))), m = t1/t2,
    n = E1/E2, h = t1 + t2."""
    bm = beam()
    patch = PiezoPatch(BM532, 0.1, 0.125, B)
    lam = BM532.free_strain(1.0)
    m, n, h = T_B / BM532.thickness, E_AL / BM532.young, T_B + BM532.thickness
    kappa = 6 * lam * (1 + m) ** 2 / (h * (3 * (1 + m) ** 2 + (1 + m * n) * (m**2 + 1 / (m * n))))
    assert curvature_per_volt(bm, patch, faces="one") == pytest.approx(kappa, rel=1e-10)


@pytest.mark.parametrize(
    "faces, model, arm",
    [
        ("both", "euler_bernoulli", T_B + BM532.thickness),
        ("both", "pin_force", T_B),
        ("one", "euler_bernoulli", (T_B + BM532.thickness) / 2),
        ("one", "pin_force", T_B / 2),
    ],
)
def test_rigid_beam_limit_is_the_blocked_force_times_its_arm(faces, model, arm):
    """psi -> infinity: the patch cannot strain, each one pushes with its blocked force
    E_p b_p t_p Lambda, acting at the patch mid-plane (Euler-Bernoulli, lever (t_b + t_p)/2) or at
    the bond line (pin force, t_b/2); a pair doubles it. |M| = blocked force * total arm."""
    bm = beam(young=E_AL * 1e12)
    patch = PiezoPatch(BM532, 0.1, 0.125, 0.02)
    blocked = BM532.young * 0.02 * BM532.thickness * BM532.free_strain(1.0)
    # M = EI_b w'' = -EI_b kappa: an extending +z patch (Lambda > 0) gives M < 0.
    assert patch_moment_per_volt(bm, patch, faces=faces, model=model) == pytest.approx(-blocked * arm, rel=1e-9)


def test_moment_sign_follows_d31():
    """+V contracts a BM532 patch (d31 < 0), compressing the +z face: w'' > 0, M > 0; PVDF
    (d31 > 0) bends the other way."""
    bm = beam()
    assert patch_moment_per_volt(bm, PiezoPatch(BM532, 0.0, 0.0254, 0.0254)) > 0
    assert patch_moment_per_volt(bm, PiezoPatch(PVDF, 0.0, 0.0254, 0.0254)) < 0


def test_patch_sensor_under_uniform_curvature():
    """w = k0 x^2 / 2, w'' = k0 on the patch: Q = -e31 b_p z k0 (x2 - x1); V = Q / (eps33 A / t_p)."""
    mat = PiezoMaterial(d31=-270e-12, young=6.3e10, thickness=0.254e-3, permittivity=3000 * EPS0)
    patch = PiezoPatch(mat, 0.2, 0.2254, 6.35e-3)
    z, k0 = T_B / 2 + mat.thickness / 2, 0.05
    q = patch_sensor_charge(patch, z, k0 * 0.2, k0 * 0.2254)
    expected_q = -(-270e-12 * 6.3e10) * 6.35e-3 * z * k0 * (0.2254 - 0.2)
    assert q == pytest.approx(expected_q, rel=1e-12)
    c_p = 3000 * EPS0 * (0.0254 * 6.35e-3) / 0.254e-3
    assert patch_sensor_voltage(patch, z, k0 * 0.2, k0 * 0.2254) == pytest.approx(expected_q / c_p, rel=1e-12)
    given = PiezoPatch(mat, 0.2, 0.2254, 6.35e-3, capacitance=10e-9)
    assert patch_sensor_voltage(given, z, k0 * 0.2, k0 * 0.2254) == pytest.approx(expected_q / 10e-9, rel=1e-12)


def test_patch_capacitance_needs_a_source():
    with pytest.raises(ValueError, match="capacitance"):
        PiezoPatch(PVDF, 0.0, 0.1, 0.01).electrical_capacitance


def test_patch_charge_equals_the_film_integral_over_its_span():
    """Fundamental theorem: integral_{x1}^{x2} w'' dx = w'(x2) - w'(x1), here w = sin(k x)."""
    k, x1, x2, z = 7.0, 0.1, 0.4, 2e-3
    patch = PiezoPatch(PVDF, x1, x2, 0.01)
    x = np.linspace(x1, x2, 2001)
    film = pvdf_charge(x, np.full_like(x, 0.01), -(k**2) * np.sin(k * x), z, PVDF.e31)
    slab = patch_sensor_charge(patch, z, k * math.cos(k * x1), k * math.cos(k * x2))
    assert film == pytest.approx(slab, rel=1e-10)


def clamped_free_curvatures(length, n_modes, x):
    """phi_i = cosh bx - cos bx - s_i (sinh bx - sin bx), s_i = (cosh bL + cos bL)/(sinh bL + sin bL),
    cos(bL) cosh(bL) = -1; phi_i'' = b^2 (cosh bx + cos bx - s_i (sinh bx + sin bx)).
    Returns (beta_i, phi_i''(x)); this normalisation has integral phi_i^2 dx = L."""
    roots = [brentq(lambda u: math.cos(u) * math.cosh(u) + 1, (i - 1) * math.pi, i * math.pi)
             for i in range(1, n_modes + 1)]
    betas = np.array(roots) / length
    curv = []
    for b in betas:
        bl = b * length
        s = (math.cosh(bl) + math.cos(bl)) / (math.sinh(bl) + math.sin(bl))
        curv.append(b**2 * (np.cosh(b * x) + np.cos(b * x) - s * (np.sinh(b * x) + np.sin(b * x))))
    return betas, np.array(curv)


@pytest.mark.parametrize("i", [0, 1, 2, 3])
def test_modal_pvdf_sensor_sees_only_its_mode(i):
    """The LSM paper's eqs. 1-3 on a clamped-free beam, electrode b = b_max phi_i'' / max|phi_i''|.
    With w'' = phi_j'': Q_ij = -z e31 b_max / max|phi_i''| * integral phi_i'' phi_j'' dx.
    Integrating by parts twice (phi = phi' = 0 at the root, phi'' = phi''' = 0 at the tip),
    integral phi_i'' phi_j'' = integral phi_i phi_j'''' = b_j^4 L delta_ij, and max|phi_i''| =
    phi_i''(0) = 2 b_i^2, so Q_ii = -z e31 b_max b_i^2 L / 2 and Q_ij = 0 for j != i.
    phi_i'' solves the free-clamped mode problem, so it has i-1 interior zeros: i-1 polarity flips.
    Simpson's relative error on 4000 intervals is ~ (2 b_4 h)^4 / 180 ~ 1e-11."""
    length, z, b_max = 0.736, T_B / 2 + PVDF.thickness / 2, B / 2
    x = np.linspace(0.0, length, 4001)
    betas, curv = clamped_free_curvatures(length, 4, x)
    b = modal_electrode_width(curv[i], b_max)
    assert np.max(np.abs(b)) == pytest.approx(b_max, rel=1e-15)
    assert np.count_nonzero(np.diff(np.sign(b[:-1]))) == i  # b(L) = 0 exactly: left out
    q = pvdf_charge(x, b, curv, z, PVDF.e31)
    q_ii = -z * PVDF.e31 * b_max * betas[i] ** 2 * length / 2
    assert q[i] == pytest.approx(q_ii, rel=1e-9)
    assert np.all(np.abs(np.delete(q, i)) < 1e-9 * abs(q_ii))


def test_follower_corner_is_1_over_2pi_rc():
    """The LSM paper: sensor 1B (31 nF, Table 2) into a 1 MOhm instrument has a corner of
    "approximately 5 Hz": 1/(2 pi 1e6 31e-9) = 5.13 Hz."""
    fc = follower_corner_hz(1e6, 31e-9)
    assert fc == pytest.approx(1 / (2 * math.pi * 1e6 * 31e-9), rel=1e-15)
    assert round(fc) == 5


def test_invalid_inputs():
    with pytest.raises(ValueError, match="x2 > x1"):
        PiezoPatch(PVDF, 0.3, 0.1, 0.01)
    with pytest.raises(ValueError, match="faces"):
        patch_moment_per_volt(beam(), PiezoPatch(BM532, 0.0, 0.01, 0.01), faces="top")
    with pytest.raises(ValueError, match="bridge"):
        strain_gauge_gain(2.0, 5.0, 1.0, 1e-3, bridge="double")
