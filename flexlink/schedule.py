"""Layer 6: when things happen in a run: the clocks, their hyperperiod and the controllers' order.

Every controller has a clock (its rate, a whole number of physics steps, ``period``); a sensor
is sampled by the fastest clock of the controllers that read it, else at
``simulation.record_rate``. Within a sample instant the due controllers run in dependency order
(a controller after those whose signals it reads); in a cycle the scenario order decides. The
pattern of due clocks repeats every hyperperiod (the periods' least common multiple), so a run
plans each of its phases once (``Phase``). Nothing here knows MuJoCo.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from math import lcm

from flexlink.errors import keyed


@dataclass
class Clock:
    """Sample instants every ``period`` physics steps, with what happens at them; ``commands``:
    the actuators it drives fastest, whose summed commands its log keeps."""

    rate: float
    period: int
    sensors: list = field(default_factory=list)
    controllers: list = field(default_factory=list)
    commands: list = field(default_factory=list)


@dataclass
class Phase:
    """What a sample instant at one phase of the hyperperiod does, bound to the run's bus."""

    gap: int  # physics steps to the next sample instant
    forward: Callable[[], None]  # the forward pass at the instant
    products: list  # product() of the linear link sensors, writing their bus slots
    reads: list  # (bus or its floats, index, sample()) of the chains after a product and the other sensors
    controllers: list  # run(t) of the due controllers, in dependency order
    logs: list  # write() of the clocks' logs


def period(rate: float, dt: float, source: str, key: str) -> int:
    """Physics steps of dt per sample at ``rate`` [Hz]; a rate whose period is not a whole
    number of steps is a ``ScenarioError`` naming ``key`` of ``source``."""
    steps = round(1.0 / (rate * dt))
    if steps < 1 or abs(steps * dt * rate - 1.0) > 1e-9:
        raise keyed(source, key, f"1/rate = {1 / rate:g} s must be a whole multiple of the timestep dt = {dt:g} s")
    return steps


def dependency_order(controllers: dict) -> list:
    """Controllers in an order where each follows those whose signals it reads; within
    that, and to break a cycle, the scenario order."""
    names = list(controllers)
    owner = {f"{name}.{port}": name for name, c in controllers.items() for port in c.output_names()}
    after = {n: {owner[s] for s in controllers[n].inputs if s in owner and owner[s] != n} for n in names}
    order, done = [], set()
    while len(order) < len(names):
        ready = [n for n in names if n not in done and after[n] <= done]
        nxt = ready[0] if ready else next(n for n in names if n not in done)  # a cycle: scenario order
        order.append(nxt)
        done.add(nxt)
    return [controllers[n] for n in order]


class Schedule:
    """The clocks of a run (fastest first), its controllers' order and its hyperperiod."""

    def __init__(self, sensors: dict, actuators: list[str], controllers: dict, record_rate: float, dt: float,
                 source: str):
        self.order = dependency_order(controllers)
        clocks: dict[int, Clock] = {}
        for name, ctrl in controllers.items():
            steps = period(ctrl.config.rate, dt, source, f"controllers.{name}.rate")
            clocks.setdefault(steps, Clock(ctrl.config.rate, steps)).controllers.append(ctrl)
        # each sensor is sampled by the fastest clock that reads it, or the record clock
        record = period(record_rate, dt, source, "simulation.record_rate")
        for sensor in sensors.values():
            own = set(sensor.channel_names())
            readers = [p for p, clk in clocks.items() if any(own & set(ctrl.inputs) for ctrl in clk.controllers)]
            steps = min(readers) if readers else record
            clocks.setdefault(steps, Clock(1.0 / (steps * dt), steps)).sensors.append(sensor)
        # the record clock always ticks, so recorders see sample instants without any sensors
        clocks.setdefault(record, Clock(record_rate, record))
        self.clocks = sorted(clocks.values(), key=lambda c: c.period)
        # each actuator's command is logged at its fastest driver's clock
        for act in actuators:
            fastest = min((c for c in self.clocks for ctrl in c.controllers if act in ctrl.config.outputs),
                          key=lambda c: c.period, default=None)
            if fastest is not None:
                fastest.commands.append(act)
        self.periods = [c.period for c in self.clocks]
        self.hyperperiod = lcm(*self.periods)

    def clock_of(self, sensor) -> Clock:
        """The clock that samples ``sensor``."""
        return next(c for c in self.clocks if sensor in c.sensors)

    def due(self, phase: int) -> tuple[list[Clock], int]:
        """The clocks due at ``phase`` of the hyperperiod, and the physics steps to the next
        sample instant."""
        return [c for c in self.clocks if phase % c.period == 0], min(p - phase % p for p in self.periods)
