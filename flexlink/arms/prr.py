"""Planar 3-PRR parallel manipulator (the 3-PRR paper), ``models/prr.xml``, and its inverse kinematics.

Guide i (i = 1, 2, 3) is the line through G_i = d (cos g_i, sin g_i), g_i = -90 + 120 (i - 1)
deg, along u_i = (-sin g_i, cos g_i): the three guides are the sides of an equilateral
triangle of inradius d (``guide_distance``). Slider i at s_i along u_i carries the revolute
axis A_i = G_i + s_i u_i. The platform (centre p, angle phi) holds its joints at
C_i = p + R(phi) c_i, c_i = r (cos g_i, sin g_i) (``platform_radius``). Link i is a hub-root
beam on revolute i (offset a_i, length L_i) whose tip is pinned at C_i, so its joint-to-joint
length is l_i = a_i + L_i.

Inverse kinematics, closed form: |A_i - C_i| = l_i gives, with e_i = C_i - G_i,
s_i = u_i . e_i + sqrt((u_i . e_i)^2 - |e_i|^2 + l_i^2) (the branch with the slider on the +u_i
side of the platform joint), and the slider rates
s_i' = (A_i - C_i) . C_i' / ((A_i - C_i) . u_i).
At the home pose (p = 0, phi = 0) the links leave the guides at asin((d - r) / l_i).

With the sliders held, each axially stiff link fixes the platform joint's displacement along
its own axis, so three links in a non-singular pose fix the platform (to first order); a
link's modes in the assembled mechanism are then those of the link on its revolute with the
tip pinned to a fixed point, the modal system of ``flexlink.rig`` (sliders held).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from flexlink.arms.base import Arm, ArmConfig, planar_inertial, quat_z
from flexlink.links.base import digits

Positive = Annotated[float, Field(gt=0)]
GUIDE_ANGLES = np.radians([-90.0, 30.0, 150.0])


def _perp(v: np.ndarray) -> np.ndarray:
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


@dataclass(frozen=True)
class PRRGeometry:
    """Guide points G (3, 2) and directions u (3, 2), platform joints c (3, 2) in the platform
    frame, joint-to-joint link lengths l (3,)."""

    guide_points: np.ndarray
    guide_dirs: np.ndarray
    platform_joints: np.ndarray
    lengths: np.ndarray

    def joints(self, p, phi: float) -> np.ndarray:
        """Platform joint positions C_i (3, 2) for centre p and angle phi."""
        c, s = math.cos(phi), math.sin(phi)
        return np.asarray(p, float) + self.platform_joints @ np.array([[c, s], [-s, c]])

    def sliders(self, p, phi: float = 0.0) -> np.ndarray:
        """Slider positions s_i (3,) along the guides for the platform pose (p, phi)."""
        e = self.joints(p, phi) - self.guide_points
        ue = np.sum(self.guide_dirs * e, axis=1)
        disc = ue**2 - np.sum(e * e, axis=1) + self.lengths**2
        if np.any(disc < 0.0):
            raise ValueError(f"platform pose ({p}, {phi}) is out of reach of the links")
        return ue + np.sqrt(disc)

    def slider_rates(self, p, phi: float, p_rate, phi_rate: float) -> np.ndarray:
        """Slider rates s_i' (3,) for the platform twist (p', phi')."""
        C = self.joints(p, phi)
        A = self.guide_points + self.sliders(p, phi)[:, None] * self.guide_dirs
        C_rate = np.asarray(p_rate, float) + phi_rate * _perp(C - np.asarray(p, float))
        return np.sum((A - C) * C_rate, axis=1) / np.sum((A - C) * self.guide_dirs, axis=1)

    @property
    def home(self) -> np.ndarray:
        """Slider positions at the home pose."""
        return self.sliders((0.0, 0.0))


class PRRConfig(ArmConfig):
    """``guide_distance`` d and ``platform_radius`` r [m] (module docstring); masses [kg] and
    the platform's inertia about its centre [kg m^2]."""

    kind: Literal["3prr"] = "3prr"
    guide_distance: Positive
    platform_radius: Positive
    slider_mass: Positive
    platform_mass: Positive
    platform_inertia: Positive


class PRR(Arm):
    Config = PRRConfig
    model = "prr.xml"
    mounts = ("revolute1", "revolute2", "revolute3")
    held = ("slider1", "slider2", "slider3")

    def _links_on_mounts(self) -> list[str]:
        on = self.carried()
        missing = [m for m in self.mounts if m not in on]
        if missing:
            raise self.error("links", f"a 3prr arm needs a link on each of {', '.join(self.mounts)} "
                             f"(none on {', '.join(missing)})")
        for name in on.values():
            if self.links[name].tip.kind != "pinned":
                raise self.error(f"links.{name}.tip", "a 3prr link's tip is pinned to the platform")
        return [on[m] for m in self.mounts]

    def configure(self, model):
        c = self.config
        lengths = []
        for name in self._links_on_mounts():
            spec = self.links[name]
            lengths.append(spec.length + (spec.root.offset if spec.root.kind == "hub" else 0.0))
        radial = np.stack([np.cos(GUIDE_ANGLES), np.sin(GUIDE_ANGLES)], axis=1)
        self.geometry = PRRGeometry(c.guide_distance * radial, _perp(radial), c.platform_radius * radial,
                                    np.array(lengths))
        try:
            home = self.geometry.home
        except ValueError:
            raise self.error("arm.guide_distance", f"links of {min(lengths):g} m cannot reach a platform of "
                             f"radius {c.platform_radius:g} m from guides {c.guide_distance:g} m out") from None
        A = self.geometry.guide_points + home[:, None] * self.geometry.guide_dirs
        C = self.geometry.joints((0.0, 0.0), 0.0)
        for i in range(3):
            guide = math.atan2(*self.geometry.guide_dirs[i][::-1])
            slider = model.body(f"slider{i + 1}")
            slider.pos = digits([*A[i], 0.0])
            slider.quat = quat_z(guide)
            # a slider only translates: its rotary inertia never enters
            planar_inertial(slider, c.slider_mass, (0.0, 0.0, 0.0), 1e-4 * c.slider_mass)
            d = C[i] - A[i]
            model.body(f"revolute{i + 1}").quat = quat_z(math.atan2(d[1], d[0]) - guide)
            geom = model.geom(f"guide{i + 1}")
            geom.pos = digits([*self.geometry.guide_points[i], -0.035])
            geom.quat = quat_z(guide)
        planar_inertial(model.body("platform"), c.platform_mass, (0.0, 0.0, 0.0), c.platform_inertia)

    def tip_anchor(self, name: str) -> str:
        return "platform"
