"""Layer 6: the experiment loop.

Physics runs at the rig's timestep dt inside MuJoCo (``mj_step`` with ``nstep`` substeps
between sample instants); Python runs once per sample instant. Every controller has a clock
(its rate, a whole number of physics steps); the sensors it reads are sampled at its instants
through their electrical chains; its outputs drive actuators through a zero-order hold,
optionally one sample late (computation delay). Sensors that no controller reads are sampled
at ``simulation.record_rate``. Everything is deterministic given ``simulation.seed``.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from flexlink import controllers as _controllers  # noqa: F401  (registers kinds)
from flexlink import instruments as _instruments  # noqa: F401  (registers kinds)
from flexlink import rig as rig_mod
from flexlink import scenario as scenario_mod
from flexlink.instruments.base import InstrumentError
from flexlink.registry import ACTUATORS, CONTROLLERS, SENSORS
from flexlink.scenario import Scenario, ScenarioError


@dataclass
class Clock:
    """Sample instants every ``period`` physics steps, with what happens at them."""

    rate: float
    period: int
    sensors: list = field(default_factory=list)
    controllers: list = field(default_factory=list)


@dataclass
class Series:
    t: np.ndarray
    values: np.ndarray  # (samples,) or (samples, channels)


@dataclass
class Result:
    """Time series keyed by channel (``sensors/<channel>``, ``actuators/<name>``,
    ``controllers/<name>/<signal>``) and the final state."""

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


class Experiment:
    """A rig with its instruments and controllers, ready to run."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.sensors = self._make(SENSORS, "sensors")
        self.actuators = self._make(ACTUATORS, "actuators")
        self.controllers = self._make(CONTROLLERS, "controllers")
        self.rig = rig_mod.build(scenario, attach=self._attach)
        for section in ("sensors", "actuators"):
            for name, inst in getattr(self, section).items():
                with self._keyed(section, name):
                    inst.bind(self.rig)
        for name, ctrl in self.controllers.items():
            with self._keyed("controllers", name):
                ctrl.bind(self.rig)
        self._wire()

    def _attach(self, rig: rig_mod.Rig) -> None:
        for section in ("sensors", "actuators"):
            for name, inst in getattr(self, section).items():
                with self._keyed(section, name):
                    inst.attach(rig)

    @classmethod
    def from_file(cls, path: str | Path, overrides: list[str] | None = None) -> Experiment:
        return cls(scenario_mod.load(path, overrides))

    # ---- construction ---------------------------------------------------------------------
    def _error(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.scenario.source}: {key}: {message}")

    @contextmanager
    def _keyed(self, section: str, name: str):
        """Turn an instrument's config error into a one-line scenario error naming the key."""
        try:
            yield
        except InstrumentError as exc:
            raise self._error(f"{section}.{name}.{exc.key}", str(exc)) from None
        except ScenarioError:
            raise
        except ValueError as exc:
            raise self._error(f"{section}.{name}", str(exc)) from None

    def _make(self, registry, section: str) -> dict:
        out = {}
        for name, config in getattr(self.scenario, section).items():
            with self._keyed(section, name):
                out[name] = registry.get(config.kind)(name, config)
        return out

    def _wire(self) -> None:
        dt = self.rig.model.opt.timestep
        self.dt = dt
        self.channels: dict[str, tuple] = {}
        for sensor in self.sensors.values():
            for k, channel in enumerate(sensor.channel_names()):
                self.channels[channel] = (sensor, k)
        self.actuator_index = {name: i for i, name in enumerate(self.actuators)}
        driven: dict[str, str] = {}
        clocks: dict[int, Clock] = {}
        for name, ctrl in self.controllers.items():
            c = ctrl.config
            for k, channel in enumerate(c.inputs):
                if channel not in self.channels:
                    raise self._error(f"controllers.{name}.inputs[{k}]", f"no sensor channel {channel!r}")
            for k, act in enumerate(c.outputs):
                if act not in self.actuators:
                    raise self._error(f"controllers.{name}.outputs[{k}]", f"no actuator {act!r}")
                if act in driven:
                    raise self._error(f"controllers.{name}.outputs[{k}]", f"actuator {act!r} is already driven by {driven[act]!r}")
                driven[act] = name
            period = self._period(c.rate, f"controllers.{name}.rate")
            clock = clocks.setdefault(period, Clock(c.rate, period))
            clock.controllers.append(ctrl)
            ctrl.input_index = np.array([self._channel_slot(ch) for ch in c.inputs], dtype=int)
            ctrl.output_index = np.array([self.actuator_index[a] for a in c.outputs], dtype=int)
        # each sensor is sampled by the fastest clock that reads it, or the record clock
        record = self._period(self.scenario.simulation.record_rate, "simulation.record_rate")
        for sensor in self.sensors.values():
            own = set(sensor.channel_names())
            readers = [p for p, clk in clocks.items()
                       if any(own & set(ctrl.config.inputs) for ctrl in clk.controllers)]
            period = min(readers) if readers else record
            clock = clocks.setdefault(period, Clock(1.0 / (period * dt), period))
            clock.sensors.append(sensor)
        # the record clock always ticks, so recorders see sample instants without any sensors
        clocks.setdefault(record, Clock(self.scenario.simulation.record_rate, record))
        self.clocks = sorted(clocks.values(), key=lambda c: c.period)

    def _channel_slot(self, channel: str) -> int:
        return list(self.channels).index(channel)

    def _period(self, rate: float, key: str) -> int:
        period = round(1.0 / (rate * self.dt))
        if period < 1 or abs(period * self.dt * rate - 1.0) > 1e-9:
            raise self._error(key, f"1/rate = {1 / rate:g} s must be a whole multiple of the timestep dt = {self.dt:g} s")
        return period

    # ---- running --------------------------------------------------------------------------
    def run(self, duration: float | None = None, on_sample=None, on_series=None,
            series_every: float = 1.0) -> Result:
        """Run from qpos0 at rest for ``duration`` (default: the scenario's) and return the
        recorded series. ``on_sample(t, data)`` is called at every sample instant (viewers,
        recorders, progress bars); ``on_series(chunk)`` about every ``series_every`` simulated
        seconds, and at the end, with the rows recorded since its last call (streaming)."""
        m, d = self.rig.model, self.rig.data
        mujoco.mj_resetData(m, d)
        mujoco.mj_forward(m, d)
        duration = self.scenario.simulation.duration if duration is None else duration
        total = int(round(duration / self.dt))
        seeds = np.random.SeedSequence(self.scenario.simulation.seed).spawn(len(self.sensors))
        for seed, name in zip(seeds, sorted(self.sensors)):
            sensor = self.sensors[name]
            clock = next(c for c in self.clocks if sensor in c.sensors)
            sensor.realise(clock.rate, np.random.default_rng(seed))
        for ctrl in self.controllers.values():
            ctrl.reset()
        latest = np.zeros(len(self.channels))
        # a sensor's channels are contiguous in ``latest``
        slots = {s.name: slice(self._channel_slot(s.channel_names()[0]), self._channel_slot(s.channel_names()[-1]) + 1)
                 for s in self.sensors.values()}
        commands = np.zeros(len(self.actuators))
        pending = {name: None for name, c in self.controllers.items() if c.config.delay}
        qfrc = np.zeros(m.nv)
        actuators = list(self.actuators.values())
        logs = {id(c): _ClockLog(c, total, slots, len(self.actuators)) for c in self.clocks}

        readers = {id(c): [(slots[s.name], s.sample) for s in c.sensors] for c in self.clocks}
        periods = [c.period for c in self.clocks]
        flush_every = max(1, int(round(series_every / self.dt)))
        next_flush = flush_every

        step = 0
        while True:
            t = step * self.dt
            due = [c for c in self.clocks if step % c.period == 0]
            # positions, site frames and sensordata of the state at t (mj_step leaves those of
            # the last substep's start)
            mujoco.mj_forward(m, d)
            for clock in due:
                for slot, sample in readers[id(clock)]:
                    latest[slot] = sample(d)
            for clock in due:
                for ctrl in clock.controllers:
                    u = ctrl.step(t, latest[ctrl.input_index])
                    if ctrl.name in pending:
                        u, pending[ctrl.name] = pending[ctrl.name], u
                    if u is not None:
                        commands[ctrl.output_index] = u
            if actuators:
                qfrc[:] = 0.0
                for i, act in enumerate(actuators):
                    act.apply(d, commands[i], qfrc)
                d.qfrc_applied[:] = qfrc
            for clock in due:
                logs[id(clock)].write(t, latest, commands)
            if on_sample is not None:
                on_sample(t, d)
            if on_series is not None and (step >= next_flush or step >= total):
                next_flush += flush_every
                on_series({k: v for log in logs.values() for k, v in log.fresh(self).items()})
            if step >= total:
                break
            nxt = min(min((step // p + 1) * p for p in periods), total)
            mujoco.mj_step(m, d, nstep=nxt - step)
            step = nxt
        series: dict[str, Series] = {}
        for log in logs.values():
            series.update(log.series(self))
        return Result(series, d.time, d.qpos.copy(), d.qvel.copy())


class _ClockLog:
    """Preallocated rows of one clock's sensor channels and its controllers' outputs."""

    def __init__(self, clock: Clock, total_steps: int, slots: dict, n_actuators: int):
        self.clock = clock
        n = total_steps // clock.period + 1
        self.cols = np.array([i for s in clock.sensors for i in range(slots[s.name].start, slots[s.name].stop)], dtype=int)
        self.outs = np.array([i for c in clock.controllers for i in c.output_index], dtype=int)
        self.t = np.empty(n)
        self.y = np.empty((n, len(self.cols)))
        self.u = np.empty((n, len(self.outs)))
        self.k = 0
        self.sent = 0

    def write(self, t, latest, commands) -> None:
        k = self.k
        if k < len(self.t):
            self.t[k] = t
            self.y[k] = latest[self.cols]
            self.u[k] = commands[self.outs]
            self.k = k + 1

    def series(self, exp: Experiment, start: int = 0) -> dict[str, Series]:
        """The rows from ``start`` on, keyed by channel."""
        rows = slice(start, self.k)
        t = self.t[rows]
        names = list(exp.channels)
        out = {f"sensors/{names[i]}": Series(t, self.y[rows, j]) for j, i in enumerate(self.cols)}
        actuators = list(exp.actuators)
        out.update({f"actuators/{actuators[i]}": Series(t, self.u[rows, j]) for j, i in enumerate(self.outs)})
        return out

    def fresh(self, exp: Experiment) -> dict[str, Series]:
        """The rows written since the last call."""
        out = self.series(exp, self.sent)
        self.sent = self.k
        return out
