"""Analytic Euler–Bernoulli modes of a uniform beam 0 <= x <= L with general end conditions.

Free vibration EI w'''' + mu w_tt = 0 (the LSM paper's eq. 4, D written EI) separates into
phi'''' = beta^4 phi with omega = beta^2 sqrt(EI / mu). Each end imposes two linear conditions
on (phi, phi', phi'', phi''') there; the end bodies follow the LSM paper's eq. (5) with
w_tt = -omega^2 w:

* Hub (root): phi(0) = a_h phi'(0) and EI (phi''(0) - a_h phi'''(0)) = -omega^2 I_h phi'(0);
  w is measured from the line through the rotation axis, so the hub angle is theta = w'(0).
* TipBody (tip): EI phi'''(L) = -omega^2 m_t (phi(L) + a_t phi'(L)) and
  EI phi''(L) = omega^2 (I_t phi'(L) + m_t a_t phi(L)).

Both follow from T = 1/2 I_h theta_t^2 + 1/2 int mu w_t^2 dx + 1/2 m_t (w_t + a_t w_t')^2(L)
+ 1/2 (I_t - m_t a_t^2) w_t'(L)^2 and V = 1/2 int EI w''^2 dx, the kinetic energy whose inner
product makes the modes orthogonal (the LSM paper's eq. 6).

The solution is written in the bounded basis cos(b xi), sin(b xi), exp(-b xi), exp(-b (1 - xi))
with xi = x / L and b = beta L, so the 4 x 4 characteristic matrix never overflows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from flexlink.beam import Beam


def _check_nonnegative(**values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class Clamped:
    """phi = phi' = 0."""


@dataclass(frozen=True)
class Pinned:
    """phi = phi'' = 0."""


@dataclass(frozen=True)
class Free:
    """phi'' = phi''' = 0 (no moment, no shear)."""


@dataclass(frozen=True)
class Sliding:
    """phi' = phi''' = 0 (zero slope, zero shear)."""


@dataclass(frozen=True)
class Hub:
    """Root only: rigid rotor turning about an axis fixed in space (the LSM paper's eq. 5).

    ``inertia`` I_h about the axis [kg m^2]; ``offset`` a_h from the axis to the beam root [m];
    a ``locked`` hub is a clamped root (the LSM paper's cantilever frequencies). A ``stiffness`` k_d
    holds the hub to the ground (a drive's torsional compliance, its motor side held):
    EI (phi''(0) - a_h phi'''(0)) = (k_d - omega^2 I_h) phi'(0).
    """

    inertia: float
    offset: float = 0.0
    locked: bool = False
    stiffness: float = 0.0  # N m/rad: a torsional spring from the hub to the ground

    def __post_init__(self):
        _check_nonnegative(**{"Hub inertia": self.inertia, "Hub offset": self.offset,
                              "Hub stiffness": self.stiffness})


@dataclass(frozen=True)
class TipBody:
    """Tip only (x = L): rigid payload (the LSM paper's eq. 5).

    ``mass`` m_t [kg]; ``offset`` a_t from the attachment point to the payload centre of mass,
    along the beam axis [m]; ``inertia`` I_t about the attachment point [kg m^2], which cannot be
    below m_t a_t^2 (the inertia about the centre of mass, I_t - m_t a_t^2, is >= 0).
    """

    mass: float
    offset: float = 0.0
    inertia: float = 0.0

    def __post_init__(self):
        _check_nonnegative(**{"TipBody mass": self.mass, "TipBody inertia": self.inertia})
        if not math.isfinite(self.offset):
            raise ValueError(f"TipBody offset must be finite, got {self.offset!r}")
        if self.inertia < self.mass * self.offset**2:
            raise ValueError(
                "TipBody inertia about the attachment point must be >= mass * offset^2 "
                f"(= {self.mass * self.offset**2!r}), got {self.inertia!r}"
            )


