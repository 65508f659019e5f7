"""Layer 1: beam physics — material, cross-section, structural damping.

A beam bends in the plane spanned by its axis (local x) and local y; ``thickness`` of a
rectangle is measured along y (the bending direction), ``width`` along z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Union

import numpy as np


@dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material: Young's modulus E [Pa], density rho [kg/m^3], Poisson nu."""

    young: float
    density: float
    poisson: float = 0.3

    @property
    def shear(self) -> float:
        """Isotropic shear modulus G = E / (2 (1 + nu))."""
        return self.young / (2.0 * (1.0 + self.poisson))


@dataclass(frozen=True)
class Rectangle:
    """Solid rectangle: ``thickness`` along the bending direction (y), ``width`` across it (z)."""

    thickness: float
    width: float

    @property
    def area(self) -> float:
        return self.thickness * self.width

    @property
    def second_moment(self) -> float:
        """I about the neutral axis for in-plane bending: w t^3 / 12."""
        return self.width * self.thickness**3 / 12.0

    @property
    def second_moment_out_of_plane(self) -> float:
        return self.thickness * self.width**3 / 12.0

    @property
    def half_depth(self) -> float:
        """Distance from the neutral axis to the surface in the bending direction."""
        return self.thickness / 2.0


@dataclass(frozen=True)
class Tube:
    """Thin- or thick-walled circular tube with outer and inner diameter."""

    outer_diameter: float
    inner_diameter: float

    @property
    def area(self) -> float:
        return math.pi / 4.0 * (self.outer_diameter**2 - self.inner_diameter**2)

    @property
    def second_moment(self) -> float:
        """I = pi (D^4 - d^4) / 64."""
        return math.pi / 64.0 * (self.outer_diameter**4 - self.inner_diameter**4)

    @property
    def second_moment_out_of_plane(self) -> float:
        return self.second_moment

    @property
    def half_depth(self) -> float:
        return self.outer_diameter / 2.0


Section = Union[Rectangle, Tube]


@dataclass(frozen=True)
class Span:
    """Bending rigidity ``ei`` [N m^2] and mass per length ``mu`` [kg/m] added to a beam over
    [start, end] (negative where a segment is softer or lighter than the section; a bonded
    patch, ``patch_span``)."""

    start: float
    end: float
    ei: float = 0.0
    mu: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.start) and math.isfinite(self.end) and self.end > self.start):
            raise ValueError(f"a span needs start < end, got [{self.start}, {self.end}]")


@dataclass(frozen=True)
class PointBody:
    """A rigid body fixed to the centre line at ``x`` [m]: ``mass`` [kg], its centre
    ``offset`` [m] from the centre line along the bending direction, and ``inertia`` [kg m^2]
    about the bending axis through the centre-line point (>= mass offset^2); in linear bending
    it adds mass at x and the rotary inertia ``inertia`` to the section there."""

    x: float
    mass: float
    inertia: float = 0.0
    offset: float = 0.0

    def __post_init__(self):
        if not (self.mass >= 0.0 and self.inertia >= 0.0 and math.isfinite(self.offset)):
            raise ValueError("a point body needs mass >= 0, inertia >= 0 and a finite offset")
        if self.inertia < self.mass * self.offset**2 * (1.0 - 1e-12):
            raise ValueError(f"a point body's inertia about the centre line must be >= mass * offset^2 "
                             f"(= {self.mass * self.offset**2:.6g}), got {self.inertia:.6g}")

    @property
    def central_inertia(self) -> float:
        """Rotary inertia about the body's own centre of mass, I - m d^2."""
        return max(self.inertia - self.mass * self.offset**2, 0.0)


