"""Analytic Euler–Bernoulli modes against textbook values, limits, orthogonality and an
independent finite-element model (the LSM paper's eq. 4-7 for the hub and payload)."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import simpson

from flexlink.analytic import Clamped, Free, Hub, Pinned, Sliding, TipBody, _roots, modes
from flexlink.beam import Beam, Material, Rectangle

# Unit beam L = 1, EI = 1, mu = 1: section 1 (bending) x 12, I = 12 / 12, A = 12, rho = 1/12.
UNIT = Beam(1.0, Material(1.0, 1.0 / 12.0), Rectangle(1.0, 12.0))

# The LSM paper's Table 1: aluminium strip 0.736 m x 76 mm x 3.18 mm, bending through its thickness.
SEED = Beam(0.736, Material(68.9e9, 2710.0, 0.33), Rectangle(3.18e-3, 0.076), plate=True)
SEED_HUB = Hub(0.0253, 0.153)
SEED_TIP = TipBody(4.398, 0.03, 0.324)


def test_unit_beam():
    assert UNIT.EI == pytest.approx(1.0) and UNIT.mu == pytest.approx(1.0)


# Textbook beta L (Blevins, Formulas for Natural Frequency and Mode Shape, single-span beams).
PI = math.pi
CLASSICAL = [
    (Clamped(), Free(), [1.875104, 4.694091, 7.854757], 0),
    (Free(), Clamped(), [1.875104, 4.694091, 7.854757], 0),
    (Pinned(), Pinned(), [PI, 2 * PI, 3 * PI, 4 * PI], 0),
    (Free(), Free(), [4.730041, 7.853205, 10.995608], 2),
    (Clamped(), Clamped(), [4.730041, 7.853205], 0),
    (Clamped(), Pinned(), [3.926602, 7.068583], 0),
    (Pinned(), Free(), [3.926602, 7.068583], 1),
    (Clamped(), Sliding(), [2.365020, 5.497804], 0),
    (Sliding(), Free(), [2.365020, 5.497804], 1),
    (Sliding(), Sliding(), [PI, 2 * PI], 1),
    (Pinned(), Sliding(), [PI / 2, 3 * PI / 2], 0),
]


@pytest.mark.parametrize("root, tip, expected, rigid", CLASSICAL)
def test_classical_beta_l(root, tip, expected, rigid):
    """Tabulated to 6 decimals, so agreement to 1e-6."""
    m = modes(UNIT, root, tip, len(expected))
    assert m.rigid_modes == rigid
    np.testing.assert_allclose(m.beta_l, expected, rtol=0, atol=1e-6)
    np.testing.assert_allclose(m.omega, m.beta**2 * math.sqrt(UNIT.EI / UNIT.mu), rtol=1e-15)
    np.testing.assert_allclose(m.hz, m.omega / (2 * PI), rtol=1e-15)


def test_high_modes_follow_the_asymptotes():
    """cos b cosh b = -1 (clamped-free) gives b_k = b0 + (-1)^(k+1) / cosh b0 + O(e^(-2 b0)),
    b0 = (2k - 1) pi / 2; pinned-pinned is exactly k pi. 60 modes: none missed, no overflow."""
    k = np.arange(1, 61)
    b0 = (2 * k - 1) * PI / 2
    cf = modes(UNIT, Clamped(), Free(), 60).beta_l
    first_order = b0 + (-1.0) ** (k + 1) / np.cosh(b0)
    np.testing.assert_allclose(cf[4:], first_order[4:], rtol=0, atol=1e-10)  # e^(-2 b0) ~ 1e-12
    assert abs(cf[9] - 19 * PI / 2) < 1e-11
    np.testing.assert_allclose(modes(UNIT, Pinned(), Pinned(), 60).beta_l, k * PI, rtol=1e-13)


def test_tip_mass_blevins():
    """Clamped-free, m_t = mu L: beta L = 1.24792 (Blevins); m_t = 0 is clamped-free."""
    assert modes(UNIT, Clamped(), TipBody(1.0), 1).beta_l[0] == pytest.approx(1.24792, abs=5e-6)
    plain = modes(UNIT, Clamped(), Free(), 4).beta_l
    np.testing.assert_allclose(modes(UNIT, Clamped(), TipBody(0.0), 4).beta_l, plain, rtol=1e-13)


def test_heavy_tip_mass_limit():
    """m_t = 1e6 mu L: omega_1^2 = 3 EI / ((m_t + 33/140 mu L) L^3) (Rayleigh, static shape, exact
    to O(1/m_t^2)); higher modes see a pinned tip, clamped-pinned to O(1/m_t)."""
    ratio = 1e6
    m = modes(UNIT, Clamped(), TipBody(ratio), 3)
    assert m.beta_l[0] ** 4 == pytest.approx(3.0 / (ratio + 33.0 / 140.0), rel=1e-9)
    np.testing.assert_allclose(m.beta_l[1:], [3.926602, 7.068583], rtol=0, atol=1e-6 + 10 / ratio)


def test_hub_limits():
    """The LSM paper's eq. 5: I_h -> infinity clamps the root, I_h = a_h = 0 pins it; a locked hub is
    clamped. The shifts are first order in 1/I_h and I_h: a tenfold change scales them tenfold."""
    clamped_free = modes(UNIT, Clamped(), Free(), 3).beta_l
    pinned_free = modes(UNIT, Pinned(), Free(), 3).beta_l

    heavy = {J: modes(UNIT, Hub(J, 0.2), Free(), 3) for J in (1e5, 1e6)}
    assert heavy[1e6].rigid_modes == 1
    np.testing.assert_allclose(heavy[1e6].beta_l, clamped_free, rtol=1e-5)
    shift = {J: m.beta_l - clamped_free for J, m in heavy.items()}
    np.testing.assert_allclose(shift[1e5] / shift[1e6], 10.0, rtol=1e-2)

    bare = modes(UNIT, Hub(0.0, 0.0), Free(), 3)
    assert bare.rigid_modes == 1
    np.testing.assert_allclose(bare.beta_l, pinned_free, rtol=1e-13)
    light = {J: modes(UNIT, Hub(J), Free(), 3).beta_l - pinned_free for J in (1e-8, 1e-7)}
    np.testing.assert_allclose(light[1e-7] / light[1e-8], 10.0, rtol=1e-2)


def test_locked_hub_is_clamped():
    locked = modes(UNIT, Hub(5.0, 0.3, locked=True), TipBody(2.0, 0.1, 0.5), 4)
    clamped = modes(UNIT, Clamped(), TipBody(2.0, 0.1, 0.5), 4)
    assert locked.rigid_modes == clamped.rigid_modes == 0
    np.testing.assert_allclose(locked.beta_l, clamped.beta_l, rtol=1e-14)
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(locked.phi(x), clamped.phi(x), atol=1e-12)


# ---- independent finite-element model --------------------------------------------------------


def fe_frequencies(beam, root, tip, elements=40):
    """Cubic-Hermite beam elements with consistent mass (w, w' per node); hub rotor and payload
    as lumped inertia, w(0) = a_h w'(0) imposed by substitution; omega [rad/s], ascending."""
    L, EI, mu = beam.length, beam.EI, beam.mu
    h = L / elements
    ke = EI / h**3 * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]
    )
    me = mu * h / 420 * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
         [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]]
    )
    size = 2 * (elements + 1)
    K, M = np.zeros((size, size)), np.zeros((size, size))
    for e in range(elements):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += ke
        M[s, s] += me
    if isinstance(tip, TipBody):  # T = 1/2 m (w + a w')^2 + 1/2 (I_t - m a^2) w'^2
        m, a = tip.mass, tip.offset
        M[-2:, -2:] += [[m, m * a], [m * a, tip.inertia]]
    T = np.eye(size)
    if isinstance(root, Hub) and not root.locked:
        M[1, 1] += root.inertia
        T = T[:, 1:]
        T[0, 0] = root.offset  # w0 = a_h theta
    elif isinstance(root, (Clamped, Hub)):
        T = T[:, 2:]
    elif isinstance(root, Pinned):
        T = T[:, 1:]
    w2 = scipy.linalg.eigh(T.T @ K @ T, T.T @ M @ T, eigvals_only=True)
    return np.sqrt(np.clip(w2, 0.0, None))


