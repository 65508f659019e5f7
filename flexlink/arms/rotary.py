"""Single-link rotary arm (seeds 004 and 001): one link on a driven hub, ``models/rotary.xml``.

Mount ``hub``, turning on the hinge ``hub``: the link's root is a ``hub`` root whose inertia
I_h is the hub's own and whose offset is the hub radius r (seed 004: r = 0.075 m; seed 001:
the beam clamped to the motor shaft). The drive (gear, rotor inertia, Coulomb friction of a
harmonic drive, torque limits) is the scenario's ``motor`` actuator on joint ``hub``.
"""

from __future__ import annotations

from typing import Literal

from flexlink.arms.base import Arm, ArmConfig


class RotaryConfig(ArmConfig):
    kind: Literal["rotary"] = "rotary"


class Rotary(Arm):
    Config = RotaryConfig
    model = "rotary.xml"
    mounts = ("hub",)
