"""Two-link planar Large Space Manipulator (the LSM paper), ``models/lsm.xml``.

The rigid inner link turns on the hinge ``shoulder``; the elbow rotor, mount ``elbow`` on the
hinge ``elbow``, carries the flexible outer link as a ``hub`` root (I_h, a_h of Table 1) with
the payload as its tip body. ``shoulder_locked`` removes the shoulder joint: the paper's
one-link configuration, whose outer-link modes are exactly the analytic hub-beam-payload
ones. Joint angles are measured from the initial configuration (``shoulder_deg``,
``elbow_deg``, the elbow's relative to the inner link).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field

from flexlink.arms.base import Arm, ArmConfig, planar_inertial, quat_z
from flexlink.links.base import digits

Positive = Annotated[float, Field(gt=0)]


class LSMConfig(ArmConfig):
    """Inner link: ``inner_length`` shoulder to elbow axis [m], ``inner_mass`` [kg] at its
    middle with ``inner_inertia`` [kg m^2] about its centre; ``elbow_mass`` [kg], the elbow
    drive's stator and air pad, on the elbow axis."""

    kind: Literal["lsm"] = "lsm"
    inner_length: Positive
    inner_mass: Positive
    inner_inertia: Positive
    elbow_mass: Annotated[float, Field(ge=0)] = 0.0
    shoulder_deg: float = 0.0
    elbow_deg: float = 0.0
    shoulder_locked: bool = False


class LSM(Arm):
    Config = LSMConfig
    model = "lsm.xml"
    mounts = ("elbow",)

    def configure(self, spec):
        c = self.config
        inner, elbow = spec.body("inner"), spec.body("elbow")
        L = c.inner_length
        mass = c.inner_mass + c.elbow_mass
        com = (c.inner_mass * L / 2 + c.elbow_mass * L) / mass
        izz = c.inner_inertia + c.inner_mass * (L / 2 - com) ** 2 + c.elbow_mass * (L - com) ** 2
        inner.quat = quat_z(math.radians(c.shoulder_deg))
        planar_inertial(inner, mass, (com, 0.0, 0.0), izz)
        if c.shoulder_locked:
            spec.delete(inner.joints[0])
        geom = spec.geom("inner")
        geom.pos = digits([L / 2, 0.0, 0.0])
        geom.size = digits([L / 2, 0.03, 0.02])
        elbow.pos = digits([L, 0.0, 0.0])
        elbow.quat = quat_z(math.radians(c.elbow_deg))