FE_CASES = [
    (SEED, SEED_HUB, SEED_TIP),
    (SEED, Hub(0.0253, 0.153, locked=True), SEED_TIP),
    (UNIT, Hub(0.3, 0.5), TipBody(2.0, 0.2, 0.5)),
    (UNIT, Pinned(), TipBody(1.0, -0.1, 0.05)),
    (UNIT, Clamped(), TipBody(0.5, 0.3, 0.2)),
]


@pytest.mark.parametrize("beam, root, tip", FE_CASES)
def test_agrees_with_finite_elements(beam, root, tip):
    m = modes(beam, root, tip, 4)
    fe = fe_frequencies(beam, root, tip)
    assert np.all(fe[: m.rigid_modes] < 1e-3 * fe[m.rigid_modes])
    np.testing.assert_allclose(m.omega, fe[m.rigid_modes : m.rigid_modes + 4], rtol=1e-3)


def test_seed_002_test_article():
    """The LSM paper's Table 1. Printed for comparison with its Table 3 (measured 2.02, 9.4, 34.8 Hz,
    free hub); asserted: locking the hub adds one constraint, so the locked frequencies interlace
    the free ones (rigid mode counted): f_k(locked) <= f_k(free, elastic) <= f_(k+1)(locked)."""
    free = modes(SEED, SEED_HUB, SEED_TIP, 4)
    locked = modes(SEED, Hub(0.0253, 0.153, locked=True), SEED_TIP, 4)
    print(f"\nthe LSM paper free hub   [Hz]: {np.round(free.hz[:3], 3)}")
    print(f"the LSM paper locked hub [Hz]: {np.round(locked.hz[:3], 3)}")
    assert free.rigid_modes == 1 and locked.rigid_modes == 0
    assert np.all(locked.hz[:3] <= free.hz[:3]) and np.all(free.hz[:3] <= locked.hz[1:4])