@dataclass(frozen=True)
class Spring:
    """Root only: a compliant clamp, a rotational spring ``stiffness`` k [N m/rad] and
    optionally a translational one ``translational`` k_t [N/m] (None: no translation):
    EI phi''(0) = k phi'(0) and (EI phi'')'(0) = -k_t phi(0) (the natural conditions of
    V = 1/2 int EI w''^2 dx + 1/2 k w'(0)^2 + 1/2 k_t w(0)^2); k -> inf is clamped, k -> 0 pinned."""

    stiffness: float
    translational: float | None = None

    def __post_init__(self):
        _check_nonnegative(**{"Spring stiffness": self.stiffness})
        if self.translational is not None:
            _check_nonnegative(**{"Spring translational": self.translational})


End = Clamped | Pinned | Free | Sliding | Hub | TipBody | Spring

_CLASSICAL = {
    Clamped: ((1, 0, 0, 0), (0, 1, 0, 0)),
    Pinned: ((1, 0, 0, 0), (0, 0, 1, 0)),
    Free: ((0, 0, 1, 0), (0, 0, 0, 1)),
    Sliding: ((0, 1, 0, 0), (0, 0, 0, 1)),
}


def _conditions(end: End, beam: Beam, b: np.ndarray) -> np.ndarray:
    """Rows (..., 2, 4) acting on (phi, phi_xi, phi_xixi, phi_xixixi) at the end, b = beta L.

    The LSM paper's eq. (5) in xi = x / L with omega^2 / EI = beta^4 / mu.
    """
    b = np.asarray(b, dtype=float)
    one, zero = np.ones_like(b), np.zeros_like(b)
    L, mu = beam.length, beam.mu
    if isinstance(end, Hub) and end.locked:
        end = Clamped()
    if type(end) in _CLASSICAL:
        rows = np.array(_CLASSICAL[type(end)], dtype=float)
        return np.broadcast_to(rows, b.shape + (2, 4)).copy()
    b4 = b**4
    if isinstance(end, Spring):
        k = end.stiffness * L / beam.EI
        shear = [one, zero, zero, zero] if end.translational is None else \
            [end.translational * L**3 / beam.EI * one, zero, zero, one]
        rows = [shear, [zero, -k * one, one, zero]]
        return np.moveaxis(np.array(rows), (0, 1), (-2, -1))
    if isinstance(end, Hub):
        a, J, k = end.offset / L, end.inertia / (mu * L**3), end.stiffness * L / beam.EI
        rows = [[one, -a * one, zero, zero], [zero, J * b4 - k, one, -a * one]]
    else:
        a, M, j = end.offset / L, end.mass / (mu * L), end.inertia / (mu * L**3)
        rows = [[M * b4, M * a * b4, zero, one], [-M * a * b4, -j * b4, one, zero]]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def _basis(b: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Scaled derivatives f_j^(k)(xi) / b^k, shape (4 k, 4 j, ...), of
    f = (cos b xi, sin b xi, exp(-b xi), exp(-b (1 - xi))), each bounded by 1 on [0, 1]."""
    b, xi = np.broadcast_arrays(np.asarray(b, float), np.asarray(xi, float))
    c, s = np.cos(b * xi), np.sin(b * xi)
    e1, e2 = np.exp(-b * xi), np.exp(-b * (1.0 - xi))
    return np.array([[c, s, e1, e2], [-s, c, -e1, e2], [-c, -s, e1, e2], [s, -c, -e1, e2]])


def _orthonormal_rows(rows: np.ndarray) -> np.ndarray:
    """Gram–Schmidt of the two rows of each (2, 4) block; the row space (the end condition) is
    unchanged and the determinant only gains a positive factor."""
    q1 = rows[..., 0, :] / np.linalg.norm(rows[..., 0, :], axis=-1, keepdims=True)
    r2 = rows[..., 1, :] - np.sum(q1 * rows[..., 1, :], axis=-1, keepdims=True) * q1
    q2 = r2 / np.linalg.norm(r2, axis=-1, keepdims=True)
    return np.stack([q1, q2], axis=-2)


def _characteristic(beam: Beam, root: End, tip: End, b: np.ndarray) -> np.ndarray:
    """Characteristic matrices (..., 4, 4): end conditions applied to the bounded basis.

    Conditions act on scaled derivatives phi_xi^(k) / b^k, so row entries are polynomials in b,
    orthonormalised per end: entries are O(1), continuous in b and free of poles.
    """
    b = np.asarray(b, dtype=float)
    scale = b[..., None, None] ** np.arange(4)
    blocks = []
    for end, xi in ((root, 0.0), (tip, 1.0)):
        q = _orthonormal_rows(_conditions(end, beam, b) * scale)
        blocks.append(q @ np.moveaxis(_basis(b, xi), (0, 1), (-2, -1)))
    return np.concatenate(blocks, axis=-2)


def _rigid_count(beam: Beam, root: End, tip: End) -> int:
    """Number of zero-frequency modes: cubics a + b xi + c xi^2 + d xi^3 (phi'''' = 0) meeting
    the end conditions at omega = 0."""
    p0 = np.diag([1.0, 1.0, 2.0, 6.0])
    p1 = np.array([[1, 1, 1, 1], [0, 1, 2, 3], [0, 0, 2, 6], [0, 0, 0, 6]], dtype=float)
    zero = np.zeros(())
    m0 = np.vstack([_conditions(root, beam, zero) @ p0, _conditions(tip, beam, zero) @ p1])
    return 4 - np.linalg.matrix_rank(m0)


_B_MIN = 1e-2  # lowest beta L searched: below it the beam is rigid for any practical purpose
_STEP = 0.05  # grid step in beta L, against a root spacing that tends to pi
_NULL_TOL = 1e-8  # sigma_min / sigma_max accepted at a root
_MAX_PAYLOAD = 1e6  # largest m_t / (mu L), I_t / (mu L^3): then beta_1 L >~ 0.025 > _B_MIN
_X_TOL = 1e-9  # relative slack on x = 0 and x = L for sampled positions


def _roots(f, grid: np.ndarray, values: np.ndarray) -> list[float]:
    """Simple roots of continuous f bracketed on ``grid`` (``values`` = f(grid)).

    A sign change brackets one root. A local minimum of |f| without a sign change may hide
    a near-double root pair: the signed extremum between the neighbours is located, and if f
    changes sign there it splits the pair into two brackets.
    """
    from scipy.optimize import brentq, minimize_scalar

    positive = values >= 0.0
    brackets = [(grid[k], grid[k + 1]) for k in np.flatnonzero(positive[:-1] != positive[1:])]
    mag = np.abs(values)
    for k in range(1, len(grid) - 1):
        quiet = positive[k - 1] == positive[k] == positive[k + 1]
        if quiet and mag[k] < mag[k - 1] and mag[k] < mag[k + 1]:
            sign = 1.0 if positive[k] else -1.0
            best = minimize_scalar(
                lambda b: sign * f(b),
                bounds=(grid[k - 1], grid[k + 1]),
                method="bounded",
                options={"xatol": 1e-13},
            )
            if sign * f(best.x) < 0.0:
                brackets += [(grid[k - 1], best.x), (best.x, grid[k + 1])]
    return sorted(brentq(f, a, c, xtol=1e-14, rtol=1e-15) for a, c in brackets)


def _validate(beam: Beam, root: End, tip: End, n: int) -> None:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    if not (beam.length > 0 and beam.EI > 0 and beam.mu > 0):
        raise ValueError("beam length, EI and mu must be > 0")
    for name, end in (("root", root), ("tip", tip)):
        if not isinstance(end, End):
            kinds = ", ".join(e.__name__ for e in End.__args__)
            raise ValueError(f"{name} must be one of {kinds}, got {end!r}")
    if isinstance(root, TipBody):
        raise ValueError("TipBody is a tip condition; it cannot be the root")
    if isinstance(tip, Spring):
        raise ValueError("Spring is a root condition; it cannot be the tip")
    if isinstance(tip, Hub):
        raise ValueError("Hub is a root condition; it cannot be the tip")
    if isinstance(tip, TipBody):
        ratios = (tip.mass / beam.mass, tip.inertia / (beam.mu * beam.length**3))
        if max(ratios) > _MAX_PAYLOAD:
            raise ValueError(
                f"TipBody too heavy for the beam (m_t / (mu L) = {ratios[0]:.3g}, "
                f"I_t / (mu L^3) = {ratios[1]:.3g}, limit {_MAX_PAYLOAD:.0e}): "
                f"its first elastic beta L would fall below the search range {_B_MIN}"
            )


def modes(beam: Beam, root: End, tip: End, n: int) -> Modes:
    """First n elastic modes of ``beam`` with end conditions ``root`` (x = 0) and ``tip`` (x = L).

    Roots of det of the characteristic matrix are bracketed on a grid of beta L up to
    (n + rigid + 1) pi, which holds at least n elastic roots: by min-max the k-th eigenvalue
    (rigid ones counted) is at most the k-th clamped-clamped one, beta L < (k + 1/2) pi + 0.02.
    Each root is accepted only if the matrix has a null vector (sigma_min / sigma_max < 1e-8).
    """
    _validate(beam, root, tip, n)
    rigid = _rigid_count(beam, root, tip)
    hi = (n + rigid + 1) * math.pi
    low = np.geomspace(_B_MIN, 1.0, 40, endpoint=False)
    grid = np.concatenate([low, np.arange(1.0, hi, _STEP)])

    def det(b: float) -> float:
        return float(np.linalg.det(_characteristic(beam, root, tip, b)))

    found = _roots(det, grid, np.linalg.det(_characteristic(beam, root, tip, grid)))
    if len(found) < n:
        raise RuntimeError(f"{len(found)} elastic roots below beta L = {hi:.3f}, expected >= {n}")
    beta_l = np.array(found[:n])
    coefficients = np.empty((n, 4))
    for i, b in enumerate(beta_l):
        _, sv, vt = np.linalg.svd(_characteristic(beam, root, tip, b))
        if sv[-1] > _NULL_TOL * sv[0]:
            ratio = sv[-1] / sv[0]
            raise RuntimeError(f"no null vector at beta L = {b:.12g} (sigma ratio {ratio:.0e})")
        coefficients[i] = vt[-1]
    return Modes(beam, root, tip, beta_l, coefficients, rigid)


def _gauss(panels: int, order: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Composite Gauss–Legendre nodes and weights on [0, 1]."""
    t, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(0.0, 1.0, panels + 1)
    half = np.diff(edges)[:, None] / 2.0
    nodes = (edges[:-1, None] + half * (t + 1.0)).ravel()
    return nodes, (half * w).ravel()


class Modes:
    """Elastic modes of a uniform beam with end conditions (build with ``modes``).

    ``omega`` [rad/s], ascending; ``beta`` [1/m] with omega = beta^2 sqrt(EI / mu);
    ``rigid_modes`` zero-frequency modes, not included in ``omega``.

    Normalisation: <phi_i, phi_j> = delta_ij for the kinetic-energy inner product
    <f, g> = int_0^L mu f g dx + I_h f'(0) g'(0) + m_t (f(L) + a_t f'(L)) (g(L) + a_t g'(L))
    + (I_t - m_t a_t^2) f'(L) g'(L), hub term for a free Hub, tip terms for a TipBody.
    Sign: phi_i(L) > 0; where phi_i(L) vanishes (below 1e-8 of the tip values of
    phi^(k) / beta^k), the first non-vanishing of phi_i'(L), phi_i''(L), phi_i'''(L) is > 0.
    """

    def __init__(self, beam: Beam, root: End, tip: End, beta_l, coefficients, rigid_modes: int):
        self.beam, self.root, self.tip = beam, root, tip
        self.rigid_modes = int(rigid_modes)
        self.beta_l = np.asarray(beta_l, dtype=float)
        self.beta = self.beta_l / beam.length
        self.omega = self.beta**2 * math.sqrt(beam.EI / beam.mu)
        self._boundary_mass = self._end_mass()
        self._nodes, self._weights = _gauss(int(math.ceil(self.beta_l.max())) + 2)
        self._coef = np.asarray(coefficients, dtype=float)
        self._coef = self._coef / np.sqrt(self._norms_squared())[:, None]
        tip_values = np.einsum("kjn,nj->nk", _basis(self.beta_l, 1.0), self._coef)
        vanishing = np.abs(tip_values) <= 1e-8 * np.abs(tip_values).max(axis=1, keepdims=True)
        first = np.argmin(vanishing, axis=1)
        self._coef *= np.sign(tip_values[np.arange(len(first)), first])[:, None]

    @property
    def hz(self) -> np.ndarray:
        """Natural frequencies omega / (2 pi) [Hz]."""
        return self.omega / (2.0 * math.pi)

    def _end_mass(self) -> np.ndarray:
        """Boundary mass matrix acting on (f(0), f'(0), f(L), f'(L)) (the end-body terms of T)."""
        mb = np.zeros((4, 4))
        if isinstance(self.root, Hub) and not self.root.locked:
            mb[1, 1] = self.root.inertia
        if isinstance(self.tip, TipBody):
            m, a = self.tip.mass, self.tip.offset
            mb[2:, 2:] = [[m, m * a], [m * a, self.tip.inertia]]
        return mb

    def _derivative(self, x, k: int) -> np.ndarray:
        """phi^(k)(x) = (beta)^k sum_j c_j f_j^(k)(x / L) / (beta L)^k, shape (n, len(x))."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 1:
            raise ValueError("x must be a one-dimensional array")
        L = self.beam.length
        if np.any((x < -_X_TOL * L) | (x > (1.0 + _X_TOL) * L)):
            raise ValueError(f"x must lie in [0, L] = [0, {L}]")
        scaled = _basis(self.beta_l[:, None], x[None, :] / L)[k]  # (4 j, n, len(x))
        return self.beta[:, None] ** k * np.einsum("jnx,nj->nx", scaled, self._coef)

    def _ends(self) -> np.ndarray:
        """(n, 4) values (phi(0), phi'(0), phi(L), phi'(L))."""
        ends = np.array([0.0, self.beam.length])
        value, slope = (self._derivative(ends, k) for k in (0, 1))
        return np.stack([value[:, 0], slope[:, 0], value[:, 1], slope[:, 1]], axis=1)

    def _norms_squared(self) -> np.ndarray:
        L = self.beam.length
        shapes = self._derivative(self._nodes * L, 0)
        ends = self._ends()
        beam_part = self.beam.mu * L * (shapes**2 @ self._weights)
        return beam_part + np.einsum("ni,ij,nj->n", ends, self._boundary_mass, ends)

    def phi(self, x) -> np.ndarray:
        """Mode shapes phi_i(x), shape (n, len(x))."""
        return self._derivative(x, 0)

    def dphi(self, x) -> np.ndarray:
        """Slopes phi_i'(x)."""
        return self._derivative(x, 1)

    def ddphi(self, x) -> np.ndarray:
        """Curvatures phi_i''(x)."""
        return self._derivative(x, 2)

    def dddphi(self, x) -> np.ndarray:
        """Third derivatives phi_i'''(x)."""
        return self._derivative(x, 3)

    def project(self, x, w) -> np.ndarray:
        """Modal coordinates q_i = <phi_i, w> of a deflection w sampled at ascending x spanning
        [0, L] (both ends included), with the normalisation's inner product; w is interpolated
        by a not-a-knot cubic spline, which also gives w'(0), w(L), w'(L)."""
        x, w = np.asarray(x, dtype=float), np.asarray(w, dtype=float)
        L = self.beam.length
        if x.ndim != 1 or w.shape != x.shape or len(x) < 4:
            raise ValueError("x and w must be one-dimensional of equal length >= 4")
        ends_off = abs(x[0]) > _X_TOL * L or abs(x[-1] - L) > _X_TOL * L
        if ends_off or np.any(np.diff(x) <= 0.0):
            raise ValueError(f"x must be strictly ascending from 0 to L = {L}")
        from scipy.interpolate import CubicSpline

        spline = CubicSpline(x, w)
        nodes = self._nodes * L
        beam_part = self.beam.mu * L * (self.phi(nodes) @ (self._weights * spline(nodes)))
        w_ends = np.array([spline(0.0), spline(0.0, 1), spline(L), spline(L, 1)])
        return beam_part + self._ends() @ self._boundary_mass @ w_ends


# ---- non-uniform beams: transfer matrices ------------------------------------------------------
def _span_transfer(h: float, ei: float, mu: float, omega: float) -> np.ndarray:
    """Field transfer matrix of a uniform span of length h on the state (w, w', M, V),
    M = EI w'', V = (EI w'')', at frequency omega: EI w'''' = mu omega^2 w, solved with the
    Krylov-Duncan functions of z = beta h, beta^4 = mu omega^2 / EI (Pestel & Leckie, *Matrix
    Methods in Elastomechanics*, 1963): S = (cosh + cos) / 2, T = (sinh + sin) / 2,
    U = (cosh - cos) / 2, V = (sinh - sin) / 2, with S' = V, T' = S, U' = T, V' = U."""
    beta = (mu * omega**2 / ei) ** 0.25
    ch, sh, c, sn = (f(beta * h) for f in (math.cosh, math.sinh, math.cos, math.sin))
    S, T, U, V = (ch + c) / 2, (sh + sn) / 2, (ch - c) / 2, (sh - sn) / 2
    b, e = beta, ei
    return np.array([[S, T / b, U / (e * b**2), V / (e * b**3)],
                     [b * V, S, T / (e * b), U / (e * b**2)],
                     [e * b**2 * U, e * b * V, S, T / b],
                     [e * b**3 * T, e * b**2 * U, b * V, S]])


def _root_basis(root: End, omega: float) -> np.ndarray:
    """Columns (4, 2) spanning the states (w, w', M, V) at x = 0 that meet the root condition,
    polynomial in omega (so the characteristic function stays continuous)."""
    if isinstance(root, Hub) and root.locked:
        root = Clamped()
    fixed = {Clamped: [[0, 0], [0, 0], [1, 0], [0, 1]], Pinned: [[0, 0], [1, 0], [0, 0], [0, 1]],
             Free: [[1, 0], [0, 1], [0, 0], [0, 0]], Sliding: [[1, 0], [0, 0], [0, 1], [0, 0]]}
    if type(root) in fixed:
        return np.array(fixed[type(root)], dtype=float)
    if isinstance(root, Spring):  # M = k w', V = -k_t w (w = 0 without translation)
        if root.translational is None:
            return np.array([[0, 0], [1, 0], [root.stiffness, 0], [0, 1]], dtype=float)
        return np.array([[1, 0], [0, 1], [0, root.stiffness], [-root.translational, 0]], dtype=float)
    # hub (the LSM paper's eq. 5): w = a_h w', M - a_h V = (k_d - omega^2 I_h) w'; parameters (w', V)
    a = root.offset
    return np.array([[a, 0], [1, 0], [root.stiffness - omega**2 * root.inertia, a], [0, 1]], dtype=float)


def _tip_rows(tip: End, omega: float) -> np.ndarray:
    """Rows (2, 4) on the state (w, w', M, V) at x = L that vanish under the tip condition."""
    fixed = {Free: [[0, 0, 1, 0], [0, 0, 0, 1]], Pinned: [[1, 0, 0, 0], [0, 0, 1, 0]],
             Clamped: [[1, 0, 0, 0], [0, 1, 0, 0]], Sliding: [[0, 1, 0, 0], [0, 0, 0, 1]]}
    if type(tip) in fixed:
        return np.array(fixed[type(tip)], dtype=float)
    w2, m, a, j = omega**2, tip.mass, tip.offset, tip.inertia
    # the LSM paper's eq. 5: V = -omega^2 m (w + a w'), M = omega^2 (I_t w' + m a w)
    return np.array([[w2 * m, w2 * m * a, 0, 1], [-w2 * m * a, -w2 * j, 1, 0]])


def _body_jump(mass: float, inertia: float, omega: float) -> np.ndarray:
    """Point matrix of a rigid body on the centre line (mass m, rotary inertia J about the
    bending axis there): w, w' continuous, V+ = V- + omega^2 m w, M+ = M- - omega^2 J w'."""
    jump = np.eye(4)
    jump[3, 0], jump[2, 1] = omega**2 * mass, -(omega**2) * inertia
    return jump


def stepped_characteristic(beam: Beam, root: End, tip: End, omega: float) -> float:
    """det(R_L P B_0) at omega > 0: B_0 spans the root's admissible states, P multiplies the
    spans' field and the point bodies' jump matrices from x = 0 to L, R_L holds the tip rows.
    States are scaled by (1, L, L^2 / EI, L^3 / EI) and renormalised after each span (a positive
    factor). An entire function of omega; its zeros are the natural frequencies."""
    L, ei0 = beam.length, beam.EI
    scale = np.diag([1.0, L, L**2 / ei0, L**3 / ei0])
    unscale = np.diag(1.0 / np.diag(scale))
    state = scale @ _root_basis(root, omega)
    at = {}
    for body in beam.bodies:
        at.setdefault(body.x, []).append(body)

    def jumps(x: float) -> None:
        nonlocal state
        for body in at.get(x, []):
            state = scale @ _body_jump(body.mass, body.inertia, omega) @ unscale @ state

    for start, end, ei, mu in beam.pieces():
        jumps(start)
        state = scale @ _span_transfer(end - start, ei, mu, omega) @ unscale @ state
        state = state / np.abs(state).max()
    jumps(L)
    return float(np.linalg.det(_tip_rows(tip, omega) @ unscale @ state))


_HZ_STEP = 0.05  # grid step in the bare beam's beta L (roots lie about pi apart)


def stepped_hz(beam: Beam, root: End, tip: End, n: int) -> np.ndarray:
    """First n elastic natural frequencies [Hz] of a non-uniform beam (``Beam.pieces``:
    piecewise-uniform EI and mu, rigid point bodies; any end condition) by the transfer-matrix
    method: sign changes of ``stepped_characteristic`` on a grid of omega, each refined by
    brentq. The grid runs in the bare beam's beta L (steps of _HZ_STEP) up to (n + 3) pi, stretched by
    (max mu / min EI)^(1/4) in the bare beam's units, past the n-th root."""
    from scipy.optimize import brentq

    _validate(beam, root, tip, n)
    c = math.sqrt(beam.EI / beam.mu) / beam.length**2  # omega = c (beta L)^2 on the bare beam
    pieces = beam.pieces()
    stretch = max(1.0, (max(p[3] for p in pieces) / beam.mu * beam.EI / min(p[2] for p in pieces)) ** 0.25)
    grid = c * np.concatenate([np.geomspace(_B_MIN, 1.0, 40, endpoint=False),
                               np.arange(1.0, (n + 3) * math.pi * stretch, _HZ_STEP)]) ** 2

    def f(omega: float) -> float:
        return stepped_characteristic(beam, root, tip, omega)

    positive = np.array([f(w) for w in grid]) >= 0.0
    found = [brentq(f, grid[k], grid[k + 1], xtol=1e-12, rtol=1e-14)
             for k in np.flatnonzero(positive[:-1] != positive[1:])]
    if len(found) < n:
        raise RuntimeError(f"{len(found)} natural frequencies below {grid[-1] / (2 * math.pi):.6g} Hz, expected {n}")
    return np.array(found[:n]) / (2.0 * math.pi)
