"""Layer 6: the signal bus as a plain value: its slot layout, the clocks' logs of it, the series.

The bus is one array: a slot for every sensor channel (``hub_angle``, ``tip_accel.y``), then
for every controller output (``<controller>.<port>``: its commands, named after their
actuators, then the kind's signals), then each actuator's summed command. ``Layout`` says where
each name lives and which slots drive each actuator; ``ClockLog`` keeps a clock's rows of the
bus and reads them back as the ``Result``'s series. Nothing here knows MuJoCo.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flexlink.errors import keyed


@dataclass
class Series:
    t: np.ndarray
    values: np.ndarray  # (samples,) or (samples, channels)


@dataclass
class Result:
    """Time series keyed by ``sensors/<channel>``, ``actuators/<name>`` (the summed command)
    and ``controllers/<name>/<port>``, and the final state."""

    series: dict[str, Series]
    time: float
    qpos: np.ndarray
    qvel: np.ndarray

    def __getitem__(self, key: str) -> np.ndarray:
        return self.series[key].values

    def t(self, key: str) -> np.ndarray:
        return self.series[key].t

    def keys(self):
        return self.series.keys()


@dataclass(frozen=True)
class Wires:
    """A controller's connections: the bus slots it reads, the actuators its commands drive
    and all its output ports (the commands first, then its signals)."""

    inputs: Sequence[str]
    drives: Sequence[str]
    ports: Sequence[str]


@dataclass(frozen=True)
class Layout:
    """Where each name lives on the bus (see the module docstring)."""

    slots: dict[str, int]  # sensor channel or controller output -> its slot
    keys: list[str]  # the Result key of each slot
    sensor_slots: dict[str, slice]  # sensor -> its channels' slots
    outputs: dict[str, range]  # controller -> its output slots
    inputs: dict[str, np.ndarray]  # controller -> the slots it reads, in port order
    actuator_index: dict[str, int]  # actuator -> its command's place after the slots
    drivers: list[list[int]]  # actuator i's driving slots, in scenario order

    @classmethod
    def of(cls, channels: Mapping[str, Sequence[str]], controllers: Mapping[str, Wires], actuators: Sequence[str],
           source: str) -> Layout:
        """The layout of sensors (name -> channels), controllers and actuators, in that order;
        a wire to nothing is a ``ScenarioError`` naming the controller's key in ``source``."""
        slots: dict[str, int] = {}
        keys: list[str] = []
        sensor_slots: dict[str, slice] = {}
        for sensor, names in channels.items():
            first = len(slots)
            for channel in names:
                slots[channel] = len(slots)
                keys.append(f"sensors/{channel}")
            sensor_slots[sensor] = slice(first, len(slots))
        outputs: dict[str, range] = {}
        for name, wires in controllers.items():
            for k, act in enumerate(wires.drives):
                if act not in actuators:
                    raise keyed(source, f"controllers.{name}.outputs[{k}]", f"no actuator {act!r}")
            first = len(slots)
            for port in wires.ports:
                slot = f"{name}.{port}"
                if slot in slots:
                    raise keyed(source, f"controllers.{name}", f"bus slot {slot!r} is already a sensor channel")
                slots[slot] = len(slots)
                keys.append(f"controllers/{name}/{port}")
            outputs[name] = range(first, len(slots))
        inputs = {}
        for name, wires in controllers.items():
            for k, slot in enumerate(wires.inputs):
                if slot not in slots:
                    raise keyed(source, f"controllers.{name}.inputs[{k}]",
                                f"no sensor channel or controller signal {slot!r}")
            inputs[name] = np.array([slots[s] for s in wires.inputs], dtype=int)
        drivers = [[int(outputs[name][k]) for name, wires in controllers.items()
                    for k, out in enumerate(wires.drives) if out == act] for act in actuators]
        return cls(slots, keys, sensor_slots, outputs, inputs, {a: i for i, a in enumerate(actuators)}, drivers)

    @property
    def channels(self) -> list[str]:
        """The sensor channels, in bus order."""
        return [k.removeprefix("sensors/") for k in self.keys if k.startswith("sensors/")]

    @property
    def size(self) -> int:
        """Slots and commands: the length of the bus."""
        return len(self.slots) + len(self.actuator_index)

    def command(self, actuator: int) -> int:
        """The bus index of actuator ``actuator``'s summed command."""
        return len(self.slots) + actuator

    def read(self, bus: np.ndarray) -> dict[str, float]:
        """Every slot and actuator command of ``bus``, keyed like the Result."""
        values = bus.tolist()
        out = dict(zip(self.keys, values))
        out.update({f"actuators/{name}": values[len(self.slots) + i] for name, i in self.actuator_index.items()})
        return out


class ClockLog:
    """Rows of one clock's sensor channels, its controllers' outputs and the commands of the
    actuators it drives fastest; grown as the run goes. Row k is the clock's sample instant k,
    at physics step k * period, at time k * period * dt."""

    def __init__(self, layout: Layout, bus: np.ndarray, period: int, dt: float, sensors: Sequence[str],
                 controllers: Sequence[str], commands: Sequence[str]):
        self.layout, self.period, self.dt = layout, period, dt
        spans = [layout.sensor_slots[s] for s in sensors]
        self.sensor_cols = [i for span in spans for i in range(span.start, span.stop)]
        self.cols = np.array(self.sensor_cols + [i for c in controllers for i in layout.outputs[c]], dtype=int)
        self.acts = np.array([layout.actuator_index[a] for a in commands], dtype=int)
        # whole rows of the bus, commands included (one contiguous copy per instant); the
        # columns are picked when the series are read
        self.bus = bus
        self.y = np.empty((0, len(bus)))
        self.k = 0
        self.sent = 0

    def reserve(self, step: int) -> None:
        """Room for the rows up to physics step ``step`` (at least doubling when it grows)."""
        n = step // self.period + 1
        if n > len(self.y):
            y = np.empty((max(n, 2 * len(self.y)), self.y.shape[1]))
            y[: self.k] = self.y[: self.k]
            self.y = y

    def write(self) -> None:
        """The bus as the next row (room reserved by ``reserve``)."""
        k = self.k
        self.y[k] = self.bus
        self.k = k + 1

    def series(self, start: int = 0) -> dict[str, Series]:
        """The rows from ``start`` on, keyed like the Result."""
        rows = slice(start, self.k)
        t = np.arange(start, self.k) * self.period * self.dt  # as the loop's step * dt
        keys, names, first = self.layout.keys, list(self.layout.actuator_index), len(self.layout.slots)
        n = len(self.sensor_cols)
        out = {keys[i]: Series(t, self.y[rows, i].copy()) for i in self.cols[:n]}
        out.update({f"actuators/{names[i]}": Series(t, self.y[rows, first + i].copy()) for i in self.acts})
        out.update({keys[i]: Series(t, self.y[rows, i].copy()) for i in self.cols[n:]})
        return out

    def fresh(self) -> dict[str, Series]:
        """The rows written since the last call."""
        out = self.series(self.sent)
        self.sent = self.k
        return out