def patch_span(start: float, end: float, width: float, thickness: float, young: float, density: float,
               half_depth: float, faces: int = 1) -> Span:
    """The stiffness and mass a bonded layer adds over its span: per face, E_p I_p about the
    beam's neutral axis with the parallel-axis term, E_p b_p t_p (c + t_p / 2)^2 + E_p b_p t_p^3 / 12
    (c: the beam's half depth; bond line neglected, neutral-axis shift of a single face
    neglected), and rho_p b_p t_p per length."""
    area = width * thickness
    ei = young * area * ((half_depth + thickness / 2.0) ** 2 + thickness**2 / 12.0)
    return Span(start, end, faces * ei, faces * density * area)


@dataclass(frozen=True)
class Beam:
    """A uniform Euler–Bernoulli beam.

    ``plate=True`` uses the cylindrical-bending rigidity D = EI / (1 - nu^2) of a wide beam
    (the LSM paper, below eq. 5). ``damping_ratios`` are the structural damping ratios of the first
    modes (zeta_1, ..., zeta_k); modes beyond the list get zeta_k omega / omega_k (``flexlink.rig``).
    """

    length: float
    material: Material
    section: Section
    plate: bool = False
    damping_ratios: tuple[float, ...] = field(default=())
    # non-uniform links: rigidity and mass added over spans, rigid bodies at points
    spans: tuple[Span, ...] = field(default=())
    bodies: tuple[PointBody, ...] = field(default=())

    def __post_init__(self):
        for item in self.spans + self.bodies:
            lo, hi = (item.start, item.end) if isinstance(item, Span) else (item.x, item.x)
            if lo < -1e-12 or hi > self.length * (1 + 1e-12):
                raise ValueError(f"{item} lies outside the beam [0, {self.length}] m")
        for x in self.breaks():
            if x < self.length and (self.ei_at(x) <= 0.0 or self.mu_at(x) <= 0.0):
                raise ValueError(f"EI and mass per length must stay > 0 along the beam (at x = {x:.6g} m)")

    @property
    def uniform(self) -> bool:
        """No spans and no point bodies: the classical uniform beam."""
        return not self.spans and not self.bodies

    @property
    def EI(self) -> float:
        """Flexural rigidity for in-plane bending (D for a plate strip)."""
        ei = self.material.young * self.section.second_moment
        return ei / (1.0 - self.material.poisson**2) if self.plate else ei

    @property
    def mu(self) -> float:
        """Mass per unit length rho A [kg/m]."""
        return self.material.density * self.section.area

    @property
    def mass(self) -> float:
        """Mass of the bare uniform beam mu L (spans and point bodies not included)."""
        return self.mu * self.length

    def breaks(self) -> list[float]:
        """Ascending points where EI or mu may jump or a point body sits, 0 and L included."""
        points = {0.0, self.length}
        points.update(p for s in self.spans for p in (s.start, s.end))
        points.update(b.x for b in self.bodies)
        return sorted(points)

    def _added(self, x, attr: str) -> np.ndarray:
        """Sum of the spans' ``attr`` at x, spans closed on the left: [start, end) (the last
        point L belongs to the span ending there)."""
        x = np.asarray(x, dtype=float)
        out = np.zeros_like(x)
        for s in self.spans:
            inside = (x >= s.start) & ((x < s.end) | ((s.end >= self.length) & (x <= s.end)))
            out = out + np.where(inside, getattr(s, attr), 0.0)
        return out

    def ei_at(self, x):
        """Bending rigidity EI(x) [N m^2]."""
        return self.EI + self._added(x, "ei")

    def mu_at(self, x):
        """Mass per length mu(x) [kg/m] (point bodies not included)."""
        return self.mu + self._added(x, "mu")

    def pieces(self) -> list[tuple[float, float, float, float]]:
        """(start, end, EI, mu) of the uniform pieces between ``breaks``."""
        b = self.breaks()
        return [(a, c, float(self.ei_at((a + c) / 2)), float(self.mu_at((a + c) / 2)))
                for a, c in zip(b[:-1], b[1:]) if c > a]

    def integrate(self, a: float, b: float, power: int = 0, about: float = 0.0) -> float:
        """int_a^b mu(x) (x - about)^power dx (mass, first and second moments of a piece)."""
        total = 0.0
        for s, e, _, mu in self.pieces():
            lo, hi = max(s, a), min(e, b)
            if hi > lo:
                total += mu * ((hi - about) ** (power + 1) - (lo - about) ** (power + 1)) / (power + 1)
        return total

    def compliance(self, a: float, b: float) -> float:
        """int_a^b dx / EI(x): the rotation of [a, b] under a unit bending moment."""
        total = 0.0
        for s, e, ei, _ in self.pieces():
            lo, hi = max(s, a), min(e, b)
            if hi > lo:
                total += (hi - lo) / ei
        return total


