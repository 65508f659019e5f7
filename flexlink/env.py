"""Front end: a scenario as a ``dm_env.Environment`` for learning and black-box tuning.

``make(scenario, actions=[actuators], observations=[channels], reward={...}, rate=Hz,
duration=s)`` drives the same ``Experiment`` as ``flexlink run`` through ``start`` / ``advance``
/ ``observe`` / ``inject``: an action is held on its actuators (added to whatever the
scenario's own controllers command) from the sample instant it is given at until the next,
1 / ``rate`` later (beyond its range the actuator saturates, as in a run); the observation
is the bus at that instant. Specs come from the
instruments: an actuator's command range (motor torque or current limit, amplifier voltage
limits over its gain, force limits), a channel's ADC range; unbounded where the instrument has
no limit.

The reward of a step is ``-sum(weight * cost)`` of its named terms, evaluated at the sample
instant that ends the step (``Term``):

* ``tip_vibration``: y^2 of a link-sensor channel (default: the channel of the rig's only
  accelerometer or tip-position sensor);
* ``tracking_error``: (r(t) - y)^2 of a channel y against a reference signal r (a signal table
  of ``flexlink.signals``, e.g. ``{"kind": "step", "amplitude": 0.785}``);
* ``effort``: the sum of the squared actions.

An episode lasts ``duration`` simulated seconds (the scenario's by default); its last step is a
truncation (discount 1). Episode k runs with noise seed ``seed + k`` (``seed``: the scenario's
``simulation.seed``), so a sequence of episodes is the same for the same seed and actions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import dm_env
import numpy as np
from dm_env import specs

from flexlink.errors import ScenarioError
from flexlink.loop import Experiment
from flexlink.schedule import period

TERMS = ("tip_vibration", "tracking_error", "effort")


@dataclass(frozen=True)
class Term:
    """A reward term: ``weight`` times its cost; ``channel`` (tip_vibration, tracking_error)
    and ``reference`` (tracking_error) as the module docstring says."""

    weight: float
    channel: str | None = None
    reference: Mapping[str, Any] | None = None


class FlexlinkEnv(dm_env.Environment):
    """A scenario's rig with some actuators and channels exposed (see the module docstring)."""

    def __init__(self, experiment: Experiment, actions: Sequence[str], observations: Sequence[str],
                 reward: Mapping[str, float | Term], rate: float, duration: float | None = None,
                 seed: int | None = None):
        self.experiment = exp = experiment
        source = exp.scenario.source
        for k, name in enumerate(actions):
            if name not in exp.actuators:
                raise ScenarioError(f"{source}: actions[{k}]: no actuator {name!r} (actuators: {', '.join(exp.actuators)})")
        self.actions = list(actions)
        self.observations = [self._bus_key(name, f"observations[{k}]") for k, name in enumerate(observations)]
        self._observation_names = list(observations)
        if not rate > 0:
            raise ScenarioError(f"{source}: rate: must be > 0, got {rate}")
        self.ticks = period(rate, exp.dt, source, "rate")
        self.rate = rate
        self.duration = exp.scenario.simulation.duration if duration is None else duration
        self.steps = round(self.duration * rate)
        self.seed = exp.scenario.simulation.seed if seed is None else seed
        self._terms = self._reward_terms(reward)
        self.costs: dict[str, float] = {}  # the last step's unweighted cost of each term
        self._episode = -1
        self._step = None  # None: a fresh or finished episode

    # ---- construction ---------------------------------------------------------------------
    def _bus_key(self, name: str, key: str) -> str:
        """The bus key of a sensor channel (bare name) or of another slot (``controllers/...``)."""
        exp = self.experiment
        full = name if "/" in name else f"sensors/{name}"
        if full not in exp.slot_keys:
            channels = [k.removeprefix("sensors/") for k in exp.slot_keys if k.startswith("sensors/")]
            raise ScenarioError(f"{exp.scenario.source}: {key}: no channel {name!r} (channels: {', '.join(channels)})")
        return full

    def _sensor_of(self, channel: str):
        return next(s for s in self.experiment.sensors.values() if channel in s.channel_names())

    def _reward_terms(self, reward: Mapping[str, float | Term]) -> list[tuple[str, Term, Any]]:
        from flexlink.metrics import vibration_channels
        from flexlink.signals import parse_signal

        exp, source = self.experiment, self.experiment.scenario.source
        terms = []
        for name, term in reward.items():
            term = term if isinstance(term, Term) else Term(float(term))
            key = f"reward.{name}"
            if name not in TERMS:
                raise ScenarioError(f"{source}: {key}: not a reward term (terms: {', '.join(TERMS)})")
            extra = None
            if name == "tip_vibration":
                channel = term.channel or self._tip_channel(vibration_channels(exp), key)
                extra = self._bus_key(channel, f"{key}.channel")
            elif name == "tracking_error":
                if term.channel is None or term.reference is None:
                    raise ScenarioError(f"{source}: {key}: give the channel and the reference signal")
                try:
                    signal = parse_signal(dict(term.reference)).bind(exp.rig, self.rate)
                except ValueError as exc:
                    raise ScenarioError(f"{source}: {key}.reference: {exc}") from None
                extra = (self._bus_key(term.channel, f"{key}.channel"), signal)
            terms.append((name, term, extra))
        return terms

    def _tip_channel(self, channels: list[str], key: str) -> str:
        from flexlink.instruments.sensors import Accelerometer, TipPosition

        tips = [ch for ch in channels if isinstance(self._sensor_of(ch), Accelerometer | TipPosition)]
        if len(tips) != 1:
            raise ScenarioError(f"{self.experiment.scenario.source}: {key}.channel: give the channel "
                                f"(tip sensors: {', '.join(tips) or 'none'})")
        return tips[0]

    # ---- specs ------------------------------------------------------------------------------
    def action_spec(self):
        return {name: _scalar_spec(self.experiment.actuators[name].command_range(), name) for name in self.actions}

    def observation_spec(self):
        out = {}
        for name, key in zip(self._observation_names, self.observations):
            bounds = self._sensor_of(name).output_range() if key.startswith("sensors/") else (-np.inf, np.inf)
            out[name] = _scalar_spec(bounds, name)
        return out

    # ---- stepping -----------------------------------------------------------------------------
    def reset(self) -> dm_env.TimeStep:
        self._episode += 1
        self.experiment.start(seed=self.seed + self._episode)
        self._step = 0
        return dm_env.restart(self._observation(self.experiment.observe()))

    def step(self, action) -> dm_env.TimeStep:
        if self._step is None:
            return self.reset()
        self.experiment.inject({name: float(action[name]) for name in self.actions})
        self.experiment.advance(ticks=self.ticks)
        self._step += 1
        bus = self.experiment.observe()
        observation, reward = self._observation(bus), self._reward(bus, action)
        if self._step >= self.steps:
            self._step = None
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def _observation(self, bus: Mapping[str, float]) -> dict:
        return {name: np.float64(bus[key]) for name, key in zip(self._observation_names, self.observations)}

    def _reward(self, bus: Mapping[str, float], action) -> np.float64:
        """-sum(weight * cost); the unweighted costs stay in ``self.costs``."""
        total = 0.0
        for name, term, extra in self._terms:
            if name == "tip_vibration":
                cost = bus[extra] ** 2
            elif name == "tracking_error":
                channel, signal = extra
                cost = (float(signal(self.experiment.time)) - bus[channel]) ** 2
            else:
                cost = sum(float(action[a]) ** 2 for a in self.actions)
            self.costs[name] = cost
            total -= term.weight * cost
        return np.float64(total)


def _scalar_spec(bounds: tuple[float, float], name: str):
    low, high = bounds
    if np.isfinite(low) and np.isfinite(high):
        return specs.BoundedArray((), np.float64, low, high, name=name)
    return specs.Array((), np.float64, name=name)


def make(scenario: str | Path | Experiment, actions: Sequence[str], observations: Sequence[str],
         reward: Mapping[str, float | Term], rate: float, duration: float | None = None, *,
         overrides: Sequence[str] = (), seed: int | None = None) -> FlexlinkEnv:
    """A dm_env environment of ``scenario`` (a file with ``--set`` style ``overrides``, or a
    built ``Experiment``): see the module docstring."""
    if isinstance(scenario, Experiment):
        if overrides:
            raise ValueError("overrides apply to a scenario file, not to a built Experiment")
        exp = scenario
    else:
        exp = Experiment.from_file(scenario, list(overrides))
    return FlexlinkEnv(exp, actions, observations, reward, rate, duration, seed)
