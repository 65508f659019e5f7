"""Front end: a scenario as a ``dm_env.Environment`` (and, through ``flexlink.gym``, a
``gymnasium.Env``) for learning and black-box tuning.

``make(scenario)`` is the scenario as it stands; each argument narrows or changes it:

* ``actions`` (default: every actuator): an action is held on its actuators, added to
  whatever the scenario's own controllers command, from the sample instant it is given at
  until the next, 1 / ``rate`` later (beyond its range the actuator saturates, as in a run);
  a NaN or infinite action is refused;
* ``observations`` (default: every sensor channel): the bus at the step's end, by channel (or
  other bus key, ``controllers/<name>/<signal>``);
* ``reward`` (default: ``tip_vibration`` where the rig has one tip sensor channel, else
  ``effort``, weight 1);
* ``rate`` (default: the fastest controller clock, 1 kHz where there is none);
* ``duration`` (default: the scenario's).

It drives the same ``Experiment`` as ``flexlink run`` through ``start`` / ``advance`` /
``inject``. Specs come from the instruments: an actuator's command range (motor torque or
current limit, amplifier voltage limits over its gain, force limits), a channel's ADC range;
unbounded where the instrument has no limit.

The reward of a step is ``-sum(weight * cost)`` of its named terms, evaluated at the sample
instant that ends the step (``Term``):

* ``tip_vibration``: y^2 of a link-sensor channel (default: the channel of the rig's only
  accelerometer or tip-position sensor);
* ``tracking_error``: (r(t) - y)^2 of a channel y against a reference signal r (a signal table
  of ``flexlink.signals``, e.g. ``{"kind": "step", "amplitude": 0.785}``);
* ``effort``: the sum of the squared actions.

An episode lasts ``duration`` simulated seconds; its last step is a truncation (discount 1).
Episode k runs with noise seed ``seed + k`` (``seed``: the scenario's ``simulation.seed``, or
the one given to ``reset``), so a sequence of episodes is the same for the same seed and
actions.
"""

from __future__ import annotations

import math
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
RATE = 1000.0  # [Hz] the rate of a scenario without controllers


@dataclass(frozen=True)
class Term:
    """A reward term: ``weight`` times its cost; ``channel`` (tip_vibration, tracking_error)
    and ``reference`` (tracking_error) as the module docstring says."""

    weight: float
    channel: str | None = None
    reference: Mapping[str, Any] | None = None


