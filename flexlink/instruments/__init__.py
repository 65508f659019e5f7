"""Layer 4: sensors and actuators. Importing this package registers the built-in kinds."""

from flexlink.instruments import actuators, sensors  # noqa: F401  (register kinds)
from flexlink.instruments.base import Actuator, InstrumentError, Sensor

__all__ = ["Actuator", "InstrumentError", "Sensor"]
