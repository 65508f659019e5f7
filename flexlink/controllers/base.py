"""The controller protocol shared by every family: named ports on the experiment's signal bus.

A controller reads slots of the bus (sensor channels, other controllers' signals
``<controller>.<signal>``) at its sample instants and returns one vector: a command for each
actuator in ``outputs`` (held between samples, zero-order hold; several controllers' commands
on one actuator add), followed by the kind's extra signals (``signal_names``). Every output is
published on the bus, commands as ``<controller>.<actuator>``, so other controllers and the
recording can read them (python-control's named ports, ``iosys.py``, and ``summing_junction``).

A law designed on the rig gets the ``Plant`` (the rig with its bound sensors and actuators,
what ``flexlink.lti`` linearises, and the experiment's controllers) in ``design``, after
``bind``: every design on the rig happens there.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Annotated, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator


class ControllerConfig(BaseModel):
    """``rate`` [Hz] is the controller's sample rate. ``inputs`` name bus slots read at its
    sample instants: a list in the order of the kind's ``input_ports``, or a table
    ``{port = slot}``. ``outputs`` name the actuators its commands drive (none: a controller
    that only publishes signals). ``delay`` is a computation delay of n samples (``true``: one):
    outputs computed at t_k apply at t_k+n, a phase lag of n omega / rate. ``active = [t_on, t_off]`` [s]: outside it the controller
    is not stepped and its outputs are 0."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: str
    rate: Annotated[float, Field(gt=0)]
    inputs: list[str] | dict[str, str] = []
    outputs: list[str] = []
    delay: Annotated[int, Field(ge=0, le=1000)] = 0
    active: tuple[float, float] | None = None

    @field_validator("delay", mode="before")
    @classmethod
    def _samples(cls, delay):
        return int(delay) if isinstance(delay, bool) else delay

    @field_validator("active")
    @classmethod
    def _window(cls, active):
        if active is not None and not active[0] < active[1]:
            raise ValueError(f"[t_on, t_off] needs t_on < t_off, got {list(active)}")
        return active


@dataclass(frozen=True)
class Plant:
    """The rig with its bound sensors and actuators: what a controller's design sees of the
    experiment (``flexlink.lti`` takes it as it takes an ``Experiment``). ``controllers``: the
    experiment's controllers by name, configured but not all designed yet (a design reads their
    configs, e.g. the PD loops it closes around the plant, ``synthesis.link_plant``)."""

    rig: object
    sensors: dict
    actuators: dict
    controllers: dict = field(default_factory=dict)

    @property
    def channels(self) -> list[str]:
        """The sensor channels, in the experiment's order."""
        return [channel for sensor in self.sensors.values() for channel in sensor.channel_names()]


class Controller:
    Config: ClassVar[type[ControllerConfig]] = ControllerConfig
    kind: ClassVar[str] = ""
    #: names of the input ports in order (None: any number of unnamed inputs)
    input_ports: ClassVar[tuple[str, ...] | None] = None
    #: how many of ``input_ports`` must be connected (the rest are optional); None: all
    required_ports: ClassVar[int | None] = None

    def __init__(self, name: str, config: ControllerConfig):
        self.name = name
        self.config = config
        self.dt = 1.0 / config.rate
        self.inputs = self._connect(config.inputs)
        self.reset()

    def _connect(self, inputs: list[str] | dict[str, str]) -> list[str]:
        """The bus slots of the connected ports, in port order."""
        ports = self.input_ports
        if isinstance(inputs, dict):
            if ports is None:
                raise ValueError(f"inputs: a {self.kind} controller takes a list of inputs, not a table")
            unknown = sorted(set(inputs) - set(ports))
            if unknown:
                raise ValueError(f"inputs: {self.kind} has no port {unknown[0]!r} (ports: {', '.join(ports)})")
            given = [p for p in ports if p in inputs]
            if given != list(ports[: len(given)]):
                raise ValueError(f"inputs: connect the ports of {self.kind} in order: {', '.join(ports)}")
            inputs = [inputs[p] for p in given]
        if ports is not None:
            least = len(ports) if self.required_ports is None else self.required_ports
            if not least <= len(inputs) <= len(ports):
                count = str(len(ports)) if least == len(ports) else f"{least} to {len(ports)}"
                raise ValueError(f"inputs: {self.kind} takes {count} inputs ({', '.join(ports)})")
        return list(inputs)

    def connected(self, port: str) -> bool:
        """Whether the named input port is connected."""
        return self.input_ports is not None and self.input_ports.index(port) < len(self.inputs)

    def signal_names(self) -> list[str]:
        """The kind's published signals after the commands (default: none)."""
        return []

    def output_names(self) -> list[str]:
        """Every output port: the commands (named after their actuators), then the signals."""
        return list(self.config.outputs) + self.signal_names()

    def bind(self, rig) -> None:
        """Take what the law needs from the built rig, e.g. an arm's kinematics (default: nothing)."""

    def design(self, plant: Plant) -> None:
        """Design the law on the plant, e.g. on its linearisation (``flexlink.lti``), after
        ``bind`` (default: nothing)."""

    def reset(self) -> None:
        """Clear internal state before a run."""

    def step(self, t: float, inputs: np.ndarray) -> np.ndarray:
        """The outputs (``output_names``) from the inputs sampled at t, in port order."""
        raise NotImplementedError

    def law(self, bus: np.ndarray, inputs: np.ndarray) -> Callable[[float], np.ndarray | float]:
        """``step`` bound to the experiment's signal bus, as the loop calls it at every sample
        instant: a function of t that reads the input slots ``inputs`` of ``bus`` and returns the
        outputs, a float where there is one output (``output_names``). A kind may return a
        faster function with the same arithmetic."""
        step = self.step
        if len(self.output_names()) == 1:
            return lambda t: step(t, bus[inputs]).item(0)
        return lambda t: step(t, bus[inputs])