class FlexlinkEnv(dm_env.Environment):
    """A scenario's rig with some actuators and channels exposed (see the module docstring;
    ``None`` takes the default)."""

    def __init__(self, experiment: Experiment, actions: Sequence[str] | None = None,
                 observations: Sequence[str] | None = None, reward: Mapping[str, float | Term] | None = None,
                 rate: float | None = None, duration: float | None = None, seed: int | None = None):
        self.experiment = exp = experiment
        source = exp.scenario.source
        self.defaults = [name for name, given in (("actions", actions), ("observations", observations),
                                                  ("reward", reward), ("rate", rate)) if given is None]
        actions = list(exp.actuators) if actions is None else actions
        for k, name in enumerate(actions):
            if name not in exp.actuators:
                raise ScenarioError(f"{source}: actions[{k}]: no actuator {name!r} (actuators: {', '.join(exp.actuators)})")
        self.actions = list(actions)
        observations = exp.channels if observations is None else observations
        self.observations = [self._bus_key(name, f"observations[{k}]") for k, name in enumerate(observations)]
        self._observation_names = list(observations)
        self._observed = np.array([exp.slot_keys.index(k) for k in self.observations], dtype=int)
        self.rate = self._fastest_clock() if rate is None else rate
        if not self.rate > 0:
            raise ScenarioError(f"{source}: rate: must be > 0, got {self.rate}")
        self.ticks = period(self.rate, exp.dt, source, "rate")
        self.duration = exp.scenario.simulation.duration if duration is None else duration
        self.steps = round(self.duration * self.rate)
        if not self.steps >= 1:
            raise ScenarioError(f"{source}: duration: {self.duration:g} s is not one step of 1/rate = {1 / self.rate:g} s or more")
        self.seed = exp.scenario.simulation.seed if seed is None else seed
        self._terms = self._reward_terms(self._default_reward() if reward is None else reward)
        self.costs: dict[str, float] = {}  # the last step's unweighted cost of each term
        self._episode = -1
        self._step = None  # None: a fresh or finished episode

    # ---- construction ---------------------------------------------------------------------
    def _bus_key(self, name: str, key: str) -> str:
        """The bus key of a sensor channel (bare name) or of another slot (``controllers/...``)."""
        exp = self.experiment
        full = name if "/" in name else f"sensors/{name}"
        if full not in exp.slot_keys:
            raise ScenarioError(f"{exp.scenario.source}: {key}: no channel {name!r} (channels: {', '.join(exp.channels)})")
        return full

    def _sensor_of(self, channel: str):
        return next(s for s in self.experiment.sensors.values() if channel in s.channel_names())

    def _fastest_clock(self) -> float:
        return max((c.config.rate for c in self.experiment.controllers.values()), default=RATE)

    def _tip_channels(self) -> list[str]:
        """The link-sensor channels of the rig's accelerometers and tip-position sensors."""
        from flexlink.instruments.sensors import Accelerometer, TipPosition
        from flexlink.metrics import vibration_channels

        return [ch for ch in vibration_channels(self.experiment)
                if isinstance(self._sensor_of(ch), Accelerometer | TipPosition)]

    def _default_reward(self) -> dict[str, float]:
        return {"tip_vibration": 1.0} if len(self._tip_channels()) == 1 else {"effort": 1.0}

    def _reward_terms(self, reward: Mapping[str, float | Term]) -> list[tuple[str, Term, Any]]:
        """(name, term, its cost as a function of the bus and the action) of each term."""
        from flexlink.signals import parse_signal

        exp, source = self.experiment, self.experiment.scenario.source
        terms = []
        for name, term in reward.items():
            term = term if isinstance(term, Term) else Term(float(term))
            key = f"reward.{name}"
            if name not in TERMS:
                raise ScenarioError(f"{source}: {key}: not a reward term (terms: {', '.join(TERMS)})")
            if name == "tip_vibration":
                term = Term(term.weight, term.channel or self._tip_channel(key))
                slot = exp.slot_keys.index(self._bus_key(term.channel, f"{key}.channel"))
                cost = lambda bus, action, slot=slot: float(bus[slot]) ** 2  # noqa: E731
            elif name == "tracking_error":
                if term.channel is None or term.reference is None:
                    raise ScenarioError(f"{source}: {key}: give the channel and the reference signal")
                try:
                    signal = parse_signal(dict(term.reference)).bind(exp.rig, self.rate)
                except ValueError as exc:
                    raise ScenarioError(f"{source}: {key}.reference: {exc}") from None
                slot = exp.slot_keys.index(self._bus_key(term.channel, f"{key}.channel"))
                cost = lambda bus, action, slot=slot, r=signal: (float(r(exp.time)) - float(bus[slot])) ** 2  # noqa: E731
            else:
                cost = lambda bus, action: sum(a * a for a in action)  # noqa: E731
            terms.append((name, term, cost))
        return terms

    def _tip_channel(self, key: str) -> str:
        tips = self._tip_channels()
        if len(tips) != 1:
            raise ScenarioError(f"{self.experiment.scenario.source}: {key}.channel: give the channel "
                                f"(tip sensors: {', '.join(tips) or 'none'})")
        return tips[0]

    # ---- specs ------------------------------------------------------------------------------
    def action_bounds(self) -> list[tuple[float, float]]:
        """(min, max) of each action: its actuator's command range."""
        return [tuple(map(float, self.experiment.actuators[name].command_range())) for name in self.actions]

    def observation_bounds(self) -> list[tuple[float, float]]:
        """(min, max) of each observation: its channel's ADC range, else unbounded."""
        return [self._sensor_of(name).output_range() if key.startswith("sensors/") else (-np.inf, np.inf)
                for name, key in zip(self._observation_names, self.observations)]

    def action_spec(self):
        return {name: _scalar_spec(b, name) for name, b in zip(self.actions, self.action_bounds())}

    def observation_spec(self):
        return {name: _scalar_spec(b, name) for name, b in zip(self._observation_names, self.observation_bounds())}

    def describe(self) -> dict:
        """What the environment is: its actions and observations with their instruments' kinds
        and bounds (``None``: unbounded), rate, episode and reward terms, and which of these
        are defaults."""
        exp = self.experiment

        def rows(names, bounds, kinds):
            return [{"name": n, "kind": k, "min": lo if math.isfinite(lo) else None,
                     "max": hi if math.isfinite(hi) else None} for n, (lo, hi), k in zip(names, bounds, kinds)]

        kinds = [exp.actuators[a].config.kind for a in self.actions]
        sources = [self._sensor_of(n).config.kind if k.startswith("sensors/") else "controller signal"
                   for n, k in zip(self._observation_names, self.observations)]
        return {"scenario": exp.scenario.source, "rate": self.rate, "ticks": self.ticks, "dt": exp.dt,
                "duration": self.duration, "steps": self.steps, "seed": self.seed,
                "actions": rows(self.actions, self.action_bounds(), kinds),
                "observations": rows(self._observation_names, self.observation_bounds(), sources),
                "reward": [{"term": name, "weight": term.weight, "channel": term.channel}
                           for name, term, _ in self._terms],
                "defaults": self.defaults}

    # ---- stepping -----------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> dm_env.TimeStep:
        """Start the next episode; ``seed`` starts the sequence of episode seeds anew from it."""
        if seed is not None:
            self.seed, self._episode = seed, -1
        self._episode += 1
        self.experiment.start(seed=self.seed + self._episode)
        self._step = 0
        return dm_env.restart(self._as_dict(self.observe()))

    def step(self, action) -> dm_env.TimeStep:
        if self._step is None:
            return self.reset()
        reward = self.act([action[name] for name in self.actions])
        observation = self._as_dict(self.observe())
        if self._step is None:
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def act(self, values: Sequence[float]) -> float:
        """One step of the started episode with ``values`` on ``actions`` (in that order): its
        reward. After the last step of the episode ``done`` is true."""
        if self._step is None:
            raise RuntimeError("the episode is over: call reset()")
        if len(values) != len(self.actions):
            raise ValueError(f"action: {len(values)} values, expected {len(self.actions)} ({', '.join(self.actions)})")
        commands = {}
        for name, value in zip(self.actions, values):
            commands[name] = value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"{self.experiment.scenario.source}: action {name}: {value} is not a finite number")
        exp = self.experiment
        exp.inject(commands)
        exp.advance(ticks=self.ticks)
        self._step += 1
        if self._step >= self.steps:
            self._step = None
        return self._reward(commands.values())

    @property
    def done(self) -> bool:
        """No episode under way (fresh, or its last step taken)."""
        return self._step is None

    def observe(self) -> np.ndarray:
        """The observations now, in ``observations`` order."""
        return self.experiment.bus[self._observed]

    def _as_dict(self, values: np.ndarray) -> dict:
        return dict(zip(self._observation_names, values))  # numpy float64 scalars

    def _reward(self, action) -> float:
        """-sum(weight * cost); the unweighted costs stay in ``self.costs``."""
        bus, total, costs = self.experiment.bus, 0.0, self.costs
        for name, term, cost in self._terms:
            costs[name] = c = cost(bus, action)
            total -= term.weight * c
        return total


