"""PID/PD joint control and open-loop drive.

``pid``: u = K_p e + K_i integral(e) dt - K_d dy/dt with e = r(t) - y (derivative on the
measurement, so a reference step gives no derivative kick). Input ports: ``measured`` y and,
optionally, ``rate``, the measured dy/dt (a tachometer: Mohamed 2005's collocated PD
tau = K_p (theta_r - theta) - K_v theta_dot); without it, dy/dt is the backward difference of y. Output limited to
``output_limit`` with conditional integration (no wind-up).
``open_loop``: u = signal(t), e.g. an exciter voltage or a chirp.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from flexlink.controllers.base import Controller, ControllerConfig
from flexlink.signals import Constant, Signal, bound


class PIDConfig(ControllerConfig):
    kind: Literal["pid"] = "pid"
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    reference: Signal = Constant(kind="constant")
    output_limit: Annotated[float, Field(gt=0)] | None = None
    outputs: Annotated[list[str], Field(min_length=1, max_length=1)]


class PID(Controller):
    Config = PIDConfig
    input_ports = ("measured", "rate")
    required_ports = 1

    def __init__(self, name, config):
        self.reference = config.reference  # bound to the rig and the rate in ``bind``
        self._reference = self.reference.scalar()
        super().__init__(name, config)

    def bind(self, rig):
        self.reference = bound(self.config.reference, rig, self.config.rate, "reference")
        self._reference = self.reference.scalar()

    def reset(self) -> None:
        self.integral = 0.0
        self.previous: float | None = None

    def step(self, t, inputs):
        return np.array([self._update(t, *inputs.tolist())])

    def law(self, bus, inputs):
        update, values, slots = self._update, memoryview(bus), inputs.tolist()  # floats
        if len(slots) == 2:  # the rate port is connected
            y, rate = slots
            return lambda t: update(t, values[y], values[rate])
        y = slots[0]
        return lambda t: update(t, values[y])

    def _update(self, t: float, y: float, rate: float | None = None) -> float:
        """The command u at t from the measurement y and, connected, its rate."""
        c = self.config
        if rate is None:
            rate = 0.0 if self.previous is None else (y - self.previous) / self.dt
            self.previous = y
        error = self._reference(t) - y
        u = c.kp * error + c.ki * (self.integral + error * self.dt) - c.kd * rate
        limit = c.output_limit
        if limit is None or abs(u) < limit:
            self.integral += error * self.dt
        else:
            u = min(max(u, -limit), limit)
        return u


class OpenLoopConfig(ControllerConfig):
    kind: Literal["open_loop"] = "open_loop"
    signal: Signal
    outputs: Annotated[list[str], Field(min_length=1)]


class OpenLoop(Controller):
    Config = OpenLoopConfig
    input_ports = ()

    def __init__(self, name, config):
        self.signal = config.signal  # bound to the rig and the rate in ``bind``
        self._signal = self.signal.scalar()
        super().__init__(name, config)

    def bind(self, rig):
        self.signal = bound(self.config.signal, rig, self.config.rate, "signal")
        self._signal = self.signal.scalar()

    def step(self, t, inputs):
        return np.array([self._signal(t)] * len(self.config.outputs))
