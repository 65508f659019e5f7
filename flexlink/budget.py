"""The step budget of a run: how many physics steps it takes and about how long, measured on
this machine before it starts, so that a run of hours (``simulation.dt = 1e-12``, or a stiff
link whose auto dt is 2e-8 s) is refused with an estimate instead of silently started.

The estimate times the experiment's own loop (``start`` + ``advance`` in chunks of at most a
sample period) for ``CALIBRATION_S`` of wall time and extrapolates per step; a run of at most
``UNCHECKED_STEPS`` steps is not timed. Bare ``mj_step`` calls from rest would not do: at rest
the constraint solver has almost nothing to do, and they came out 4x fast (Mohamed 2005 PD, 3-PRR).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

CALIBRATION_S = 0.03
CALIBRATION_CHUNK = 100  # steps per advance while timing (a sample period may be 1e9 steps)
UNCHECKED_STEPS = 100_000  # about 5 s at the slowest per-step cost seen (flex, 50 us)
WALL_LIMIT_S = 600.0  # refused beyond this estimate unless forced


@dataclass(frozen=True)
class Budget:
    steps: int
    wall_s: float  # estimated wall time

    def describe(self) -> str:
        return f"{self.steps:.3g} steps, about {wall_text(self.wall_s)} of wall time here"


def wall_text(seconds: float) -> str:
    """A wall time as people say it: 40 s, 7 min, 3.5 h."""
    minutes = seconds / 60
    return f"{seconds:.0f} s" if minutes < 2 else f"{minutes:.0f} min" if minutes < 120 else f"{minutes / 60:.3g} h"


def estimate(exp, duration: float) -> Budget:
    """Steps and estimated wall time of ``duration`` seconds of ``exp``, from timing its loop
    (which is left started; ``Experiment.run`` starts it again)."""
    steps = int(round(duration / exp.dt))
    chunk = min(CALIBRATION_CHUNK, min(clock.period for clock in exp.clocks))
    exp.start()
    done, begin = 0, time.perf_counter()
    while done < steps and time.perf_counter() - begin < CALIBRATION_S:
        n = min(chunk, steps - done)
        exp.advance(ticks=n)
        done += n
    return Budget(steps, steps * (time.perf_counter() - begin) / max(done, 1))


def check(exp, duration: float, key: str, limit_s: float | None = WALL_LIMIT_S) -> str | None:
    """The one-line problem (``file: key: message``) of a ``duration`` that is not a finite
    number of steps, takes no step, or would take longer than ``limit_s`` (None: no limit)."""
    source, dt = exp.scenario.source, exp.dt
    if not (math.isfinite(duration) and duration > 0):
        return f"{source}: {key}: must be a finite number > 0, got {duration:g}"
    if duration < dt * (1 - 1e-9):
        return f"{source}: {key}: {duration:g} s is shorter than one step (dt = {dt:g} s)"
    if limit_s is None or duration / dt <= UNCHECKED_STEPS:
        return None
    budget = estimate(exp, duration)
    if budget.wall_s > limit_s:
        return (f"{source}: {key}: {duration:g} s at dt = {dt:g} s is {budget.describe()} "
                f"(limit {limit_s / 60:g} min): shorten the run, raise simulation.dt, or lift the wall-time limit")
    return None
