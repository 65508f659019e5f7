"""Rigid-finite-element chain (Wittbrodt, Adamiec-Wojcik & Wojciech, *Dynamics of Flexible
Multibody Systems*, 2006): the beam is cut into n cells; each cell's flexibility is lumped into
a hinge of stiffness EI / (cell length), so the rigid pieces run from hinge to hinge. Planar
bending about the root frame's z axis.

Order of accuracy. Inside the beam (hinges l apart, pieces of mass mu l with the rotary
inertia m l^2 / 12 about their centre) a wave e^{i kappa x} has
omega^2 = (EI / mu l^4) 16 s^4 / (1 + (4c - 1) s^2), s = sin(kappa l / 2), c = J / (m l^2): the
error against EI kappa^4 / mu is -(1/6 + (4c - 1) / 4) (kappa l)^2 + O(l^4), zero for c = 1/12,
so the interior is fourth order and the error comes from the ends. An end whose bending
moment vanishes (free, pinned, a point mass) keeps that order with a half piece (the first
hinge l / 2 from the end, stiffness EI / l). An end clamped into a rigid body (a fixed clamp,
a hub) does not: with a half piece its modes converge with second order (Mohamed 2005 at 20
elements: +0.06, +0.20, +0.33 %). Its *clamp closure* puts the first hinge at
x_1 = gamma_n l with the stiffness of its cell [0, x_1 + l / 2], EI / ((gamma_n + 1/2) l), where
gamma_n (``clamp_gamma``) makes the first mode of the n-element clamped-pinned chain equal the
Euler-Bernoulli one (beta L = 3.9266, tan = tanh): a model problem, not the case being built,
solved once per element count from the chain's own equations (``_clamped_pinned_mode1``).
As n grows gamma_n tends to the root of the leading (l^2) error coefficient (about 0.408;
gamma_7 = 0.3907, gamma_20 = 0.4026), so the closure removes the clamp's l^2 error; at a given
n it also takes out most of the next (l^3) one, the largest error left on a coarse chain.
tests/test_chain.py checks it on cases it was not derived on: clamped-free and hubs with any
inertia and offset, free and locked, converge faster than second order and are within 0.5 % on
modes 1-3 from 7 elements. Bending moments at hinges are exact in
statics, so curvature is read from hinge moments, w''(x_j) = k_j q_j / EI.
"""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np

from flexlink import cache as derived
from flexlink.links.base import Link, Probe, add_joint, digits, set_inertial


def _clamped_pinned_mode1(n: int, gamma: float) -> float:
    """omega_1 / omega_1(Euler-Bernoulli) of the n-element chain (first hinge at gamma l, the
    rest l apart, a half piece at the tip) clamped at x = 0 and pinned at x = 1 (unit EI, mu,
    L). Coordinates: the hinge angles q; w(x) = sum_k q_k (x - x_k)_+, so the rigid pieces'
    kinetic energy gives M_kl = int_{max(x_k, x_l)}^1 (x - x_k)(x - x_l) dx (their mass and
    rotary inertia), K = diag(k), and the pin w(1) = c . q = 0 leaves q = N r, N = [I; v].
    Mode 1 by inverse iteration on r (the next mode is (omega_2 / omega_1)^2 ~ 10x weaker per
    step), K_r^-1 = (D + k_n v v^T)^-1 by Sherman-Morrison: matrix-vector products only."""
    import scipy.optimize

    x, k, M = _unit_chain(n, gamma)
    c = 1.0 - x
    v, d = -c[:-1] / c[-1], k[:-1]

    def stiffness_solve(y):
        z, w = y / d, v / d
        return z - w * (k[-1] * (v @ z)) / (1.0 + k[-1] * (v @ w))

    def mass(r):
        q = M @ np.append(r, v @ r)
        return q[:-1] + v * q[-1]

    r = np.ones(n - 1)
    for _ in range(30):
        r = stiffness_solve(mass(r))
        r /= np.linalg.norm(r)
    stiffness = r @ (d * r) + k[-1] * (v @ r) ** 2
    beta_l = scipy.optimize.brentq(lambda b: np.tan(b) - np.tanh(b), 3.5, 4.2)
    return float(np.sqrt(stiffness / (r @ mass(r))) / beta_l**2)