def _scalar_spec(bounds: tuple[float, float], name: str):
    low, high = bounds
    if np.isfinite(low) and np.isfinite(high):
        return specs.BoundedArray((), np.float64, low, high, name=name)
    return specs.Array((), np.float64, name=name)


def make(scenario: str | Path | Experiment, actions: Sequence[str] | None = None,
         observations: Sequence[str] | None = None, reward: Mapping[str, float | Term] | None = None,
         rate: float | None = None, duration: float | None = None, *, overrides: Sequence[str] = (),
         seed: int | None = None) -> FlexlinkEnv:
    """A dm_env environment of ``scenario`` (a file with ``--set`` style ``overrides``, or a
    built ``Experiment``): see the module docstring."""
    if isinstance(scenario, Experiment):
        if overrides:
            raise ValueError("overrides apply to a scenario file, not to a built Experiment")
        exp = scenario
    else:
        exp = Experiment.from_file(scenario, list(overrides))
    return FlexlinkEnv(exp, actions, observations, reward, rate, duration, seed)


def make_gymnasium(scenario: str | Path | Experiment, actions: Sequence[str] | None = None,
                   observations: Sequence[str] | None = None, reward: Mapping[str, float | Term] | None = None,
                   rate: float | None = None, duration: float | None = None, *, overrides: Sequence[str] = (),
                   seed: int | None = None, render_mode: str | None = None, width: int = 640, height: int = 480):
    """The environment of ``make`` as a ``gymnasium.Env`` (``flexlink.gym.GymnasiumEnv``):
    Box spaces in the order of ``actions`` and ``observations``; ``render_mode="rgb_array"``
    renders ``width`` x ``height`` frames offscreen."""
    from flexlink.gym import GymnasiumEnv

    return GymnasiumEnv(make(scenario, actions, observations, reward, rate, duration, overrides=overrides, seed=seed),
                        render_mode=render_mode, width=width, height=height)
