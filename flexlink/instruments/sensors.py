"""Built-in sensor kinds. Each returns the transducer's output; the electrical chain
(``electrical = {...}`` in the scenario) turns it into what the ADC delivers."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field

from flexlink.instruments.base import Sensor, SensorConfig
from flexlink.registry import SENSORS

Positive = Annotated[float, Field(gt=0)]


class JointConfig(SensorConfig):
    kind: Literal["joint"] = "joint"
    joint: str
    quantity: Literal["position", "velocity"] = "position"


@SENSORS.register("joint")
class JointSensor(Sensor):
    """Position [rad or m] or velocity of any hinge or slide joint (hub, slider)."""

    Config = JointConfig

    def bind(self, rig):
        joint = self.joint_of(rig, self.config.joint)
        self._adr = joint.qposadr[0] if self.config.quantity == "position" else joint.dofadr[0]
        self._array = "qpos" if self.config.quantity == "position" else "qvel"

    def measure(self, data):
        return getattr(data, self._array)[self._adr]


class EncoderConfig(SensorConfig):
    kind: Literal["encoder"] = "encoder"
    joint: str
    resolution_deg: Positive = 0.072  # least count; seed 001: 5000 counts/rev


@SENSORS.register("encoder")
class Encoder(Sensor):
    """Incremental encoder: the joint angle truncated to whole counts (rad)."""

    Config = EncoderConfig

    def bind(self, rig):
        self._adr = self.joint_of(rig, self.config.joint).qposadr[0]
        self._count = math.radians(self.config.resolution_deg)

    def measure(self, data):
        return math.floor(data.qpos[self._adr] / self._count + 1e-9) * self._count


class TachometerConfig(SensorConfig):
    kind: Literal["tachometer"] = "tachometer"
    joint: str
    gain: float = 1.0  # V per rad/s


@SENSORS.register("tachometer")
class Tachometer(Sensor):
    """Tachogenerator: V = gain * joint rate."""

    Config = TachometerConfig

    def bind(self, rig):
        self._adr = self.joint_of(rig, self.config.joint).dofadr[0]

    def measure(self, data):
        return self.config.gain * data.qvel[self._adr]


__all__ = ["JointSensor", "Encoder", "Tachometer"]
