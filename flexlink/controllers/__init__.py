"""Layer 5: controllers, one protocol (``reset``, ``step(t, inputs) -> outputs``, a rate),
organised by family. Importing this package registers the built-in kinds."""

from flexlink.controllers import modal, pid, trajectory  # noqa: F401  (registers kinds)
from flexlink.controllers.base import Controller, ControllerConfig

__all__ = ["Controller", "ControllerConfig"]
