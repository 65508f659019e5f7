"""The step budget of a run: how many physics steps it takes and about how long, measured on
this machine before it starts, so that a run of hours (``simulation.dt = 1e-12``, or a stiff
link whose auto dt is 2e-8 s) is refused with an estimate instead of silently started.

The estimate times ``CALIBRATION_STEPS`` bare ``mj_step`` calls of the compiled model on a copy
of its data, plus ``SAMPLE_OVERHEAD_S`` per sample instant for the loop's Python work (the
README's loop benchmark: about 31 us per sample instant and one ``mj_forward``, rounded up).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco

CALIBRATION_STEPS = 50
SAMPLE_OVERHEAD_S = 50e-6
WALL_LIMIT_S = 600.0  # refused beyond this estimate unless forced


@dataclass(frozen=True)
class Budget:
    steps: int
    samples: int
    wall_s: float  # estimated wall time

    def describe(self) -> str:
        minutes = self.wall_s / 60
        took = f"{self.wall_s:.0f} s" if minutes < 2 else f"{minutes:.0f} min" if minutes < 120 else f"{minutes / 60:.0f} h"
        return f"{self.steps:.3g} steps, about {took} of wall time here"


def estimate(exp, duration: float) -> Budget:
    """Steps and estimated wall time of ``duration`` seconds of the experiment ``exp``."""
    model = exp.rig.model
    dt = model.opt.timestep
    steps = int(round(duration / dt))
    fastest = min(clock.period for clock in exp.clocks)
    samples = steps // fastest + 1
    data = mujoco.MjData(model)
    n = min(CALIBRATION_STEPS, max(steps, 1))
    start = time.perf_counter()
    mujoco.mj_step(model, data, nstep=n)
    per_step = (time.perf_counter() - start) / n
    return Budget(steps, samples, steps * per_step + samples * SAMPLE_OVERHEAD_S)


def check(exp, duration: float, limit_s: float = WALL_LIMIT_S) -> str | None:
    """The one-line problem (``file: key: message``) of a run too short to take a step or too
    long for the limit, else None."""
    source, dt = exp.scenario.source, exp.rig.model.opt.timestep
    if duration < dt * (1 - 1e-9):
        return f"{source}: simulation.duration: {duration:g} s is shorter than one step (dt = {dt:g} s)"
    budget = estimate(exp, duration)
    if budget.wall_s > limit_s:
        return (f"{source}: simulation.duration: {duration:g} s at dt = {dt:g} s is {budget.describe()} "
                f"(limit {limit_s / 60:g} min): shorten the run, raise simulation.dt, or give --force")
    return None