def _unit_chain(n: int, gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hinge positions x, stiffnesses k and mass matrix M (``_clamped_pinned_mode1``) of the
    n-element chain on unit EI, mu, L."""
    l = 1.0 / (n - 0.5 + gamma)
    x = gamma * l + l * np.arange(n)
    k = 1.0 / np.diff(np.concatenate([[0.0], x[:-1] + l / 2, [1.0]]))
    a = np.maximum.outer(x, x)
    u, da, db = 1.0 - a, a - x[:, None], a - x[None, :]  # written without cancellation
    return x, k, u**3 / 3 + (da + db) * u**2 / 2 + da * db * u


def _clamped_pinned_modes(n: int, gamma: float, s1: float, s2: float, count: int = 3) -> np.ndarray:
    """omega_i / omega_i(Euler-Bernoulli), i = 1..count, of the clamped-pinned chain of
    ``_clamped_pinned_mode1`` with the first two hinges' stiffness scaled by s1, s2: the
    generalised eigenproblem on the pin's null space q = N r, dense."""
    import scipy.linalg
    import scipy.optimize

    x, k, M = _unit_chain(n, gamma)
    k = k * np.concatenate([[s1, s2], np.ones(n - 2)])
    N = scipy.linalg.null_space((1.0 - x)[None, :])
    w2 = scipy.linalg.eigh(N.T @ (k[:, None] * N), N.T @ M @ N, eigvals_only=True)[:count]
    beta_l = [scipy.optimize.brentq(lambda b: np.tan(b) - np.tanh(b), (i + 1.25) * np.pi - 0.3, (i + 1.25) * np.pi + 0.3)
              for i in range(count)]
    return np.sqrt(w2) / np.square(beta_l)


@cache
def clamp_gamma(n: int) -> float:
    """The clamp closure's first-hinge position, in hinge spacings from the clamp; solved once
    per element count (``flexlink.cache``)."""
    digest = derived.key(n, derived.code_version(__name__))
    gamma = derived.lookup("clamp_gamma", digest)
    if gamma is None:
        import scipy.optimize

        gamma = scipy.optimize.brentq(lambda g: _clamped_pinned_mode1(n, g) - 1.0, 0.2, 0.6, xtol=1e-12)
        derived.store("clamp_gamma", digest, gamma)
    return gamma


@cache
def clamp_closure3(n: int) -> tuple[float, float, float]:
    """The three-mode clamp closure (gamma, s1, s2): the first hinge at gamma l and the first two
    hinges' stiffness times s1, s2, so that modes 1-3 of the n-element clamped-pinned chain equal
    the Euler-Bernoulli ones (three equations, three unknowns, by least squares from the one-mode
    closure). It removes the clamp's next error terms too: Mohamed 2005 clamped-free at 20
    elements, modes 3-5 +0.0002 / +0.0001 / -0.0033 % against +0.017 / +0.040 / +0.068 %
    (gamma_20 = 0.3739, s1 = 1.0145, s2 = 0.9879; tests/test_chain.py)."""
    import scipy.optimize

    def residual(p):  # scaled: the frequencies' sensitivity to (gamma, s1, s2) falls as 1 / n^2
        return (_clamped_pinned_modes(n, *p) - 1.0) * n**2

    fit = scipy.optimize.root(residual, [clamp_gamma(n), 1.0, 1.0], method="hybr", options={"xtol": 1e-13, "maxfev": 50})
    worst = float(np.max(np.abs(_clamped_pinned_modes(n, *fit.x) - 1.0)))
    if worst > 1e-7:
        raise ValueError(f"{n} elements: no three-mode clamp closure (modes 1-3 within {worst:.1e} at best)")
    return tuple(float(p) for p in fit.x)


class ChainLink(Link):
    discretization = "chain"
    default_elements = 20

    def __init__(self, name, beam, elements=None, clamped_root: bool = False, root_spring=None,
                 drag_coefficient: float | None = None, closure_modes: int = 1):
        super().__init__(name, beam, elements, root_spring)
        self.drag_coefficient = drag_coefficient
        n = self.elements
        gamma, scale = 0.5, np.ones(n)
        if clamped_root and closure_modes == 3:
            gamma, scale[0], scale[1] = clamp_closure3(n)
        elif clamped_root:
            gamma = clamp_gamma(n)
        l = beam.length / (n - 0.5 + gamma)
        self.spacing = l
        self.hinge_x = gamma * l + l * np.arange(n)
        # cell j = [bounds_j, bounds_j+1] holds the flexibility of hinge j: on a non-uniform
        # beam the series compliance of the cell, k_j = 1 / int_cell dx / EI(x)
        self.cell_bounds = np.concatenate([[0.0], self.hinge_x[:-1] + l / 2, [beam.length]])
        # piece j spans [start_j, end_j]; its frame origin is at start_j
        self._piece_start = np.concatenate([[0.0], self.hinge_x])
        if beam.uniform:
            self.hinge_stiffness = beam.EI / np.diff(self.cell_bounds)
        else:
            bounds = self.cell_bounds
            self.hinge_stiffness = np.array([1.0 / beam.compliance(a, b) for a, b in zip(bounds[:-1], bounds[1:])])
        if closure_modes == 3 and clamped_root:
            self.hinge_stiffness = self.hinge_stiffness * scale

    @classmethod
    def from_spec(cls, name, spec, beam=None):
        """The clamp closure where the root is clamped into a body: the ground, a hub or a
        compliant clamp."""
        return cls(name, beam or spec.beam(), spec.elements,
                   spec.clamp_closure and spec.root.kind in ("clamped", "hub"), spec.root_spring,
                   spec.drag_coefficient, spec.clamp_closure_modes)

    def panel_breaks(self):
        return np.unique(np.concatenate([self.hinge_x, self.cell_bounds]))

    def _piece_inertia(self, start: float, end: float) -> tuple[float, float, float]:
        """(mass, centre from ``start``, I_zz about the centre) of the beam over [start, end]:
        mu l, l / 2, m l^2 / 12 on a uniform beam; the integrals of mu(x) otherwise."""
        length = end - start
        if self.beam.uniform:
            m = self.beam.mu * length
            return m, length / 2, m * length**2 / 12.0
        m = self.beam.integrate(start, end)
        centre = self.beam.integrate(start, end, 1, start) / m
        return m, centre, self.beam.integrate(start, end, 2, start + centre)

    def _inertial(self, body: mujoco.MjsBody, start: float, end: float) -> None:
        """The piece's mass at its centre with its Euler–Bernoulli rotary inertia about the
        bending axis (no section rotary inertia). Only I_zz enters planar bending; I_xx, I_yy
        are bounded so the compiler's triangle inequality holds, or in air carry the piece's
        drag (``_drag_box``)."""
        length = end - start
        m, centre, izz = self._piece_inertia(start, end)
        h = 2.0 * self.beam.section.half_depth
        ixx, iyy = (min(m * h**2 / 6.0, izz), izz) if self.drag_coefficient is None else self._drag_box(m, izz, length)
        set_inertial(body, m, [centre, 0, 0], [ixx, iyy, izz])
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=digits([0, 0, 0, length, 0, 0]),
                      size=[float(f"{h / 2:.6g}"), 0, 0], mass=0, contype=0, conaffinity=0, group=1,
                      rgba=[0.75, 0.6, 0.3, 1])

    def _drag_box(self, m: float, izz: float, length: float) -> tuple[float, float]:
        """(I_xx, I_yy) that give the piece the strip's quadratic air drag in MuJoCo's
        inertia-box fluid model (``computation/fluid.rst``), keeping its I_zz (m l^2 / 12 on
        a uniform beam).

        That model sizes a body as the box of half sides r with the body's inertia,
        I_xx = m (r_y^2 + r_z^2) / 3 (and cyclic), and applies at its centre
        f_i = -2 rho r_j r_k |v_i| v_i and g_i = -1/2 rho r_i (r_j^4 + r_k^4) |w_i| w_i. The strip
        (width b across the flow) feels -1/2 rho C_d b l |v| v face-on, so r_x r_z = C_d b l / 4;
        with r_y -> 0 (no drag along the piece: skin friction) I_zz fixes r_x (l / 2 uniform), so
        r_z = C_d b / 2, and its rotation then gets g_z = rho C_d b l^4 |w| w / 64, the strip's
        int 1/2 rho C_d b |w x| w x^2 dx exactly: the drag integral by the midpoint rule, O(l^2).
        I_xx and I_yy do not enter the planar chain's dynamics (every hinge turns about z). The
        model is MuJoCo's cheapest (no added mass); its ellipsoid model costs ~4x more per body."""
        section = self.beam.section
        width = getattr(section, "width", None) or section.outer_diameter
        ry = 1e-3 * length
        rx = max(3.0 * izz / m - ry**2, ry**2) ** 0.5
        rz = self.drag_coefficient * width * length / (4.0 * rx)
        return m * (ry**2 + rz**2) / 3.0, m * (rx**2 + rz**2) / 3.0

    def piece_body(self, j: int) -> str:
        """The body of rigid piece j (0: the root piece, n: the tip piece)."""
        return self.root_body if j == 0 else f"{self.name}_seg{j}"

    def build(self, spec, mount, pos=(0.0, 0.0, 0.0), payload=None):
        n, x, L = self.elements, self.hinge_x, self.beam.length
        root = mount.add_body(name=self.root_body, pos=digits(pos), quat=[1.0, 0.0, 0.0, 0.0])
        self.add_root_spring(root)
        self._inertial(root, 0.0, x[0])
        pieces, parent, start = [root], root, 0.0
        for j in range(n):
            seg = parent.add_body(name=self.piece_body(j + 1), pos=digits([x[j] - start, 0, 0]))
            add_joint(seg, f"{self.name}_hinge{j}", mujoco.mjtJoint.mjJNT_HINGE, (0, 0, 1), self.hinge_stiffness[j])
            self._inertial(seg, x[j], x[j + 1] if j < n - 1 else L)
            pieces.append(seg)
            parent, start = seg, x[j]
        parent.add_site(name=f"{self.name}_tip", pos=digits([L - x[-1], 0, 0]))
        starts = np.concatenate([[0.0], x])
        for k, b in enumerate(self.beam.bodies):
            carrier = int(np.clip(np.searchsorted(starts, b.x, side="right") - 1, 0, n))
            for j, share in self._inertia_shares(b.x):
                mass, inertia = (b.mass, share * b.inertia - b.mass * b.offset**2) if j == carrier \
                    else (0.0, share * b.inertia)
                child = pieces[j].add_body(name=f"{self.name}_mass{k}_{j}", pos=digits([b.x - starts[j], 0, 0]))
                set_inertial(child, max(mass, 1e-12), [0, b.offset, 0], [max(inertia, 1e-12)] * 3)
        if payload is not None:
            self._attach_payload(parent, *payload)

    def _inertia_shares(self, x: float) -> list[tuple[int, float]]:
        """(piece, share) of a point body's rotary inertia J at x. A rigid piece turns with the
        chord of its stretch, the beam's slope at the piece's centre to O(l^2); so J is split
        between the two pieces whose centres enclose x, by linear weights, which makes the
        kinetic energy 1/2 J w_t'(x)^2 to O(l^2) (all on the piece at x carries an O(l) error
        in the slope; beyond the first or last centre, all on the end piece). The body's mass
        rides on the piece that carries x, its centre ``offset`` across the link."""
        starts = np.concatenate([[0.0], self.hinge_x])
        centres = (starts + np.append(starts[1:], self.beam.length)) / 2
        if x <= centres[0] or x >= centres[-1]:
            return [(0 if x <= centres[0] else self.elements, 1.0)]
        a = int(np.searchsorted(centres, x, side="right") - 1)
        t = (x - centres[a]) / (centres[a + 1] - centres[a])
        return [(a, 1.0 - t), (a + 1, t)]

    def set_stiffness_damping(self, spec, beta):
        """The chain's stiffness matrix is diagonal in its hinge angles, K = diag(k_j), so
        C = beta K is joint damping beta k_j on each hinge."""
        for j in range(self.elements):
            joint = spec.joint(f"{self.name}_hinge{j}")
            joint.damping[0] = beta * joint.stiffness[0]
        return beta

    def _attach_payload(self, tip_piece: mujoco.MjsBody, mass: float, offset: float, inertia: float) -> None:
        """The payload body at x = L on the tip piece: mass m_t at the offset a_t, with
        I_t - m_t a_t^2 about its centre."""
        body = tip_piece.add_body(name=f"{self.name}_payload", pos=digits([self.beam.length - self.hinge_x[-1], 0, 0]))
        set_inertial(body, mass, [offset, 0, 0], [max(inertia - mass * offset**2, 1e-12)] * 3)

    def attach_probe(self, spec, x, name):
        """One site on the rigid piece that carries x."""
        x = self.check_x(x)
        j = int(self._piece(x)[0])
        body = spec.body(self.piece_body(j))
        site = f"{name}_0"
        body.add_site(name=site, pos=[float(x[0] - self._piece_start[j]), 0.0, 0.0])
        return [Probe(site, 1.0, True)]

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        n = self.elements
        self._hinge_dof = np.array([model.joint(f"{self.name}_hinge{j}").dofadr[0] for j in range(n)])
        self._dofs = np.concatenate([self.root_spring_dofs(model), self._hinge_dof])
        self._hinge_qpos = np.array([model.joint(f"{self.name}_hinge{j}").qposadr[0] for j in range(n)])
        self._bodies = np.array([model.body(self.piece_body(j)).id for j in range(n + 1)])

    @property
    def dofs(self) -> np.ndarray:
        """The compliant clamp's dofs (if any), then the hinges."""
        return self._dofs

    def inplane_mask(self) -> np.ndarray:
        return np.ones(len(self._dofs), bool)

    def _piece(self, x: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self._piece_start, x, side="right") - 1, 0, self.elements)

    def _points_root(self, data, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        j = self._piece(x)
        b = self._bodies[j]
        local = np.zeros((len(x), 3))
        local[:, 0] = x - self._piece_start[j]
        R = data.xmat[b].reshape(-1, 3, 3)
        world = data.xpos[b] + np.einsum("nij,nj->ni", R, local)
        return self.to_root(data, world), b

    def centerline(self, data):
        x = np.concatenate([self._piece_start, [self.beam.length]])
        return x, self._points_root(data, x)[0]

    def deflection(self, data, x):
        return self._points_root(data, self.check_x(x))[0][:, 1]

    def slope(self, data, x):
        b = self._bodies[self._piece(self.check_x(x))]
        R0 = data.xmat[self.root_id].reshape(3, 3)
        axis = data.xmat[b].reshape(-1, 3, 3)[:, :, 0] @ R0
        return np.arctan2(axis[:, 1], axis[:, 0])

    def curvature(self, data, x):
        """Hinge j carries the bending moment k_j q_j, exact in statics, so w''(x_j) = k_j q_j / EI
        (the cell mean q_j / c_j as well). On each cell the curvature is the line through
        w''(x_j) with the slope of the neighbouring hinges (central differences, one-sided at
        the ends): exact for linear moments, everywhere, and where the hinge sits at its cell's
        centre it keeps the lumping, int_cell w'' dx = q_j, so integrals int b w'' dx (film
        sensors) err by O(l^4) for smooth b and w, where interpolating hinge values linearly errs
        by O(l^2). (The clamp closure's hinge sits 0.046 l before its cell's centre.)"""
        return self._curvature_matrix(self.check_x(x)) @ data.qpos[self._hinge_qpos]

    def curvature_matrix(self, x):
        """The curvature is linear in the hinge angles."""
        return self._curvature_matrix(self.check_x(x)), self._hinge_qpos

    def curvature_operator(self, x):
        """One precomputed matrix product."""
        W, adr = self.curvature_matrix(x)
        return lambda data: W @ data.qpos[adr]

    def _curvature_matrix(self, x: np.ndarray) -> np.ndarray:
        """W with w''(x) = W q (q: hinge angles)."""
        nodal = np.diag(self.hinge_stiffness / (self.beam.EI if self.beam.uniform else self.beam.ei_at(self.hinge_x)))
        j = np.clip(np.searchsorted(self.cell_bounds, x, side="right") - 1, 0, self.elements - 1)
        return nodal[j] + np.gradient(nodal, self.hinge_x, axis=0)[j] * (x - self.hinge_x[j])[:, None]

    def moment_pair_qfrc(self, data, x1, x2, moment):
        """Each hinge takes M times the share of its cell inside [x1, x2]."""
        qfrc = np.zeros(self.model.nv)
        self.moment_pair_operator(x1, x2)(data, moment, qfrc)
        return qfrc

    def moment_pair_operator(self, x1, x2):
        """The shares do not depend on the state: computed once. On a non-uniform beam hinge j
        takes k_j int_{cell j in [x1, x2]} dx / EI(x) times M, so that it turns by the
        rotation M / EI(x) gives that stretch of the continuum (on a uniform beam: the share of
        the cell inside [x1, x2])."""
        lo, hi = self.cell_bounds[:-1], self.cell_bounds[1:]
        dofs, frac = self._hinge_dof, self.region_overlap(lo, hi, x1, x2)
        if not self.beam.uniform:
            frac = np.array([k * self.beam.compliance(max(a, x1), min(b, x2)) if min(b, x2) > max(a, x1) else 0.0
                             for k, a, b in zip(self.hinge_stiffness, lo, hi)])

        def add(data, moment, qfrc):
            qfrc[dofs] += moment * frac

        return add