# ---- orthogonality, boundary conditions, ODE ------------------------------------------------

SHAPE_CASES = [
    (UNIT, Clamped(), Free()),
    (UNIT, Free(), Free()),
    (UNIT, Pinned(), Sliding()),
    (UNIT, Sliding(), TipBody(0.7, 0.1, 0.2)),
    (UNIT, Hub(0.4, 0.25), Free()),
    (UNIT, Hub(0.4, 0.25), Clamped()),
    (UNIT, Hub(0.3, 0.5), TipBody(2.0, 0.2, 0.5)),
    (SEED, SEED_HUB, SEED_TIP),
]


def inner(beam, root, tip, u, v, x):
    """Kinetic-energy inner product (the LSM paper's eq. 6) of u = (f, f') and v = (g, g') sampled on x:
    Simpson's rule for the beam plus the hub and payload terms."""
    (f, df), (g, dg) = u, v
    value = beam.mu * simpson(f * g, x=x)
    if isinstance(root, Hub) and not root.locked:
        value += root.inertia * df[0] * dg[0]
    if isinstance(tip, TipBody):
        m, a = tip.mass, tip.offset
        value += m * (f[-1] + a * df[-1]) * (g[-1] + a * dg[-1])
        value += (tip.inertia - m * a * a) * df[-1] * dg[-1]
    return value


@pytest.mark.parametrize("beam, root, tip", SHAPE_CASES)
def test_mass_orthonormal(beam, root, tip):
    m = modes(beam, root, tip, 5)
    x = np.linspace(0, beam.length, 4001)
    shapes = list(zip(m.phi(x), m.dphi(x)))
    gram = np.array([[inner(beam, root, tip, u, v, x) for v in shapes] for u in shapes])
    np.testing.assert_allclose(gram, np.eye(5), atol=1e-8)


def rigid_shapes(beam, root, tip):
    """Zero-frequency shapes (value, slope) as functions of x."""
    L = beam.length
    if isinstance(root, Hub) and isinstance(tip, (Free, TipBody)):  # the LSM paper's eq. 7: rotation
        return [(lambda x: x + root.offset, np.ones_like)]
    shapes = {
        (Free, Free): [(np.ones_like, np.zeros_like), (lambda x: x - L / 2, np.ones_like)],
        (Pinned, Free): [(lambda x: x, np.ones_like)],
        (Sliding, Free): [(np.ones_like, np.zeros_like)],
        (Sliding, TipBody): [(np.ones_like, np.zeros_like)],
    }
    return shapes.get((type(root), type(tip)), [])


