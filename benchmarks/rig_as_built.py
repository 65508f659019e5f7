"""Cost of the rig as built: Mohamed 2005's PD experiment with air drag and its transducers' mass
against the drawn rig (no air, the accelerometer massless), per simulated second.

Both runs of scenarios/seed004_single_link_pd_chain.toml for ``--duration`` simulated seconds,
interleaved ``--repeat`` times, in CPU time (robust to other load on the machine); the figure is
the ratio of the best runs. "As built" is the scenario with ``AS_BUILT`` (air at 20 C, C_d = 1.5
on the strip, MuJoCo's inertia-box fluid model on each piece; the accelerometer's 0.5 g, on by
default) and any ``--set`` given; "drawn" sets ``DRAWN``. Mohamed 2005 has no patches (its strain
gauges' mass is left out). Target: at most 1.15.

    python benchmarks/rig_as_built.py [--duration 4] [--repeat 5] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from flexlink.loop import Experiment

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios/seed004_single_link_pd_chain.toml"
AS_BUILT = ["simulation.air={ density = 1.2, viscosity = 1.8e-5 }", "links.beam.drag_coefficient=1.5"]
DRAWN = ["sensors.tip_accel.mass=false"]


def cpu_seconds(exp: Experiment, duration: float) -> float:
    start = time.process_time()
    exp.run(duration=duration)
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    args = parser.parse_args()
    drawn = Experiment.from_file(SCENARIO, DRAWN)
    built = Experiment.from_file(SCENARIO, AS_BUILT + args.overrides)
    assert drawn.dt == built.dt, (drawn.dt, built.dt)
    times = {"drawn": [], "as built": []}
    for _ in range(args.repeat):
        times["drawn"].append(cpu_seconds(drawn, args.duration))
        times["as built"].append(cpu_seconds(built, args.duration))
    best = {k: min(v) for k, v in times.items()}
    print(f"Mohamed 2005 PD, {args.duration:g} s simulated, dt = {drawn.dt:g} s, best of {args.repeat} interleaved (CPU s):")
    for k, v in best.items():
        print(f"  {k:9s} {v:.3f} s  ({v / args.duration:.3f} s per simulated s)")
    print(f"as built / drawn: {best['as built'] / best['drawn']:.3f} (target <= 1.15); as built adds: {AS_BUILT + args.overrides}")


if __name__ == "__main__":
    main()
