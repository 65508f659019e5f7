"""Overhead of the experiment loop over bare MuJoCo stepping.

Seed 004's beam (scenarios/seed004_clamped_chain.toml, default chain elements) on a hub driven
by a 50:1 motor under seed 004's collocated PD (K_p = 0.22, K_v = 0.001 on the motor torque;
encoder + tachometer) at 1 kHz, 45 degree step; strain gauges at 4.5, 18 and 32 cm and a tip
accelerometer recorded at 1 kHz. Times ``Experiment.run`` against one
``mujoco.mj_step(model, data, nstep)`` call on the same compiled model for the same simulated
time (continuing from the state the run left), best of ``--repeat``; target overhead <= 15 %.
Also splits one run into time inside ``mj_step`` and Python, and times each instrument.

    python benchmarks/loop_overhead.py [--duration 10] [--repeat 3] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import math
import pstats
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from flexlink.loop import Experiment

ROOT = Path(__file__).resolve().parents[1]
HUB = "beam_hub_joint"
TABLES = f"""
[sensors.encoder]
kind = "encoder"
joint = "{HUB}"
[sensors.tacho]
kind = "tachometer"
joint = "{HUB}"
[sensors.gauge1]
kind = "strain_gauge"
link = "beam"
x = 0.045
K_s = 1.0
[sensors.gauge2]
kind = "strain_gauge"
link = "beam"
x = 0.18
K_s = 1.0
[sensors.gauge3]
kind = "strain_gauge"
link = "beam"
x = 0.32
K_s = 1.0
[sensors.tip]
kind = "accelerometer"
link = "beam"
[actuators.motor]
kind = "motor"
joint = "{HUB}"
gear_ratio = 50
rotor_inertia = 3.3e-6
[controllers.pd]
kind = "pid"
rate = 1000
inputs = ["encoder", "tacho"]
outputs = ["motor"]
kp = 0.22
kd = 0.001
reference = {{ kind = "step", amplitude = {math.radians(45)} }}
"""
HUB_ROOT = 'links.beam.root={ kind = "hub", inertia = 0.01 }'  # hub inertia assumed


def experiment(duration: float) -> Experiment:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "seed004_hub_pd.toml"
        path.write_text((ROOT / "scenarios/seed004_clamped_chain.toml").read_text() + TABLES
                        + f"[simulation]\nduration = {duration}\n")
        return Experiment.from_file(path, [HUB_ROOT])


def timed(fn) -> tuple[float, float]:
    """(wall, CPU) seconds of fn(); the CPU time of this process is robust to other load."""
    wall, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu


def bare(exp: Experiment, steps: int) -> None:
    """Step on from the state the last run left (beam vibrating, commands held). Stepping from
    rest would flatter the baseline: with every coordinate exactly zero MuJoCo's arithmetic
    (trigonometry of zero angles) runs ~10 % faster than on a moving state."""
    mujoco.mj_step(exp.rig.model, exp.rig.data, nstep=steps)


def split(exp: Experiment) -> tuple[float, float]:
    """(whole, inside mj_step) wall seconds of one Experiment.run: the rest is Python."""
    inside = 0.0
    step = mujoco.mj_step

    def timed_step(m, d, nstep=1):
        nonlocal inside
        start = time.perf_counter()
        step(m, d, nstep=nstep)
        inside += time.perf_counter() - start

    mujoco.mj_step = timed_step
    try:
        whole = timed(exp.run)[0]
    finally:
        mujoco.mj_step = step
    return whole, inside


def per_call_us(fn, calls: int = 5000) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e6


def breakdown(exp: Experiment) -> dict[str, float]:
    """Microseconds per call of each instrument and controller, on the state the last run left."""
    d = exp.rig.data
    qfrc = np.zeros(exp.rig.model.nv)
    out = {f"sensor {n}": per_call_us(lambda s=s: s.sample(d)) for n, s in exp.sensors.items()}
    out |= {f"controller {n}": per_call_us(lambda c=c: c.step(0.5, np.zeros(len(c.config.inputs))))
            for n, c in exp.controllers.items()}
    out |= {f"actuator {n}": per_call_us(lambda a=a: a.apply(d, 0.0, qfrc)) for n, a in exp.actuators.items()}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--profile", action="store_true", help="cProfile one Experiment.run")
    args = parser.parse_args()

    exp = experiment(args.duration)
    steps = round(args.duration / exp.dt)
    samples = sum(steps // c.period + 1 for c in exp.clocks)
    loop, base = [], []
    for _ in range(args.repeat):  # interleaved, so that a change of machine load hits both
        loop.append(timed(exp.run))
        base.append(timed(lambda: bare(exp, steps)))
    print(f"model: nv = {exp.rig.model.nv}, dt = {exp.dt:g} s, {steps} steps, "
          f"{len(exp.sensors)} sensors, clocks {[c.rate for c in exp.clocks]} Hz; best of {args.repeat}")
    for k, clock in enumerate(("wall", "CPU")):
        t_loop, t_bare = min(t[k] for t in loop), min(t[k] for t in base)
        print(f"{clock:4s}  bare mj_step {t_bare:7.3f} s ({t_bare / steps * 1e6:.2f} us/step), "
              f"Experiment.run {t_loop:7.3f} s ({(t_loop - t_bare) / samples * 1e6:+.1f} us per sample instant): "
              f"overhead {100 * (t_loop / t_bare - 1):+.1f} % (target <= 15 %), "
              f"real-time factor {args.duration / t_loop:.2f} (bare {args.duration / t_bare:.2f})")
    whole, inside = split(exp)
    print(f"one run split: {inside:.3f} s in mj_step, {whole - inside:.3f} s Python "
          f"({(whole - inside) / samples * 1e6:.1f} us per sample instant, {100 * (whole / inside - 1):.1f} % of physics)")
    for name, us in breakdown(exp).items():
        print(f"  {name:24s} {us:6.1f} us/call")
    if args.profile:
        profile = cProfile.Profile()
        profile.runcall(exp.run)
        pstats.Stats(profile).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