@pytest.mark.parametrize("beam, root, tip", SHAPE_CASES)
def test_elastic_modes_orthogonal_to_rigid_modes(beam, root, tip):
    m = modes(beam, root, tip, 5)
    rigid = rigid_shapes(beam, root, tip)
    assert m.rigid_modes == len(rigid)
    x = np.linspace(0, beam.length, 4001)
    shapes = list(zip(m.phi(x), m.dphi(x)))
    for shape, slope in rigid:
        r = (shape(x), slope(x))
        norm = math.sqrt(inner(beam, root, tip, r, r, x))
        overlaps = [inner(beam, root, tip, r, u, x) / norm for u in shapes]
        np.testing.assert_allclose(overlaps, 0.0, atol=1e-8)


def end_conditions(end, beam, omega):
    """The LSM paper's eq. (5) with w_tt = -omega^2 w, as lists of (coefficient, derivative order)."""
    EI, w2 = beam.EI, omega**2
    if isinstance(end, Hub) and end.locked:
        end = Clamped()
    if isinstance(end, Hub):
        a, J = end.offset, end.inertia  # I_h theta_tt = EI w''(0) - a_h EI w'''(0), theta = w'(0)
        return [[(1, 0), (-a, 1)], [(EI, 2), (-a * EI, 3), (w2 * J, 1)]]
    if isinstance(end, TipBody):
        m, a, J = end.mass, end.offset, end.inertia
        return [[(EI, 3), (w2 * m, 0), (w2 * m * a, 1)], [(EI, 2), (-w2 * J, 1), (-w2 * m * a, 0)]]
    orders = {Clamped: (0, 1), Pinned: (0, 2), Free: (2, 3), Sliding: (1, 3)}[type(end)]
    return [[(1, k)] for k in orders]


@pytest.mark.parametrize("beam, root, tip", SHAPE_CASES)
def test_boundary_conditions(beam, root, tip):
    """Residual of each condition < 1e-9 of the size of its terms (phi^(k) ~ beta^k max|phi|)."""
    m = modes(beam, root, tip, 5)
    ends = np.array([0.0, beam.length])
    derivs = np.stack([m.phi(ends), m.dphi(ends), m.ddphi(ends), m.dddphi(ends)])  # (k, mode, end)
    amplitude = np.abs(m.phi(np.linspace(0, beam.length, 501))).max(axis=1)
    for i in range(5):
        for end, side in ((root, 0), (tip, 1)):
            for condition in end_conditions(end, beam, m.omega[i]):
                residual = sum(c * derivs[k, i, side] for c, k in condition)
                size = sum(abs(c) * m.beta[i] ** k for c, k in condition) * amplitude[i]
                assert abs(residual) < 1e-9 * size


@pytest.mark.parametrize("beam, root, tip", SHAPE_CASES)
def test_shapes_solve_the_beam_equation(beam, root, tip):
    """Central differences (step 1e-5 L, error ~ (beta h)^2 / 6): phi' = d phi, phi'' = d phi',
    phi''' = d phi'', beta^4 phi = d phi'''."""
    m = modes(beam, root, tip, 5)
    L, h = beam.length, 1e-5 * beam.length
    x = np.linspace(0.01 * L, 0.99 * L, 97)
    funcs = [m.phi, m.dphi, m.ddphi, m.dddphi]
    for k in range(4):
        fd = (funcs[k](x + h) - funcs[k](x - h)) / (2 * h)
        exact = funcs[k + 1](x) if k < 3 else m.beta[:, None] ** 4 * m.phi(x)
        scale = m.beta[:, None] ** (k + 1) * np.abs(m.phi(x)).max(axis=1, keepdims=True)
        assert np.all(np.abs(fd - exact) < 1e-7 * scale)


