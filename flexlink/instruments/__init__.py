"""Layer 4: sensors and actuators; the kinds are entry points of the groups
``flexlink.sensors`` and ``flexlink.actuators``."""

from flexlink.instruments.base import Actuator, InstrumentError, Sensor

__all__ = ["Actuator", "InstrumentError", "Sensor"]
