"""Cost of the experiment loop per sample instant, and its overhead over bare MuJoCo stepping.

The seed-004 PD experiment (scenarios/seed004_single_link_pd_chain.toml: the beam on the hub of
a 50:1 drive with Coulomb friction, a 1 kHz collocated PD, encoder, tachometer, three strain
gauges and a tip accelerometer), ``--duration`` simulated seconds, best of ``--repeat``,
interleaved, in CPU time (robust to other load on the machine). The headline figure is Python's
cost per sample instant: ``Experiment.run`` over a replay of the same motion (the commands the
run applied, recorded once, written at each instant and ``mj_step`` called once per sample
period; it reproduces the run bit for bit, so MuJoCo does the same work), per instant, less
the one piece of MuJoCo work the loop adds, the acceleration stage an accelerometer needs (the
loop otherwise splits the step at an instant into mj_step1 / mj_step2, so no forward pass is
repeated); target <= 10 us. Also the run against one ``mj_step(model, data, nstep)`` call for the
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
    """The run's motion without the loop: from qpos0 at rest, each instant's commands written
    and held over one ``mj_step`` call to the next instant."""
    m, d = exp.rig.model, exp.rig.data
    mujoco.mj_resetData(m, d)
    ctrl, qfrc, step = d.ctrl, d.qfrc_applied, mujoco.mj_step
    for (u, f), n in zip(commands, np.diff(steps).tolist()):
        ctrl[:] = u
        qfrc[:] = f
        step(m, d, nstep=n)


def acceleration_stage_us(exp: Experiment) -> float:
    """CPU microseconds of the acceleration stage the loop adds at a sample instant where an
    accelerometer is read (``mj_forwardSkip`` from the velocity stage), on the state the last
    run left."""
    m, d = exp.rig.model, exp.rig.data
    mujoco.mj_step1(m, d)
    calls = 5000
    start = time.process_time()
    for _ in range(calls):
        mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_VEL, 0)
    return (time.process_time() - start) / calls * 1e6


def per_call_us(fn, calls: int = 5000) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls * 1e6


def breakdown(exp: Experiment) -> dict[str, float]:
    """Microseconds per call of each instrument and controller as the loop calls them (a
    sensor's bound reader through its chain; a linear link sensor's chain alone, after the one
    matrix product of its link), on the state the last run left."""
    d = exp.rig.data
    qfrc = np.zeros(exp.rig.model.nv)
    out = {}
    for n, s in exp.sensors.items():
        chain = s.chain.path(len(s.channels)) or (lambda x: x)
        if s.linear_readout() is None:
            read = s.reader(d)
            out[f"sensor {n}"] = per_call_us(lambda read=read, chain=chain: chain(read()))
        else:
            out[f"sensor {n} (chain)"] = per_call_us(lambda chain=chain: chain(0.5))
    for link in {s.config.link for s in exp.sensors.values() if s.linear_readout() is not None}:
        rows = [s.linear_readout() for s in exp.sensors.values() if s.linear_readout() and s.config.link == link]
        W, q = np.vstack([gain[:, None] * W for gain, W, _ in rows]), d.qpos[rows[0][2]]
        out[f"link {link}: {len(rows)} sensors' product"] = per_call_us(lambda W=W, q=q: W.dot(q))
    out |= {f"controller {n}": per_call_us(lambda c=c: c.step(0.5, np.zeros(len(c.config.inputs))))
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
    extra = acceleration_stage_us(exp) if exp._acc_sensors else 0.0
    overhead = (min(t[1] for t in loop) - min(t[1] for t in again)) / instants * 1e6
    print(f"Python per sample instant: {overhead - extra:.1f} us CPU (target <= 10 us): the run's CPU time over "
          f"the replay, {overhead:.1f} us per instant, less the acceleration stage an accelerometer needs, "
          f"{extra:.1f} us")
    for k, clock in enumerate(("wall", "CPU")):
        t_loop, t_bare, t_replay = (min(t[k] for t in times) for times in (loop, base, again))
        print(f"{clock:4s}  bare mj_step {t_bare:7.3f} s ({t_bare / steps * 1e6:.2f} us/step), replay {t_replay:7.3f} s, "
              f"Experiment.run {t_loop:7.3f} s ({(t_loop - t_bare) / instants * 1e6:+.1f} us per sample instant over "
              f"bare), real-time factor {args.duration / t_loop:.1f} (bare {args.duration / t_bare:.1f})")
    for name, us in breakdown(exp).items():
        print(f"  {name:24s} {us:6.1f} us/call")
    if args.profile:
        profile = cProfile.Profile()
        profile.runcall(exp.run)
        pstats.Stats(profile).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
