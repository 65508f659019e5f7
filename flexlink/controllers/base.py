"""The controller protocol shared by every family."""

from __future__ import annotations

from typing import Annotated, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class ControllerConfig(BaseModel):
    """``rate`` [Hz] is the controller's sample rate; ``inputs`` name sensor channels (read at
    its sample instants), ``outputs`` name actuators (held between samples: zero-order hold).
    ``delay`` adds a one-sample computation delay: outputs computed at t_k apply at t_k+1."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: str
    rate: Annotated[float, Field(gt=0)]
    inputs: list[str] = []
    outputs: Annotated[list[str], Field(min_length=1)]
    delay: bool = False


class Controller:
    Config: ClassVar[type[ControllerConfig]] = ControllerConfig
    kind: ClassVar[str] = ""
    #: number of inputs the law needs (None: any)
    n_inputs: ClassVar[tuple[int, ...] | None] = None

    def __init__(self, name: str, config: ControllerConfig):
        self.name = name
        self.config = config
        self.dt = 1.0 / config.rate
        if self.n_inputs is not None and len(config.inputs) not in self.n_inputs:
            raise ValueError(f"inputs: {self.kind} takes {' or '.join(map(str, self.n_inputs))} inputs")
        self.reset()

    def bind(self, rig) -> None:
        """Take what the law needs from the built rig, e.g. an arm's kinematics (default: nothing)."""

    def reset(self) -> None:
        """Clear internal state before a run."""

    def step(self, t: float, inputs: np.ndarray) -> np.ndarray:
        """Outputs (one per actuator in ``config.outputs``) from the inputs sampled at t."""
        raise NotImplementedError
