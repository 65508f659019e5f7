"""Single-link rotary arm (Mohamed 2005 and the hub-angle paper): one link on a driven hub, ``models/rotary.xml``.

Mount ``hub``, turning on the hinge ``hub``: the link's root is a ``hub`` root whose inertia
I_h is the hub's own and whose offset is the hub radius r (Mohamed 2005: r = 0.075 m; the hub-angle paper:
the beam clamped to the motor shaft). The drive (gear, rotor inertia, Coulomb friction of a
harmonic drive, torque limits) is the scenario's ``motor`` actuator on joint ``hub``.

A torsionally compliant drive (``drive_stiffness`` k_d [N m/rad], ``drive_damping`` c_d
[N m s/rad]; a harmonic drive's flexspline): the joint ``hub`` becomes the drive's output
shaft, a body ``drive`` on the axis that the motor turns (its reflected rotor inertia and
friction act there, as do encoders on joint ``hub``), and the hub turns on the hinge
``hub_twist`` relative to it, with the spring-damper k_d, c_d. Without it the hub is rigidly
on the drive (joint ``hub`` turns the hub itself).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Annotated, Literal

from pydantic import Field

from flexlink.arms.base import ROTOR_MASS, TINY_INERTIA, Arm, ArmConfig, planar_inertial


class RotaryConfig(ArmConfig):
    kind: Literal["rotary"] = "rotary"
    drive_stiffness: Annotated[float, Field(gt=0)] | None = None  # N m/rad
    drive_damping: Annotated[float, Field(ge=0)] = 0.0  # N m s/rad


class Rotary(Arm):
    Config = RotaryConfig
    model = "rotary.xml"
    mounts = ("hub",)

    def configure(self, mj):
        c = self.config
        if c.drive_stiffness is None:
            if c.drive_damping:
                raise self.error("arm.drive_damping", "needs a drive_stiffness")
            return
        hub = self.body(mj, "hub")
        world = mj.find("worldbody")
        drive = ET.Element("body", name="drive")
        world.insert(list(world).index(hub), drive)
        world.remove(hub)
        drive.append(hub.find("joint"))  # joint "hub": the drive's output, which the motor turns
        hub.remove(hub.find("joint"))
        drive.append(planar_inertial(ROTOR_MASS, (0.0, 0.0, 0.0), TINY_INERTIA))
        ET.SubElement(hub, "joint", name="hub_twist", type="hinge", axis="0 0 1",
                      stiffness=f"{c.drive_stiffness:.12g}", damping=f"{c.drive_damping:.12g}")
        drive.append(hub)
