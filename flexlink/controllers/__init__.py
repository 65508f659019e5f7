"""Layer 5: controllers, one protocol (``reset``, ``step(t, inputs) -> outputs``, a rate),
organised by family; the kinds are entry points of the group ``flexlink.controllers``."""

from flexlink.controllers.base import Controller, ControllerConfig

__all__ = ["Controller", "ControllerConfig"]
