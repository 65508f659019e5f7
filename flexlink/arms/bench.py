"""The bench: each link on a mount of its own, built from its root, the benches side by side.

A ``clamped`` root is fixed to the ground; a ``hub`` or ``pinned`` root sits on a rotor
``<link>_hub`` turning on the hinge ``<link>_hub_joint`` about the vertical. It is the arm of a
scenario without an ``[arm]`` table, and takes no ``mount`` keys.
"""

from __future__ import annotations

from typing import Literal

import mujoco

from flexlink.arms.base import Arm, ArmConfig
from flexlink.links.base import digits
from flexlink.scenario import LinkSpec

BENCH_SPACING = 0.3  # m between neighbouring benches along y


class BenchConfig(ArmConfig):
    kind: Literal["bench"] = "bench"


class Bench(Arm):
    Config = BenchConfig

    def mount(self, model: mujoco.MjSpec, name: str, spec: LinkSpec):
        if spec.mount is not None:
            raise self.error(f"links.{name}.mount", "the bench has no mounts (give an [arm] table)")
        y = list(self.links).index(name) * BENCH_SPACING
        if spec.root.kind == "clamped":
            return model.worldbody, (0.0, y, 0.0)
        hub = model.worldbody.add_body(name=f"{name}_hub", pos=digits([0.0, y, 0.0]))
        hub.add_joint(name=f"{name}_hub_joint", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0])
        return hub, (0.0, 0.0, 0.0)
