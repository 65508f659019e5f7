"""Tune Mohamed 2005's hub PD through the dm_env environment with a black-box optimiser.

The scenario's own PD is silenced (``active`` never reached) and the agent is the PD,
u = K_p (r - theta) - K_v theta_dot (Mohamed 2005 eq. 3) on the motor torque, stepped at the
controller's 1 kHz with the hub angle and rate as observations, for a 45 deg step. The cost of
an episode is minus its return, with three reward terms: tracking error (r - theta)^2,
tip vibration (tip acceleration)^2 and effort u^2. Their weights follow one rule: each is 1 /
the term's episode sum under the hand-tuned gains of the scenario (K_p = 2, K_v = 0.06), so the
hand-tuned PD costs 3 and every term counts alike. Nelder-Mead (scipy) searches log K_p,
log K_v from the hand-tuned gains. The tuned gains are then run through ``flexlink run``'s
``run_one`` for the metrics beside the hand-tuned ones.

    python examples/tune_seed004_pd.py [--duration 1.5] [--evaluations 40]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import scipy.optimize

from flexlink import env
from flexlink.runner import run_one

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "seed004_single_link_pd_chain.toml"
SILENCED = ["controllers.hub_pd.active = [1e9, 2e9]"]
STEP = {"kind": "step", "amplitude": math.pi / 4}
TERMS = ("tracking_error", "tip_vibration", "effort")
METRICS = ("step.hub_pd.rise_time", "step.hub_pd.settling_time", "step.hub_pd.overshoot_pct",
           "vibration.tip_accel.y.rms", "vibration.tip_accel.y.residual_rms", "effort.drive.rms")


def make_env(duration: float, weights: dict[str, float]) -> env.FlexlinkEnv:
    reward = {"tracking_error": env.Term(weights["tracking_error"], channel="hub_angle", reference=STEP),
              "tip_vibration": env.Term(weights["tip_vibration"], channel="tip_accel.y"),
              "effort": env.Term(weights["effort"])}
    return env.make(SCENARIO, actions=["drive"], observations=["hub_angle", "hub_rate"], reward=reward,
                    rate=1000.0, duration=duration, overrides=SILENCED)


def episode(e: env.FlexlinkEnv, kp: float, kd: float) -> tuple[float, dict[str, float]]:
    """Cost (minus the return) of one episode under the PD (kp, kd), and each term's sum."""
    ts, cost, sums = e.reset(), 0.0, dict.fromkeys(TERMS, 0.0)
    while not ts.last():
        o = ts.observation
        u = kp * (STEP["amplitude"] - o["hub_angle"]) - kd * o["hub_rate"]
        ts = e.step({"drive": np.float64(u)})
        cost -= ts.reward
        for k in TERMS:
            sums[k] += e.costs[k]
    return cost, sums


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.5, help="episode length [s]")
    parser.add_argument("--evaluations", type=int, default=40, help="episodes the optimiser may run")
    args = parser.parse_args()
    hand = (2.0, 0.06)  # scenarios/seed004_single_link_pd_chain.toml
    _, sums = episode(make_env(args.duration, dict.fromkeys(TERMS, 1.0)), *hand)
    weights = {k: 1.0 / sums[k] for k in TERMS}
    e = make_env(args.duration, weights)
    start = time.perf_counter()
    hand_cost, _ = episode(e, *hand)
    x0 = np.log(hand)
    res = scipy.optimize.minimize(lambda x: episode(e, *np.exp(x))[0], x0, method="Nelder-Mead",
                                  options={"maxfev": args.evaluations, "xatol": 0.01, "fatol": 1e-4,
                                           "initial_simplex": [x0, x0 + [0.5, 0.0], x0 + [0.0, 0.5]]})
    tuned = tuple(float(v) for v in np.exp(res.x))
    tuned_cost, tuned_sums = episode(e, *tuned)
    wall = time.perf_counter() - start
    print("weights (1 / hand-tuned episode sums): " + ", ".join(f"{k} {w:.4g}" for k, w in weights.items()))
    print(f"hand-tuned K_p = {hand[0]:.4g}, K_v = {hand[1]:.4g}: cost {hand_cost:.4f}")
    print(f"tuned      K_p = {tuned[0]:.4g}, K_v = {tuned[1]:.4g}: cost {tuned_cost:.4f} "
          f"({100 * (1 - tuned_cost / hand_cost):.1f} % lower; terms "
          + ", ".join(f"{k} {weights[k] * tuned_sums[k]:.3f}" for k in TERMS)
          + f"), {res.nfev} episodes in {wall:.0f} s")
    records = {name: run_one(SCENARIO, [f"controllers.hub_pd.kp={kp!r}", f"controllers.hub_pd.kd={kd!r}"],
                             duration=args.duration) for name, (kp, kd) in (("hand-tuned", hand), ("tuned", tuned))}
    print(f"{'metric':40s} {'hand-tuned':>12s} {'tuned':>12s}")
    for m in METRICS:
        values = [records[name].metrics.get(m) for name in records]
        print(f"{m:40s} " + " ".join(f"{v:12.4g}" if isinstance(v, float) else f"{str(v):>12s}" for v in values))


if __name__ == "__main__":
    main()
