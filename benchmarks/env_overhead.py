"""Cost of the environments over the experiment loop they drive: steps per second of the
dm_env (``flexlink.env.make``) and Gymnasium (``flexlink.env.make_gymnasium``) environments
against ``Experiment.advance`` alone.

Mohamed 2005's PD experiment (scenarios/seed004_single_link_pd_chain.toml) with the
environments' defaults: the 1 kHz clock of its hub PD (8 physics steps of 0.125 ms per step),
every sensor channel observed, the tip accelerometer's vibration as reward, a zero action
added to the PD's command, so all three run the same motion. The baseline is the same
``start`` and ``advance(ticks=8)`` per step with nothing read or injected. ``--duration``
simulated seconds per episode, best of ``--repeat`` interleaved, in CPU time (robust to other
load on the machine); goal: the wrappers cost at most 20 %.

    python benchmarks/env_overhead.py [--duration 4] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from flexlink import env
from flexlink.loop import Experiment

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios/seed004_single_link_pd_chain.toml"


def advance_alone(exp: Experiment, steps: int, ticks: int) -> None:
    exp.start()
    for _ in range(steps):
        exp.advance(ticks=ticks)


def dm_env_episode(e: env.FlexlinkEnv) -> None:
    action = {name: 0.0 for name in e.actions}
    ts = e.reset()
    while not ts.last():
        ts = e.step(action)


def gymnasium_episode(g) -> None:
    action, truncated = np.zeros(g.action_space.shape), False
    g.reset()
    while not truncated:
        truncated = g.step(action)[3]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated seconds per episode")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    overrides = [f"simulation.duration={args.duration}"]
    dm = env.make(SCENARIO, overrides=overrides)
    gymn = env.make_gymnasium(SCENARIO, overrides=overrides)
    bare = Experiment.from_file(SCENARIO, overrides)
    steps, ticks = dm.steps, dm.ticks
    runs = {"Experiment.advance": lambda: advance_alone(bare, steps, ticks),
            "dm_env": lambda: dm_env_episode(dm), "gymnasium": lambda: gymnasium_episode(gymn)}
    best = dict.fromkeys(runs, np.inf)
    for _ in range(args.repeat):
        for name, run in runs.items():
            cpu = time.process_time()
            run()
            best[name] = min(best[name], time.process_time() - cpu)
    print(f"{SCENARIO.name}: {steps} steps of 1/{dm.rate:g} s ({ticks} physics steps each), best of {args.repeat}, CPU time")
    base = best["Experiment.advance"]
    for name, cpu in best.items():
        print(f"  {name:<20} {steps / cpu:9.0f} steps/s  {1e6 * cpu / steps:7.1f} us/step  "
              f"{100 * (cpu / base - 1):+6.1f} % over Experiment.advance")


if __name__ == "__main__":
    main()
