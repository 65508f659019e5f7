"""Layer 6: the experiment loop, a run state you can step.

Physics runs at the rig's timestep dt inside MuJoCo (``mj_step`` with ``nstep`` substeps
between sample instants); Python runs once per sample instant. Every controller has a clock
(its rate, a whole number of physics steps); the sensors it reads are sampled at its instants
through their electrical chains. Sensors that no controller reads are sampled at
``simulation.record_rate``. Everything is deterministic given the seed.

The **signal bus** is one table of named slots: every sensor channel (``hub_angle``,
``tip_accel.y``) and every controller output (``<controller>.<port>``: its commands, named after
their actuators, then the kind's signals). Controllers read slots as inputs. Within a sample
instant the due controllers run in dependency order (a controller after those whose signals
it reads); in a cycle the scenario order decides, and a signal read against that order is the
one of the previous sample instant (a one-sample delay). Each actuator's command is the sum of
the held contributions of the controllers driving it (zeroed and added anew at every instant),
plus any external command (``inject``), then passes the actuator's own limits and dynamics.

The run state (dm_control ``rl/control.py``'s shape): ``start``/``reset`` put the rig back at
qpos0 at rest and re-initialise the instruments' filters and generators, ``advance`` steps,
``observe`` reads the bus, ``result`` returns the series so far; ``run`` is start + advance.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from flexlink import divergence
from flexlink import scenario as scenario_mod
from flexlink.assembly import assemble, same_rig
from flexlink.bus import ClockLog, Layout, Result, Series, Wires
from flexlink.instruments import readout
from flexlink.runners import Commands, runner
from flexlink.scenario import Scenario
from flexlink.schedule import Phase, Schedule
from flexlink.stepping import Stepping

__all__ = ["Experiment", "Result", "Series"]  # Result and Series live in flexlink.bus

SampleCallback = Callable[[float, mujoco.MjData], None]
SeriesCallback = Callable[[dict], None]


class Experiment:
    """A rig with its instruments and controllers wired to one signal bus, ready to run: the
    facade over the assembly (``flexlink.assembly``), the bus layout (``flexlink.bus``), the
    schedule (``flexlink.schedule``), the stepping (``flexlink.stepping``), the readout
    (``flexlink.instruments.readout``) and the runners (``flexlink.runners``).

    ``reuse``: an experiment whose rig and instruments this one takes where its scenario
    differs only in controllers and seed (``assembly.same_rig``; ``reused`` says whether it
    did), making only its controllers; that experiment must not run again. ``design`` False:
    the controllers wired but not designed, to check the wiring, not to run."""

    def __init__(self, scenario: Scenario, reuse: Experiment | None = None, design: bool = True):
        self._scenario = scenario
        self.reused = reuse is not None and same_rig(reuse.scenario, scenario)
        self._parts = parts = assemble(scenario, reuse._parts if self.reused else None, design)
        self._dt, self._data = parts.rig.model.opt.timestep, parts.rig.data
        channels = {name: sensor.channel_names() for name, sensor in parts.sensors.items()}
        wires = {name: Wires(c.inputs, c.config.outputs, c.output_names()) for name, c in parts.controllers.items()}
        self._layout = Layout.of(channels, wires, list(parts.actuators), scenario.source)
        self._schedule = Schedule(parts.sensors, list(parts.actuators), parts.controllers,
                                  scenario.simulation.record_rate, self._dt, scenario.source)
        self._hyperperiod = self._schedule.hyperperiod
        self._stepping = Stepping(parts.rig.model, parts.rig.data)
        self._phases: dict[int, Phase] = {}
        self._bus: np.ndarray | None = None

    @classmethod
    def from_file(cls, path: str | Path, overrides: list[str] | None = None) -> Experiment:
        return cls(scenario_mod.load(path, overrides))

    # ---- the wiring and the schedule, read-only --------------------------------------------
    scenario = property(lambda self: self._scenario, doc="The scenario it was built from.")
    rig = property(lambda self: self._parts.rig, doc="The built rig (``flexlink.rig.Rig``).")
    sensors = property(lambda self: self._parts.sensors, doc="Bound sensors by name, in scenario order.")
    actuators = property(lambda self: self._parts.actuators, doc="Bound actuators by name, in scenario order.")
    controllers = property(lambda self: self._parts.controllers, doc="Controllers by name, in scenario order.")
    dt = property(lambda self: self._dt, doc="The physics timestep [s].")
    layout = property(lambda self: self._layout, doc="Where each name lives on the bus (``bus.Layout``).")
    slots = property(lambda self: self._layout.slots, doc="Bus slot of each sensor channel and controller output.")
    slot_keys = property(lambda self: self._layout.keys, doc="The Result key of each bus slot.")
    sensor_slots = property(lambda self: self._layout.sensor_slots, doc="Each sensor's bus slots.")
    channels = property(lambda self: self._layout.channels, doc="The sensor channels, in bus order.")
    actuator_index = property(lambda self: self._layout.actuator_index, doc="Each actuator's command index.")
    schedule = property(lambda self: self._schedule, doc="The clocks, the order and the hyperperiod.")
    clocks = property(lambda self: self._schedule.clocks, doc="The sample clocks, fastest first.")
    order = property(lambda self: self._schedule.order, doc="The controllers in the order they run in.")
    stepping = property(lambda self: self._stepping, doc="The physics steps (``stepping.Stepping``).")
    bus = property(lambda self: self._bus, doc="The signal bus of the run: the slots, then the commands.")

    # ---- the run state --------------------------------------------------------------------
    def start(self, seed: int | None = None, *, on_sample: SampleCallback | None = None,
              on_series: SeriesCallback | None = None, series_every: float = 1.0) -> None:
        """Back to qpos0 at rest at t = 0 without rebuilding the rig; the instruments'
        filters and noise generators re-initialised from ``seed`` (default
        ``simulation.seed``), the controllers reset, and the sample instant at t = 0 run.
        ``on_sample(t, data)`` is then called at every sample instant (viewers, recorders,
        progress bars); ``on_series(chunk)`` about every ``series_every`` simulated seconds
        with the rows logged since its last call (streaming; ``flush`` sends the rest)."""
        self._stepping.reset()
        seed = self.scenario.simulation.seed if seed is None else seed
        sensors, layout, d = self.sensors, self._layout, self._data
        for rng_seed, name in zip(np.random.SeedSequence(seed).spawn(len(sensors)), sorted(sensors)):
            sensors[name].realise(self._schedule.clock_of(sensors[name]).rate, np.random.default_rng(rng_seed))
        for ctrl in self.controllers.values():
            ctrl.reset()
        self._bus = bus = np.zeros(layout.size)  # the slots, then the commands
        floats = memoryview(bus)  # its items as floats, faster than numpy's
        self._commands = Commands(layout, self.actuators, bus, floats, d)
        self._apply = self._commands.apply
        self._runners = {id(c): runner(c, bus, floats, layout.outputs[c.name], layout.inputs[c.name])
                         for c in self.order}  # they hold the bus
        self._logs = [ClockLog(layout, bus, c.period, self._dt, [s.name for s in c.sensors],
                               [k.name for k in c.controllers], c.commands) for c in self.clocks]
        for log in self._logs:
            log.reserve(0)
        self._phases.clear()  # they hold the runners, the logs and the chains
        self._noise: dict[tuple, Iterator] = {}  # the products' noise streams
        self._on_sample, self._on_series = on_sample, on_series
        self._flush_every = max(1, int(round(series_every / self._dt)))
        self._next_flush = self._flush_every
        self._stepping.begin(self._instant)

    reset = start

    @property
    def time(self) -> float:
        """Simulated time [s] of the run state."""
        self._started()
        return self._stepping.step * self._dt

    def _started(self) -> None:
        if self._bus is None:
            raise RuntimeError("the experiment has not started: call start() first")

    def advance(self, ticks: int | None = None, until: float | None = None) -> None:
        """Step ``ticks`` physics steps, or up to the time ``until`` [s] (rounded to a step),
        running every sample instant reached on the way, the last one included. A step that
        MuJoCo finds unstable raises ``divergence.DivergenceError``."""
        self._started()
        if (ticks is None) == (until is None):
            raise ValueError("advance takes ticks or until")
        now = self._stepping.step
        target = now + ticks if ticks is not None else int(round(until / self._dt))
        if target < now:
            raise ValueError(f"cannot advance backwards to step {target} from step {now}")
        for log in self._logs:
            log.reserve(target)
        self._stepping.advance(target, self._instant, partial(divergence.check, self))

    def phase(self, step: int) -> Phase:
        """What the sample instant at physics step ``step`` does (the run's bus, chains and
        logs bound); the pattern repeats every hyperperiod, so each phase is planned once per run."""
        phase = step % self._hyperperiod
        plan = self._phases.get(phase)
        if plan is None:
            due, gap = self._schedule.due(phase)
            products, reads = [], []
            for clock in due:  # by clock, so that each product reads the same sensors in every phase
                more = readout.reads(clock.sensors, self.sensor_slots, self._bus, self._data, self._noise)
                products += more[0]
                reads += more[1]
            members = {id(c) for clk in due for c in clk.controllers}
            clocks = {id(clk) for clk in due}
            sensordata = any(s.linear_readout() is None for clk in due for s in clk.sensors)
            plan = self._phases[phase] = Phase(
                gap=gap, forward=self._stepping.forward(sensordata), products=products, reads=reads,
                controllers=[self._runners[id(c)] for c in self.order if id(c) in members],
                logs=[log.write for log, clock in zip(self._logs, self.clocks) if id(clock) in clocks])
        return plan

    def _instant(self, step: int) -> int:
        """Sample the due sensors, step the due controllers, apply the summed commands, log;
        the step of the next sample instant."""
        t = step * self._dt
        plan = self._phases.get(step % self._hyperperiod) or self.phase(step)
        # positions, site frames and sensordata of the state at t (``flexlink.stepping``); an
        # accelerometer reads the acceleration under the commands held until t
        plan.forward()
        for product in plan.products:
            product()
        for values, slot, sample in plan.reads:
            values[slot] = sample()
        for run in plan.controllers:
            run(t)
        self._apply()
        for write in plan.logs:
            write()
        if self._on_sample is not None:
            self._on_sample(t, self._data)
        if self._on_series is not None and step >= self._next_flush:
            self._next_flush += self._flush_every
            self.flush()
        return step + plan.gap

    def inject(self, commands: dict[str, float]) -> None:
        """External command contributions by actuator name (a learning agent's action), held
        and added to the controllers' ones; applied at once."""
        self._started()
        index = self._layout.actuator_index
        for name, value in commands.items():
            if name not in index:
                raise KeyError(f"no actuator {name!r} (actuators: {', '.join(self.actuators)})")
            self._commands.external[index[name]] = float(value)
        self._apply()

    def observe(self) -> dict[str, float]:
        """The latest value of every bus slot and actuator command, keyed like the Result."""
        self._started()
        return self._layout.read(self._bus)

    def flush(self) -> None:
        """Send the rows logged since the last call to the ``on_series`` subscriber."""
        if self._on_series is not None:
            self._on_series({k: v for log in self._logs for k, v in log.fresh().items()})

    def result(self) -> Result:
        """The series of the run so far and its current state."""
        self._started()
        series: dict[str, Series] = {}
        for log in self._logs:
            series.update(log.series())
        d = self._data
        return Result(series, d.time, d.qpos.copy(), d.qvel.copy())

    def run(self, duration: float | None = None, on_sample: SampleCallback | None = None,
            on_series: SeriesCallback | None = None, series_every: float = 1.0, seed: int | None = None) -> Result:
        """Run from qpos0 at rest for ``duration`` (default: the scenario's) and return the
        recorded series (``start`` explains the callbacks)."""
        duration = self.scenario.simulation.duration if duration is None else duration
        self.start(seed, on_sample=on_sample, on_series=on_series, series_every=series_every)
        self.advance(until=duration)
        self.flush()
        return self.result()
