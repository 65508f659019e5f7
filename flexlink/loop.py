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

from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from math import lcm
from pathlib import Path

import mujoco
import numpy as np

from flexlink import divergence
from flexlink import rig as rig_mod
from flexlink import scenario as scenario_mod
from flexlink.controllers.base import Plant
from flexlink.errors import ScenarioError, keyed
from flexlink.instruments import electrical
from flexlink.instruments.base import InstrumentError
from flexlink.registry import ACTUATORS, CONTROLLERS, SENSORS
from flexlink.scenario import Scenario

SampleCallback = Callable[[float, mujoco.MjData], None]
SeriesCallback = Callable[[dict], None]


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


class Experiment:
    """A rig with its instruments and controllers wired to one signal bus, ready to run."""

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
        plant = Plant(self.rig, self.sensors, self.actuators)
        for name, ctrl in self.controllers.items():
            with self._keyed("controllers", name):
                ctrl.bind(self.rig)
                ctrl.design(plant)
        self.dt = self.rig.model.opt.timestep
        self._wire()
        self._step: int | None = None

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
        return keyed(self.scenario.source, key, message)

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
        """The bus slots, the controllers' order, the clocks and the command routing."""
        slots: dict[str, int] = {}
        key: list[str] = []  # Result key of each slot
        self.sensor_slots: dict[str, slice] = {}
        for sensor in self.sensors.values():
            first = len(slots)
            for channel in sensor.channel_names():
                slots[channel] = len(slots)
                key.append(f"sensors/{channel}")
            self.sensor_slots[sensor.name] = slice(first, len(slots))
        self.channels = list(slots)
        for name, ctrl in self.controllers.items():
            for k, act in enumerate(ctrl.config.outputs):
                if act not in self.actuators:
                    raise self._error(f"controllers.{name}.outputs[{k}]", f"no actuator {act!r}")
            first = len(slots)
            for port in ctrl.output_names():
                slot = f"{name}.{port}"
                if slot in slots:
                    raise self._error(f"controllers.{name}", f"bus slot {slot!r} is already a sensor channel")
                slots[slot] = len(slots)
                key.append(f"controllers/{name}/{port}")
            ctrl.output_slots = range(first, len(slots))
        self.slots, self.slot_keys = slots, key
        for name, ctrl in self.controllers.items():
            for k, slot in enumerate(ctrl.inputs):
                if slot not in slots:
                    raise self._error(f"controllers.{name}.inputs[{k}]", f"no sensor channel or controller signal {slot!r}")
            ctrl.input_index = np.array([slots[s] for s in ctrl.inputs], dtype=int)
        self.order = self._dependency_order()

        # commands: actuator i receives the bus slots drivers[i], in scenario order; the bus
        # holds the summed commands after the slots
        self.actuator_index = {name: i for i, name in enumerate(self.actuators)}
        self._drivers = [[int(ctrl.output_slots[k]) for ctrl in self.controllers.values()
                          for k, out in enumerate(ctrl.config.outputs) if out == act] for act in self.actuators]

        clocks: dict[int, Clock] = {}
        for name, ctrl in self.controllers.items():
            period = self._period(ctrl.config.rate, f"controllers.{name}.rate")
            clocks.setdefault(period, Clock(ctrl.config.rate, period)).controllers.append(ctrl)
        # each sensor is sampled by the fastest clock that reads it, or the record clock
        record = self._period(self.scenario.simulation.record_rate, "simulation.record_rate")
        for sensor in self.sensors.values():
            own = set(sensor.channel_names())
            readers = [p for p, clk in clocks.items() if any(own & set(ctrl.inputs) for ctrl in clk.controllers)]
            period = min(readers) if readers else record
            clocks.setdefault(period, Clock(1.0 / (period * self.dt), period)).sensors.append(sensor)
        # the record clock always ticks, so recorders see sample instants without any sensors
        clocks.setdefault(record, Clock(self.scenario.simulation.record_rate, record))
        self.clocks = sorted(clocks.values(), key=lambda c: c.period)
        # each actuator's command is logged at its fastest driver's clock
        drivers = {act: min((c for c in self.clocks for ctrl in c.controllers if act in ctrl.config.outputs),
                            key=lambda c: c.period, default=None) for act in self.actuators}
        self._logged_actuators = {id(c): [self.actuator_index[a] for a, clk in drivers.items() if clk is c]
                                  for c in self.clocks}
        self._periods = [c.period for c in self.clocks]
        self._hyperperiod = lcm(*self._periods)
        self._phases: dict[int, _Phase] = {}
        m = self.rig.model
        self._acc_sensors = bool(np.any(m.sensor_needstage == mujoco.mjtStage.mjSTAGE_ACC))
        # mj_step = mj_step1 + mj_step2 for these integrators (not for RK4)
        self._split = m.opt.integrator in (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICIT,
                                           mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
        self._open = False  # mj_step1 done at the current state, its step to be finished
        self._finish = self._finisher()
        self._adds_qfrc = any(act.adds_qfrc for act in self.actuators.values())

    def _dependency_order(self) -> list:
        """Controllers in an order where each follows those whose signals it reads; within
        that, and to break a cycle, the scenario order."""
        names = list(self.controllers)
        owner = {f"{name}.{port}": name for name, c in self.controllers.items() for port in c.output_names()}
        after = {n: {owner[s] for s in self.controllers[n].inputs if s in owner and owner[s] != n} for n in names}
        order, done = [], set()
        while len(order) < len(names):
            ready = [n for n in names if n not in done and after[n] <= done]
            nxt = ready[0] if ready else next(n for n in names if n not in done)  # a cycle: scenario order
            order.append(nxt)
            done.add(nxt)
        return [self.controllers[n] for n in order]

    def _period(self, rate: float, key: str) -> int:
        period = round(1.0 / (rate * self.dt))
        if period < 1 or abs(period * self.dt * rate - 1.0) > 1e-9:
            raise self._error(key, f"1/rate = {1 / rate:g} s must be a whole multiple of the timestep dt = {self.dt:g} s")
        return period

    def _due(self, step: int) -> _Phase:
        """What the sample instant at physics step ``step`` does; the pattern repeats every
        ``_hyperperiod`` steps, so each phase is planned once per run."""
        phase = step % self._hyperperiod
        plan = self._phases.get(phase)
        if plan is None:
            clocks = [c for c in self.clocks if phase % c.period == 0]
            sensors = [s for c in clocks for s in c.sensors]
            # by clock, so that each product reads the same sensors in every phase
            products, reads = [], []
            for clock in clocks:
                more = _reads(clock.sensors, self.sensor_slots, self.bus, self.rig.data, self._noise)
                products += more[0]
                reads += more[1]
            members = {id(c) for clk in clocks for c in clk.controllers}
            # a sensor read from sensordata may need the acceleration stage (accelerometers)
            accelerations = self._acc_sensors and any(s.linear_readout() is None for s in sensors)
            plan = self._phases[phase] = _Phase(
                gap=min(p - phase % p for p in self._periods),
                forward=self._forward(accelerations),
                products=products, reads=reads,
                controllers=[self._runners[id(c)] for c in self.order if id(c) in members],
                logs=[log.write for log in self._logs if phase % log.clock.period == 0])
        return plan

    def _finisher(self) -> Callable[[], None]:
        """The rest of a step begun by a sample instant's ``mj_step1``: ``mj_step2``, less its
        acceleration-stage sensors where the model has some (their sample at t is taken, and
        the step does not need them; the state that follows is the same bit for bit)."""
        m, d = self.rig.model, self.rig.data
        if not self._acc_sensors:
            return partial(mujoco.mj_step2, m, d)
        stage, check, velocities = mujoco.mj_forwardSkip, mujoco.mj_checkAcc, int(mujoco.mjtStage.mjSTAGE_VEL)
        integrate = mujoco.mj_Euler if m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER else mujoco.mj_implicit

        def finish() -> None:
            stage(m, d, velocities, 1)  # an int: pybind's enum conversion costs more than the call
            check(m, d)
            integrate(m, d)

        return finish

    def _forward(self, accelerations: bool) -> Callable[[], None]:
        """The forward pass of a sample instant, which begins its step (finished in
        ``advance``, ``_finisher``): ``mj_step1``, or where a sensor reads the acceleration
        under the commands held until t, ``mj_forward``, which is mj_step1's stages and that
        one in one call (without mj_step1's checks of qpos and qvel: a value gone bad shows in
        qacc, which the finisher checks); ``mj_forward`` for the other integrators."""
        m, d = self.rig.model, self.rig.data
        return partial(mujoco.mj_forward if accelerations or not self._split else mujoco.mj_step1, m, d)

    def _runner(self, ctrl) -> Callable[[float], None]:
        """``ctrl`` stepped at the sample instant t on the bus (its ``law``): its outputs
        written back, one sample late with a computation delay, zeros outside its active
        window."""
        window, slots = ctrl.config.active, ctrl.output_slots
        # one output is a float, written as one (faster than numpy's item assignment)
        bus, outputs = (self._floats, slots.start) if len(slots) == 1 else (self.bus, slice(slots.start, slots.stop))
        law = ctrl.law(self.bus, ctrl.input_index)
        compute = _delayed(law, ctrl.config.delay) if ctrl.config.delay else law

        if window is None and not ctrl.config.delay:
            return lambda t: bus.__setitem__(outputs, law(t))

        def run(t: float) -> None:
            if window is not None and not window[0] <= t < window[1]:
                bus[outputs] = 0.0
                return
            y = compute(t)
            if y is not None:
                bus[outputs] = y

        return run

    # ---- the run state --------------------------------------------------------------------
    def start(self, seed: int | None = None, *, on_sample: SampleCallback | None = None,
              on_series: SeriesCallback | None = None, series_every: float = 1.0) -> None:
        """Back to qpos0 at rest at t = 0 without rebuilding the rig; the instruments'
        filters and noise generators re-initialised from ``seed`` (default
        ``simulation.seed``), the controllers reset, and the sample instant at t = 0 run.
        ``on_sample(t, data)`` is then called at every sample instant (viewers, recorders,
        progress bars); ``on_series(chunk)`` about every ``series_every`` simulated seconds
        with the rows logged since its last call (streaming; ``flush`` sends the rest)."""
        m, d = self.rig.model, self.rig.data
        mujoco.mj_resetData(m, d)
        seed = self.scenario.simulation.seed if seed is None else seed
        for rng_seed, name in zip(np.random.SeedSequence(seed).spawn(len(self.sensors)), sorted(self.sensors)):
            sensor = self.sensors[name]
            clock = next(c for c in self.clocks if sensor in c.sensors)
            sensor.realise(clock.rate, np.random.default_rng(rng_seed))
        for ctrl in self.controllers.values():
            ctrl.reset()
        self.bus = np.zeros(len(self.slots) + len(self.actuators))  # the slots, then the commands
        self._floats = memoryview(self.bus)  # its items as floats, faster than numpy's
        self._external = [0.0] * len(self.actuators)
        self._qfrc = np.zeros(m.nv)
        self._writers = [(len(self.slots) + i, self._drivers[i], act.writer(d, self._qfrc))
                         for i, act in enumerate(self.actuators.values())]
        self._runners = {id(c): self._runner(c) for c in self.order}  # they hold the bus
        self._logs = [_ClockLog(c, self) for c in self.clocks]
        for log in self._logs:
            log.reserve(0)
        self._phases.clear()  # they hold the runners, the logs and the chains
        self._noise: dict[tuple, Iterator] = {}  # the products' noise streams
        self._on_sample, self._on_series = on_sample, on_series
        self._flush_every = max(1, int(round(series_every / self.dt)))
        self._next_flush = self._flush_every
        self._step = 0
        self._instant()

    reset = start

    @property
    def time(self) -> float:
        """Simulated time [s] of the run state."""
        self._started()
        return self._step * self.dt

    def _started(self) -> None:
        if self._step is None:
            raise RuntimeError("the experiment has not started: call start() first")

    def advance(self, ticks: int | None = None, until: float | None = None) -> None:
        """Step ``ticks`` physics steps, or up to the time ``until`` [s] (rounded to a step),
        running every sample instant reached on the way, the last one included. A step that
        MuJoCo finds unstable raises ``divergence.DivergenceError``."""
        self._started()
        if (ticks is None) == (until is None):
            raise ValueError("advance takes ticks or until")
        target = self._step + ticks if ticks is not None else int(round(until / self.dt))
        if target < self._step:
            raise ValueError(f"cannot advance backwards to step {target} from step {self._step}")
        for log in self._logs:
            log.reserve(target)
        m, d, step, finish = self.rig.model, self.rig.data, mujoco.mj_step, self._finish
        with divergence.Watch() as watch:
            messages = watch.messages
            k = self._step
            while k < target:
                n = (self._next if self._next < target else target) - k
                if self._open:  # the sample instant's step1 stands: finish its step
                    finish()
                    self._open = False
                    if n > 1:
                        step(m, d, nstep=n - 1)
                else:
                    step(m, d, nstep=n)
                if messages:
                    divergence.check(self, messages, (k + n) * self.dt)
                k = self._step = k + n
                if k == self._next:
                    self._instant()
            if messages:  # from the last sample instant's mj_step1
                divergence.check(self, messages, self._step * self.dt)

    def _instant(self) -> None:
        """Sample the due sensors, step the due controllers, apply the summed commands, log."""
        step, bus = self._step, self.bus
        t = step * self.dt
        plan = self._phases.get(step % self._hyperperiod) or self._due(step)
        self._next = step + plan.gap
        # positions, site frames and sensordata of the state at t (mj_step leaves those of
        # the last substep's start). mj_step1 computes them once for the sample and for the
        # step that follows (finished in ``advance``, with the new commands); an accelerometer
        # reads the acceleration under the commands held until t, as mj_forward gives it
        plan.forward()
        self._open = self._split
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
            self._on_sample(t, self.rig.data)
        if self._on_series is not None and step >= self._next_flush:
            self._next_flush += self._flush_every
            self.flush()

    def _apply(self) -> None:
        """Each actuator's command: its drivers' contributions and then the external one,
        added, into the bus after the slots, and applied."""
        bus = self._floats
        if self._adds_qfrc:
            self._qfrc[:] = 0.0
        for (slot, drivers, write), extra in zip(self._writers, self._external):
            command = 0.0
            for s in drivers:
                command += bus[s]
            command += extra
            bus[slot] = command
            write(command)
        if self._adds_qfrc:
            self.rig.data.qfrc_applied[:] = self._qfrc

    def inject(self, commands: dict[str, float]) -> None:
        """External command contributions by actuator name (a learning agent's action), held
        and added to the controllers' ones; applied at once."""
        self._started()
        for name, value in commands.items():
            if name not in self.actuator_index:
                raise KeyError(f"no actuator {name!r} (actuators: {', '.join(self.actuators)})")
            self._external[self.actuator_index[name]] = float(value)
        self._apply()

    def observe(self) -> dict[str, float]:
        """The latest value of every bus slot and actuator command, keyed like the Result."""
        self._started()
        values = self.bus.tolist()
        out = dict(zip(self.slot_keys, values))
        out.update({f"actuators/{name}": values[len(self.slots) + i] for name, i in self.actuator_index.items()})
        return out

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
        d = self.rig.data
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


@dataclass
class _Phase:
    """What a sample instant at one phase of the hyperperiod does, bound to the run's bus."""

    gap: int  # physics steps to the next sample instant
    forward: Callable[[], None]  # the forward pass at the instant
    products: list  # product() of the linear link sensors, writing their bus slots
    reads: list  # (bus or its floats, index, sample()) of the chains after a product and the other sensors
    controllers: list  # run(t) of the due controllers, in dependency order
    logs: list  # write() of the clocks' logs


def _reads(sensors: list, sensor_slots: dict, bus: np.ndarray, data: mujoco.MjData,
           streams: dict) -> tuple[list, list]:
    """The sensors of one clock as (products, reads): the linear link sensors
    (``linear_readout``) of each link as one matrix product into their bus slots, through
    their chains too where those are affine (``RealisedChain.affine``), and then (bus or its
    floats, slot, sample()) for the other chains after a product that are not neutral and for
    every other sensor. A one-channel sensor's slot is a number, so its value and its chain are
    floats. ``streams`` holds the run's noise streams of the products, by their sensors."""
    groups: dict[tuple, list] = {}
    reads = []
    floats = memoryview(bus)  # a one-channel slot is read and written as a float, faster than numpy's

    def at(slot: int | slice):
        return floats if isinstance(slot, int) else bus

    for sensor in sensors:
        linear = sensor.linear_readout()
        slot = _index(sensor_slots[sensor.name])
        if linear is None:
            reads.append((at(slot), slot, _then(sensor.reader(data), sensor.chain.path(len(sensor.channels)))))
        else:
            groups.setdefault(tuple(linear[2]), []).append((slot, sensor, linear))
    products = []
    for adr, members in groups.items():
        spans = [sensor_slots[sensor.name] for _, sensor, _ in members]
        slots = np.concatenate([np.arange(span.start, span.stop) for span in spans])
        W = np.vstack([gain[:, None] * W for _, _, (gain, W, _) in members])
        affine = [sensor.chain.affine() for _, sensor, _ in members]
        through = [(sensor.chain if a is not None else None, len(sensor.channels))
                   for a, (_, sensor, _) in zip(affine, members)]  # the chains the product takes
        gain = np.concatenate([np.full(n, a[0] if a else 1.0) for a, (_, n) in zip(affine, through)])
        offset = np.concatenate([np.full(n, a[1] if a else 0.0) for a, (_, n) in zip(affine, through)])
        noise = None
        if any(chain is not None and chain.config.noise_std > 0 for chain, _ in through):
            # one stream for these sensors, in every phase of their clock
            key = tuple(sensor.name for _, sensor, _ in members)
            noise = streams.setdefault(key, electrical.noise_rows(through))
        products += _product(W, data.qpos, _contiguous(np.array(adr)), bus, _contiguous(slots), gain, offset, noise)
        reads += [(at(slot), slot, _then(partial(at(slot).__getitem__, slot), sensor.chain.path(len(sensor.channels))))
                  for a, (slot, sensor, _) in zip(affine, members) if a is None and not sensor.chain.neutral]
    return products, reads


def _product(W: np.ndarray, qpos: np.ndarray, adr: np.ndarray | slice, bus: np.ndarray, index: np.ndarray | slice,
             gain: np.ndarray, offset: np.ndarray, noise: Iterator[list] | None) -> list[Callable[[], None]]:
    """bus[index] = gain (W qpos[adr]) + offset + noise, element by element as the chains
    compute it, as steps in place on views made once (where the indices are in a row)."""
    y = bus[index] if isinstance(index, slice) else np.empty(len(W))
    add = np.add
    if isinstance(adr, slice):
        dot, q = W.dot, qpos[adr]
        if noise is not None and isinstance(index, slice) and np.all(gain == 1.0) and np.all(offset == 0.0):
            # the common case in one step; the noise added as floats, which costs less than a
            # numpy call for the few channels of a link
            draw, floats, span = noise.__next__, memoryview(bus), range(index.start, index.stop)

            def product() -> None:
                dot(q, y)
                for i, n in zip(span, draw()):
                    floats[i] += n

            return [product]
        steps = [partial(dot, q, y)]
    else:
        steps = [lambda: W.dot(qpos[adr], y)]
    if np.any(gain != 1.0):
        steps.append(partial(np.multiply, y, gain, y))
    if np.any(offset != 0.0):
        steps.append(partial(add, y, offset, y))
    if noise is not None:
        draw = noise.__next__
        steps.append(lambda: add(y, draw(), y))
    if not isinstance(index, slice):
        steps.append(lambda: bus.__setitem__(index, y))
    return steps


def _index(slots: slice) -> int | slice:
    """A sensor's bus slots: a number for one channel."""
    return slots.start if slots.stop - slots.start == 1 else slots


def _contiguous(index: np.ndarray) -> np.ndarray | slice:
    """Indices in a row as a slice (a view, not a copy)."""
    if len(index) and np.all(np.diff(index) == 1):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


def _then(measure: Callable[[], object], chain: Callable | None) -> Callable[[], object]:
    """A sample: the measurement through the chain (None: a neutral one)."""
    return measure if chain is None else lambda: chain(measure())


def _delayed(law: Callable, samples: int) -> Callable:
    """``law`` with a computation delay of ``samples`` samples: each call returns the outputs
    of the call that many before (None before the first is due)."""
    held = deque([None] * samples)

    def late(t):
        held.append(law(t))
        return held.popleft()

    return late


class _ClockLog:
    """Rows of one clock's sensor channels, its controllers' outputs and the commands of the
    actuators it drives fastest; grown as the run goes. Row k is the clock's sample instant k,
    at physics step k * period."""

    def __init__(self, clock: Clock, exp: Experiment):
        self.clock, self.exp = clock, exp
        slots = exp.sensor_slots
        self.sensor_cols = [i for s in clock.sensors for i in range(slots[s.name].start, slots[s.name].stop)]
        self.cols = np.array(self.sensor_cols + [i for c in clock.controllers for i in c.output_slots], dtype=int)
        self.acts = np.array(exp._logged_actuators[id(clock)], dtype=int)
        # whole rows of the bus, commands included (one contiguous copy per instant); the
        # columns are picked when the series are read
        self.bus = exp.bus
        self.y = np.empty((0, len(exp.bus)))
        self.k = 0
        self.sent = 0

    def reserve(self, step: int) -> None:
        """Room for the rows up to physics step ``step`` (at least doubling when it grows)."""
        n = step // self.clock.period + 1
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
        t = np.arange(start, self.k) * self.clock.period * self.exp.dt  # as the loop's step * dt
        keys, names, first = self.exp.slot_keys, list(self.exp.actuators), len(self.exp.slots)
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
