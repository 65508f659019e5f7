"""``remote``: a controller outside the process, the stand-in ``flexlink serve`` puts in place
of the scenario controllers it replaces (``flexlink.remote``).

At each of its sample instants it samples its inputs like the controller it stands for (so the
sensors keep their clock and noise) and its outputs, the commands on its actuators, are what
its ``source(t)`` returns: the server's round trip with the client. It keeps the replaced
controller's ``reference``, so the step metrics measure the response as they would have.
The kind is registered by ``flexlink.remote``, not as an entry point: scenario files cannot
name it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from flexlink.controllers.base import Controller, ControllerConfig
from flexlink.signals import Signal, bound


class RemoteConfig(ControllerConfig):
    kind: Literal["remote"] = "remote"
    inputs: list[str] = []
    reference: Signal | None = None


class Remote(Controller):
    Config = RemoteConfig

    def __init__(self, name, config):
        super().__init__(name, config)
        self.reference = config.reference
        #: t -> the commands on ``config.outputs`` (a float for one); set by the server
        self.source: Callable[[float], object] | None = None

    def bind(self, rig):
        if self.reference is not None:
            self.reference = bound(self.config.reference, rig, self.config.rate, "reference")

    def law(self, bus, inputs):
        return self.source
