"""Clamped cantilever stand (the tube of the tube paper): one link with a ``clamped`` root on the fixed
mount ``clamp`` of ``models/clamp.xml``."""

from __future__ import annotations

from typing import Literal

from flexlink.arms.base import Arm, ArmConfig


class ClampConfig(ArmConfig):
    kind: Literal["clamp"] = "clamp"


class Clamp(Arm):
    Config = ClampConfig
    model = "clamp.xml"
    mounts = ("clamp",)
