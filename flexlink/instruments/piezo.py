"""Electromechanics of strain gauges, piezo patches and shaped PVDF film sensors.

Sign convention (the LSM paper's eq. 1): the axial strain at distance z from the neutral axis is
eps = -z w''; a bending moment M gives w'' = M / EI. Patches sit on the +z face (z > 0); in a
bonded pair the -z patch is wired for the opposite free strain, so the pair bends the beam.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from flexlink.beam import Beam


@dataclass(frozen=True)
class PiezoMaterial:
    """Poled piezo layer: d31 [C/N = m/V], Young's modulus [Pa], thickness [m] (the electrode
    gap), optional permittivity eps33 [F/m] at constant stress, density [kg/m^3] (the mass a
    bonded layer adds, ``flexlink.beam.patch_span``)."""

    d31: float
    young: float
    thickness: float
    permittivity: float | None = None
    density: float | None = None

    @property
    def e31(self) -> float:
        """Charge per area per axial strain [C/m^2] under uniaxial stress, e31 = d31 E: the LSM paper's
        e31 = (d31 + nu_f d32) E_f / (1 - nu_f^2) with the transverse terms dropped (a narrow
        beam whose film is free to contract sideways)."""
        return self.d31 * self.young

    def free_strain(self, voltage):
        """Unconstrained actuation strain Lambda = d31 V / t_p (Crawley & de Luis 1987)."""
        return self.d31 * np.asarray(voltage, dtype=float) / self.thickness


# The 3-PRR paper's section 6: Sensor Technology BM532, 25.4 x 25.4 x 0.254 mm actuators. The paper gives
# no density: BM532 is a PZT-5H (Navy type VI) ceramic, 7500 kg/m^3 (PZT-5H datasheets give
# 7500-7800, e.g. Morgan/CTS PZT-5H 7500).
BM532 = PiezoMaterial(d31=-270e-12, young=6.3e10, thickness=0.254e-3, density=7500.0)
# The LSM paper's Table 2: KYNAR PVDF film, 52 um total thickness; density 1780 kg/m^3 (Measurement
# Specialties, Piezo Film Sensors Technical Manual, Table 1: 1.78 g/cm^3).
PVDF = PiezoMaterial(d31=23e-12, young=2.0e9, thickness=52e-6, density=1780.0)
# The tube paper's Table 3: MFC 06L18-044D, 0.3 mm thick, d31 = -2.1e2 pm/V, d33 = 4.6e2 pm/V. A P1
# MFC is driven in d33 mode through interdigitated electrodes whose pitch the paper does not give,
# so the transverse-mode d31 with the full thickness as electrode gap is used: Lambda = d31 V/t.
# The paper gives no modulus; 30.336 GPa is the fibre-direction E1 of Smart Material's MFC P1
# datasheet, and its density 5440 kg/m^3 is that datasheet's too.
MFC_P1 = PiezoMaterial(d31=-210e-12, young=30.336e9, thickness=0.3e-3, density=5440.0)


@dataclass(frozen=True)
class PiezoPatch:
    """A rectangular patch of ``material`` bonded over [x1, x2] along the beam, ``width`` b_p
    across it; ``capacitance`` [F] overrides the parallel-plate value."""

    material: PiezoMaterial
    x1: float
    x2: float
    width: float
    capacitance: float | None = None

    def __post_init__(self):
        if not self.x2 > self.x1:
            raise ValueError(f"patch needs x2 > x1, got [{self.x1}, {self.x2}]")
        if not self.width > 0:
            raise ValueError(f"patch width must be > 0, got {self.width}")

    @property
    def area(self) -> float:
        return (self.x2 - self.x1) * self.width

    @property
    def electrical_capacitance(self) -> float:
        """C_p: the given value, else the parallel plate eps33 A / t_p."""
        if self.capacitance is not None:
            return self.capacitance
        if self.material.permittivity is None:
            raise ValueError("patch needs a capacitance or a material permittivity")
        return self.material.permittivity * self.area / self.material.thickness


def strain_gauge_gain(
    gauge_factor: float,
    excitation_v: float,
    amplifier_gain: float,
    half_depth: float,
    bridge: Literal["quarter", "half", "full"] = "quarter",
) -> float:
    """K_s of Mohamed 2005 eq. 1, V = K_s w'' [V m].

    Surface strain eps = half_depth w''; a Wheatstone bridge with n active gauges (quarter n = 1;
    bending half n = 2 and full n = 4, gauges on opposite faces in adjacent arms) gives
    V = (n/4) GF eps V_ex G, linearised for GF eps << 1 (exact for half and full bridges).
    """
    active = {"quarter": 1, "half": 2, "full": 4}.get(bridge)
    if active is None:
        raise ValueError(f"bridge must be 'quarter', 'half' or 'full', got {bridge!r}")
    return active / 4.0 * gauge_factor * excitation_v * amplifier_gain * half_depth


def patch_moment_per_volt(
    beam: Beam,
    patch: PiezoPatch,
    faces: Literal["both", "one"] = "both",
    model: Literal["euler_bernoulli", "pin_force"] = "euler_bernoulli",
) -> float:
    """Bending moment per volt [N m/V] that, applied at the patch ends of the bare beam (EI_b),
    gives the curvature the bonded patch(es) induce: M = EI_b w''.

    With c the beam's half depth, t_p, E_p, b_p the patch's, A_p = b_p t_p, Lambda = d31 V / t_p
    and kappa = -w'' (positive when the +z face extends):

    ``pin_force`` (Crawley & de Luis 1987, uniform strain, perfect bond): the patch carries a
    uniform strain and pulls with F = E_p A_p (Lambda - eps_surface) at the bond line y = c.
      both: EI_b kappa = 2 F c  =>  kappa = 2 c E_p A_p Lambda / (EI_b + 2 c^2 E_p A_p);
            for a full-width patch on a rectangle, surface strain = 6 Lambda / (psi + 6),
            psi = E_b t_b / (E_p t_p).
      one:  EA_b eps0 = F, EI_b kappa = F c  =>  F = E_p A_p Lambda / (1 + E_p A_p (1/EA_b + c^2/EI_b)).
    ``euler_bernoulli`` (Crawley & Anderson 1990, consistent strain eps = eps0 + kappa y through
    beam and patch): with S1 = b_p ((c+t_p)^2 - c^2)/2, S2 = b_p ((c+t_p)^3 - c^3)/3,
      both: kappa (EI_b + 2 E_p S2) = 2 E_p S1 Lambda, i.e. the induced moment
            E_p b_p t_p (t_b + t_p) Lambda acting on the stiffened section;
      one:  [[EA_b + E_p A_p, E_p S1], [E_p S1, EI_b + E_p S2]] [eps0, kappa] = E_p Lambda [A_p, S1].
    A single patch also stretches the beam (eps0); that axial load is not part of the result.
    EA_b uses the beam's effective modulus EI_b / I (the plate value when ``beam.plate``). A flat
    patch on a tube is treated as sitting at c = D/2 (an approximation).
    """
    if faces not in ("both", "one") or model not in ("euler_bernoulli", "pin_force"):
        raise ValueError(f"faces must be 'both' or 'one' and model 'euler_bernoulli' or 'pin_force', "
                         f"got {faces!r}, {model!r}")
    mat = patch.material
    c, t, ep = beam.section.half_depth, mat.thickness, mat.young
    ei = beam.EI
    ea = ei / beam.section.second_moment * beam.section.area
    a_p = patch.width * t
    if model == "pin_force":
        if faces == "both":
            kappa_per_strain = 2.0 * c * ep * a_p / (ei + 2.0 * c**2 * ep * a_p)
        else:
            force = ep * a_p / (1.0 + ep * a_p * (1.0 / ea + c**2 / ei))
            kappa_per_strain = force * c / ei
    else:
        s1 = patch.width * ((c + t) ** 2 - c**2) / 2.0
        s2 = patch.width * ((c + t) ** 3 - c**3) / 3.0
        if faces == "both":
            kappa_per_strain = 2.0 * ep * s1 / (ei + 2.0 * ep * s2)
        else:
            stiffness = np.array([[ea + ep * a_p, ep * s1], [ep * s1, ei + ep * s2]])
            kappa_per_strain = np.linalg.solve(stiffness, ep * np.array([a_p, s1]))[1]
    return -ei * kappa_per_strain * mat.d31 / t


def patch_sensor_charge(patch: PiezoPatch, z: float, slope_x1, slope_x2):
    """Charge [C] of a patch sensor at distance z from the neutral axis (its mid-plane):
    Q = -z e31 b_p integral_{x1}^{x2} w'' dx = -z e31 b_p (w'(x2) - w'(x1))
    (the LSM paper's eq. 1 with constant width; the slope difference also weights the actuator
    in the 3-PRR paper's eq. 3)."""
    return -z * patch.material.e31 * patch.width * (np.asarray(slope_x2) - np.asarray(slope_x1))


def patch_sensor_voltage(patch: PiezoPatch, z: float, slope_x1, slope_x2):
    """Open-circuit (voltage-follower) output V = Q / C_p (the LSM paper, "Modal Sensor Output Gains")."""
    return patch_sensor_charge(patch, z, slope_x1, slope_x2) / patch.electrical_capacitance


def pvdf_charge(x, b, curvature, z: float, e31: float):
    """The LSM paper's eq. 1: Q = -z e31 integral b(x) w''(x) dx, by Simpson's rule on the samples x.

    ``b`` is the signed electrode width (negative where the film is flipped); ``curvature`` may
    carry leading axes (e.g. one row per mode), integrated along the last.
    """
    from scipy.integrate import simpson

    return -z * e31 * simpson(np.asarray(b) * np.asarray(curvature), x=np.asarray(x), axis=-1)


def modal_electrode_width(curvature_shape, max_width: float):
    """Signed electrode width b(x) = max_width phi''(x) / max|phi''| of a modal sensor (the LSM paper,
    eqs. 1-3 and Fig. 3): |b| peaks at ``max_width`` (full or half beam width); the sign is the
    film polarity, flipped where phi'' changes sign."""
    phi2 = np.asarray(curvature_shape, dtype=float)
    return max_width * phi2 / np.max(np.abs(phi2))


def follower_corner_hz(resistance: float, capacitance: float) -> float:
    """High-pass corner f_c = 1 / (2 pi R C) of a film of capacitance C into an input resistance R
    (the LSM paper, "Modal Sensor Output Gains": ~5 Hz into 1 MOhm, ~0.15 Hz with the follower)."""
    return 1.0 / (2.0 * math.pi * resistance * capacitance)
