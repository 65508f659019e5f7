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

from typing import Annotated, Literal

import mujoco
from pydantic import Field

from flexlink.arms.base import ROTOR_MASS, TINY_INERTIA, Arm, ArmConfig, planar_inertial
from flexlink.links.base import add_joint


class RotaryConfig(ArmConfig):
    kind: Literal["rotary"] = "rotary"
    drive_stiffness: Annotated[float, Field(gt=0)] | None = None  # N m/rad
    drive_damping: Annotated[float, Field(ge=0)] = 0.0  # N m s/rad


class Rotary(Arm):
    Config = RotaryConfig
    model = "rotary.xml"
    mounts = ("hub",)

    def configure(self, spec):
        """With a compliant drive the hub of ``models/rotary.xml`` is made anew, with its geom,
        on the ``drive`` body (MjSpec moves no body to another parent)."""
        c = self.config
        if c.drive_stiffness is None:
            if c.drive_damping:
                raise self.error("arm.drive_damping", "needs a drive_stiffness")
            return
        hub = spec.body("hub")
        geoms = [dict(name=g.name, type=g.type, size=list(g.size), rgba=list(g.rgba)) for g in hub.geoms]
        axis = list(hub.joints[0].axis)
        spec.delete(hub)
        drive = spec.worldbody.add_body(name="drive")
        drive.add_joint(name="hub", type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis)  # the drive's output, which the motor turns
        planar_inertial(drive, ROTOR_MASS, (0.0, 0.0, 0.0), TINY_INERTIA)
        hub = drive.add_body(name="hub")
        add_joint(hub, "hub_twist", mujoco.mjtJoint.mjJNT_HINGE, (0, 0, 1), c.drive_stiffness, c.drive_damping)
        for geom in geoms:
            hub.add_geom(**geom)
