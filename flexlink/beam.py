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
