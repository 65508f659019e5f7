"""Layer 3: arms — the rigid parts of each manipulator (``models/*.xml``: hubs, drives, the
LSM's inner link, sliders, platform, clamp) with named mount bodies, and the builders that
place the links on them. Kinds are entry points of the group ``flexlink.arms``
(``flexlink.registry.ARMS``)."""

from flexlink.arms.base import Arm, ArmConfig

__all__ = ["Arm", "ArmConfig"]
