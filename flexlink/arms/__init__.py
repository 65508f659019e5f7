"""Layer 3: arms — the rigid parts of each manipulator (``models/*.xml``: hubs, drives, the
LSM's inner link, sliders, platform, clamp) with named mount bodies, and the builders that
place the links on them. Kinds register in ``flexlink.registry.ARMS``; third-party arms come
through entry points in the group ``flexlink.arms``."""

from flexlink.arms import bench, clamp, lsm, prr, rotary  # noqa: F401  (register the built-in kinds)
from flexlink.arms.base import Arm, ArmConfig
from flexlink.registry import ARMS

__all__ = ["ARMS", "Arm", "ArmConfig"]