def searle_parameter(width: float, thickness: float, curvature: float) -> float:
    """Searle's parameter beta = b^2 / (R t) of a strip of width b and thickness t bent to
    radius R = 1 / |curvature| (Searle 1908; Ashwell 1950): beam behaviour for beta << 1,
    cylindrical (plate) bending for beta >> 1."""
    return width**2 * abs(curvature) / thickness


def anticlastic_rigidity_ratio(searle: float, poisson: float) -> float:
    """Bending rigidity B of a free-edged strip bent to radius R, relative to EI, as a function
    of Searle's parameter beta = b^2 / (R t) (Ashwell 1950, semi-membrane theory).

    Across the width (eta = y / b in [-1/2, 1/2]) the strip takes a transverse deflection
    h = b^2 kappa H(eta). Fibres displaced by h from the neutral surface are stretched by
    -kappa h, and on the curved strip that membrane force loads the cross-section like an
    elastic foundation: H'''' + 4 a^4 H = 0 with a^4 = 3 (1 - nu^2) beta^2, free edges
    H''(+-1/2) = -nu (no transverse moment), H'''(+-1/2) = 0. The energy per unit length then
    gives B / EI = (1 + 2 nu H'(1/2)) / (1 - nu^2) (integrating the bending and membrane
    energies by parts): 1 for beta -> 0, where the anticlastic curvature -nu kappa is free
    (H = -nu eta^2 / 2), and 1 / (1 - nu^2), the plate rigidity D, for beta -> infinity, where
    the membrane forces suppress it; 1 + nu^2 beta^2 / 60 for small beta."""
    if searle < 0 or not 0 <= poisson < 0.5:
        raise ValueError(f"need searle >= 0 and 0 <= poisson < 0.5, got {searle}, {poisson}")
    a = (3.0 * (1.0 - poisson**2)) ** 0.25 * math.sqrt(searle)
    if a < 1e-3:  # series of the exact solution; cosh/cos cancel below
        return 1.0 + poisson**2 * searle**2 / 60.0
    u = a / 2.0
    # cosh and sinh scaled by 1 / cosh(u): the solution's slope H'(1/2) is invariant to it
    ch, sh, c, s = 1.0, math.tanh(u), math.cos(u), math.sin(u)
    f1, f2 = ch * c, sh * s  # even solutions cosh(a eta) cos(a eta), sinh(a eta) sin(a eta)
    d1, d2 = sh * c - ch * s, ch * s + sh * c  # their derivatives in u
    # H = c1 f1 + c2 f2: f1'' = -2 f2, f2'' = 2 f1, f1''' = -2 d2, f2''' = 2 d1 (in u)
    system = [[-2.0 * a**2 * f2, 2.0 * a**2 * f1], [-2.0 * d2, 2.0 * d1]]
    det = system[0][0] * system[1][1] - system[0][1] * system[1][0]
    c1 = -poisson * system[1][1] / det
    c2 = poisson * system[1][0] / det
    slope = a * (c1 * d1 + c2 * d2)  # H'(1/2)
    return (1.0 + 2.0 * poisson * slope) / (1.0 - poisson**2)
