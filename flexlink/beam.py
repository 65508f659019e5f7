"""Layer 1: beam physics — material, cross-section, structural damping.

A beam bends in the plane spanned by its axis (local x) and local y; ``thickness`` of a
rectangle is measured along y (the bending direction), ``width`` along z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Union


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
class Beam:
    """A uniform Euler–Bernoulli beam.

    ``plate=True`` uses the cylindrical-bending rigidity D = EI / (1 - nu^2) of a wide beam
    (seed 002, below eq. 5). ``damping_ratios`` are the structural damping ratios of the first
    modes (zeta_1, ..., zeta_k); modes beyond the list get zeta_k omega / omega_k (``flexlink.rig``).
    """

    length: float
    material: Material
    section: Section
    plate: bool = False
    damping_ratios: tuple[float, ...] = field(default=())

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
        return self.mu * self.length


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
