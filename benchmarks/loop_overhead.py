"""Cost of the experiment loop per sample instant, and its overhead over bare MuJoCo stepping.

Mohamed 2005's PD experiment (scenarios/seed004_single_link_pd_chain.toml: the beam on the hub of
a 50:1 drive with Coulomb friction, a 1 kHz collocated PD, encoder, tachometer, three strain
gauges and a tip accelerometer), ``--duration`` simulated seconds, best of ``--repeat``,
interleaved, in CPU time (robust to other load on the machine). The headline figure is Python's
cost per sample instant: ``Experiment.run`` over a replay of the same motion with the same
MuJoCo calls (the commands the run applied, recorded once; at each instant the loop's forward
pass, the commands written and the step finished as the loop does it, then ``mj_step`` to the
next instant; it reproduces the run bit for bit, so MuJoCo does the same work), per instant,
best against best and as the median of the interleaved repetitions' differences; target
<= 10 us. Also the run against one ``mj_step(model, data, nstep)`` call for the
same simulated time from the state the run left (bare stepping: the real-time factors; the
difference to the replay is MuJoCo's cost on a different motion, e.g. the hub at rest), and the
cost per call of each instrument and controller as the loop calls them.

    python benchmarks/loop_overhead.py [--duration 10] [--repeat 3] [--set KEY=VALUE ...] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from flexlink.loop import Experiment

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios/seed004_single_link_pd_chain.toml"


def experiment(duration: float, overrides: list[str]) -> Experiment:
    return Experiment.from_file(SCENARIO, [f"simulation.duration={duration}", *overrides])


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


def recorded(exp: Experiment) -> tuple[list, list]:
    """(physics step of every sample instant, (ctrl, qfrc_applied) the run left there)."""
    steps, commands = [], []

    def record(t, data):
        steps.append(round(t / exp.dt))
        commands.append((data.ctrl.copy(), data.qfrc_applied.copy()))

    exp.run(on_sample=record)
    return steps, commands


def replay(exp: Experiment, steps: list, commands: list) -> None:
    """The run's motion with the loop's MuJoCo calls and none of its Python: from qpos0 at
    rest, at each sample instant the loop's forward pass (``mj_step1``, and the acceleration
    stage where an accelerometer is read), the recorded commands written, the step finished as
    the loop finishes it, and ``mj_step`` on to the next instant."""
    m, d = exp.rig.model, exp.rig.data
    mujoco.mj_resetData(m, d)
    ctrl, qfrc, step, finish = d.ctrl, d.qfrc_applied, mujoco.mj_step, exp.stepping.finish
    forwards = [exp.phase(s).forward for s in steps]
    for forward, (u, f), n in zip(forwards, commands, np.diff(steps).tolist()):
        forward()
        ctrl[:] = u
        qfrc[:] = f
        finish()
        if n > 1:
            step(m, d, nstep=n - 1)
    forwards[-1]()


def per_call_us(fn, calls: int = 5000) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e6


def breakdown(exp: Experiment) -> dict[str, float]:
    """Microseconds per call of each instrument and controller as the loop calls them (a
    sensor's bound reader through its chain; the linear link sensors of the first sample
    instant together, their matrix product through their affine chains), on the state the
    last run left."""
    d = exp.rig.data
    qfrc = np.zeros(exp.rig.model.nv)
    out = {}
    for n, s in exp.sensors.items():
        if s.linear_readout() is None:
            read, chain = s.reader(d), s.chain.path(len(s.channels)) or (lambda x: x)
            out[f"sensor {n}"] = per_call_us(lambda read=read, chain=chain: chain(read()))
    products = exp.phase(0).products
    linear = [n for n, s in exp.sensors.items() if s.linear_readout() is not None]
    out[f"linear sensors {', '.join(linear)}"] = per_call_us(lambda: [step() for step in products])
    out |= {f"controller {n}": per_call_us(partial(c.law(exp.bus, exp.layout.inputs[n]), 0.5))
            for n, c in exp.controllers.items()}
    out |= {f"actuator {n}": per_call_us(lambda w=a.writer(d, qfrc): w(0.0)) for n, a in exp.actuators.items()}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scenario override")
    parser.add_argument("--profile", action="store_true", help="cProfile one Experiment.run")
    args = parser.parse_args()

    exp = experiment(args.duration, args.set)
    steps = round(args.duration / exp.dt)
    at, commands = recorded(exp)
    final = exp.rig.data.qpos.copy()
    replay(exp, at, commands)
    exact = np.array_equal(exp.rig.data.qpos, final)
    instants = len(at)
    loop, again, base = [], [], []
    for _ in range(args.repeat):  # interleaved, so that a change of machine load hits all three
        loop.append(timed(exp.run))
        base.append(timed(lambda: bare(exp, steps)))
        again.append(timed(lambda: replay(exp, at, commands)))
    print(f"model: nv = {exp.rig.model.nv}, dt = {exp.dt:g} s, {steps} steps, {instants} sample instants, "
          f"{len(exp.sensors)} sensors, clocks {[c.rate for c in exp.clocks]} Hz; best of {args.repeat}; "
          f"the replay reproduces the run bit for bit: {'yes' if exact else 'NO'}")
    overhead = (min(t[1] for t in loop) - min(t[1] for t in again)) / instants * 1e6
    paired = float(np.median([a[1] - b[1] for a, b in zip(loop, again)])) / instants * 1e6
    print(f"Python per sample instant: {overhead:.1f} us CPU (target <= 10 us): the run's CPU time over the "
          f"replay of its MuJoCo calls, best against best; {paired:.1f} us as the median of the "
          f"repetitions' differences (robust to a drift of the machine's speed)")
    for k, clock in enumerate(("wall", "CPU")):
        t_loop, t_bare, t_replay = (min(t[k] for t in times) for times in (loop, base, again))
        print(f"{clock:4s}  bare mj_step {t_bare:7.3f} s ({t_bare / steps * 1e6:.2f} us/step), replay {t_replay:7.3f} s, "
              f"Experiment.run {t_loop:7.3f} s ({(t_loop - t_bare) / instants * 1e6:+.1f} us per sample instant over "
              f"bare), real-time factor {args.duration / t_loop:.1f} (bare {args.duration / t_bare:.1f})")
    for name, us in breakdown(exp).items():
        print(f"  {name:40s} {us:6.1f} us/call")
    if args.profile:
        profile = cProfile.Profile()
        profile.runcall(exp.run)
        pstats.Stats(profile).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