def test_textbook_end_values_of_normalised_modes():
    """Mass-normalised (mu L = 1) clamped-free and free-free modes have |phi| = 2 at free ends."""
    ends = np.array([0.0, 1.0])
    np.testing.assert_allclose(modes(UNIT, Clamped(), Free(), 8).phi(ends)[:, 1], 2.0, rtol=1e-10)
    free = modes(UNIT, Free(), Free(), 8).phi(ends)
    np.testing.assert_allclose(np.abs(free), 2.0, rtol=1e-10)


def test_sign_convention():
    """phi(L) > 0; at a pinned tip phi'(L) > 0; at a clamped tip phi''(L) > 0."""
    tip = np.array([UNIT.length])
    assert np.all(modes(UNIT, Hub(0.3, 0.5), TipBody(2.0, 0.2, 0.5), 6).phi(tip) > 0)
    pinned = modes(UNIT, Clamped(), Pinned(), 6)
    assert np.all(np.abs(pinned.phi(tip)) < 1e-12) and np.all(pinned.dphi(tip) > 0)
    clamped = modes(UNIT, Free(), Clamped(), 6)
    assert np.all(np.abs(clamped.dphi(tip)) < 1e-11 * clamped.beta[:, None])
    assert np.all(clamped.ddphi(tip) > 0)


# ---- projection ------------------------------------------------------------------------------


@pytest.mark.parametrize("beam, root, tip", [(UNIT, Clamped(), Free()), (SEED, SEED_HUB, SEED_TIP)])
def test_project_recovers_modal_coordinates(beam, root, tip):
    m = modes(beam, root, tip, 6)
    x = np.linspace(0, beam.length, 50)
    phi = m.phi(x)
    for j in range(3):
        np.testing.assert_allclose(m.project(x, phi[j]), np.eye(6)[j], atol=1e-4)
    mix = m.project(x, 0.3 * phi[0] - 0.7 * phi[2])
    np.testing.assert_allclose(mix, [0.3, 0, -0.7, 0, 0, 0], atol=1e-4)


def test_project_ignores_the_rigid_mode():
    """Elastic coordinates of the hub rotation x + a_h are zero (the LSM paper's eq. 7)."""
    m = modes(SEED, SEED_HUB, SEED_TIP, 3)
    x = np.linspace(0, SEED.length, 50)
    rotation = x + SEED_HUB.offset
    r = (rotation, np.ones_like(x))
    norm = math.sqrt(inner(SEED, SEED_HUB, SEED_TIP, r, r, x))
    np.testing.assert_allclose(m.project(x, rotation) / norm, 0.0, atol=1e-8)


# ---- root isolation and input validation ---------------------------------------------------


def test_near_double_root_pair_is_split():
    """(b - 1)(b - 1.001) keeps one sign on a grid of step 0.05: both roots must still be found."""
    f = lambda b: (b - 1.0) * (b - 1.001)  # noqa: E731
    grid = np.arange(0.5017, 1.5, 0.05)
    assert np.all(f(grid) > 0)
    np.testing.assert_allclose(_roots(f, grid, f(grid)), [1.0, 1.001], atol=1e-12)


CF = modes(UNIT, Clamped(), Free(), 2)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: modes(UNIT, Clamped(), Free(), 0), "n must be"),
        (lambda: modes(UNIT, Clamped(), Free(), 2.0), "n must be"),
        (lambda: modes(UNIT, Clamped(), Hub(1.0), 2), "Hub is a root"),
        (lambda: modes(UNIT, TipBody(1.0), Free(), 2), "TipBody is a tip"),
        (lambda: modes(UNIT, Clamped(), "free", 2), "tip must be"),
        (lambda: modes(UNIT, Clamped(), TipBody(2e6), 2), "too heavy"),
        (lambda: Hub(-1.0), "Hub inertia"),
        (lambda: Hub(1.0, -0.1), "Hub offset"),
        (lambda: TipBody(-1.0), "TipBody mass"),
        (lambda: TipBody(1.0, 0.5, 0.2), "inertia about the attachment"),
        (lambda: TipBody(1.0, math.nan), "offset must be finite"),
        (lambda: CF.phi(np.array([1.5])), r"\[0, L\]"),
        (lambda: CF.project(np.linspace(0, 0.9, 10), np.zeros(10)), "from 0 to L"),
    ],
)
def test_invalid_input(call, message):
    with pytest.raises(ValueError, match=message):
        call()
