"""Learn a hub controller for Mohamed 2005's rig with Stable-Baselines3's PPO, and compare it
with the hand-tuned PD by the same reward.

The rig of scenarios/seed004_single_link_pd_chain.toml with its PD silenced: the policy
commands the motor torque [N m] at 100 Hz (``flexlink.env.make_gymnasium``, the action
rescaled to [-1, 1] over the motor's +-0.156 N m) from the encoder, the tachometer and two
strain gauges, for the same 45 deg hub step. The reward of a step is -(w_r (r - theta)^2 +
w_a a_tip^2 + w_u u^2) at its end, each weight 1 / (3 x the term's per-step mean under the
hand-tuned PD's law u = K_p (r - theta) - K_v theta_dot (Mohamed 2005 eq. 3) stepped through
the same environment), so the PD scores -1 per step, -150 per 1.5 s episode. A small MLP
(two layers of 32) trains on the CPU for ``--steps`` environment steps; the learning curve
(mean return of the last rollouts' episodes against environment steps) and the PD's return go
to ``--plot``. Needs the ``rl`` extra (``pip install -e ".[rl]"``).

    python examples/train_seed004_rl.py [--steps 120000] [--plot out/seed004_rl.png] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import gymnasium
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from flexlink import env  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios/seed004_single_link_pd_chain.toml"
NO_PD = ["controllers.hub_pd.active = [1e9, 2e9]"]  # the PD never acts: the policy drives
STEP = {"kind": "step", "amplitude": math.pi / 4}  # the scenario's 45 deg step at t = 0
OBSERVATIONS = ["hub_angle", "hub_rate", "gauge_045", "gauge_180"]
RATE, DURATION = 100.0, 1.5


def make(weights: dict[str, float]):
    reward = {"tracking_error": env.Term(weights["tracking_error"], channel="hub_angle", reference=STEP),
              "tip_vibration": env.Term(weights["tip_vibration"], channel="tip_accel.y"),
              "effort": env.Term(weights["effort"])}
    return env.make_gymnasium(SCENARIO, actions=["drive"], observations=OBSERVATIONS, reward=reward, rate=RATE,
                              duration=DURATION, overrides=NO_PD)


def pd_episode(e) -> tuple[float, dict[str, float]]:
    """The hand-tuned PD's law through ``e``: its return and each term's per-step mean cost."""
    c = e.env.experiment.controllers["hub_pd"].config
    (o, info), done, total, sums = e.reset(seed=0), False, 0.0, dict.fromkeys(env.TERMS, 0.0)
    while not done:
        u = c.kp * (float(c.reference(info["time"])) - o[0]) - c.kd * o[1]
        o, r, _, done, info = e.step(np.array([u]))
        total += r
        for k, v in info["costs"].items():
            sums[k] += v
    return total, {k: v / e.env.steps for k, v in sums.items()}


def policy_episode(model, vec: VecNormalize, e) -> float:
    """The learnt policy's return on ``e`` (deterministic actions, noise seed 0 as the PD's)."""
    (o, _), done, total = e.reset(seed=0), False, 0.0
    while not done:
        a, _ = model.predict(vec.normalize_obs(o), deterministic=True)
        o, r, _, done, _ = e.step(a)
        total += r
    return total


class Curve(BaseCallback):
    """(environment steps, mean return of the episodes finished in the last rollout)."""

    def __init__(self):
        super().__init__()
        self.points: list[tuple[int, float]] = []

    def _on_rollout_end(self) -> None:
        returns = [ep["r"] for ep in self.model.ep_info_buffer]
        if returns:
            self.points.append((self.num_timesteps, float(np.mean(returns[-5:]))))

    def _on_step(self) -> bool:
        return True


def plot(points: list[tuple[int, float]], pd_return: float, learnt: float, path: Path) -> None:
    """The learning curve against the PD's return (a symlog axis: the first episodes cost 10-100x more)."""
    steps, returns = zip(*points)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(steps, returns, label="PPO: mean return of the last 5 training episodes")
    ax.axhline(pd_return, color="k", ls="--", label=f"hand-tuned PD, eq. 3 at 100 Hz ({pd_return:.1f})")
    ax.axhline(learnt, color="C1", ls=":", label=f"learnt policy, deterministic ({learnt:.1f})")
    ax.set_yscale("symlog", linthresh=100.0)
    ax.set_ylim(top=0.0)
    ax.set_xlabel("environment steps (10 ms each)")
    ax.set_ylabel("return of a 1.5 s episode [-] (symlog)")
    ax.set_title("Mohamed 2005 rig, 45 deg hub step: PPO vs the hand-tuned PD")
    ax.legend(fontsize=8, loc="lower right")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=120_000, help="environment steps of training")
    parser.add_argument("--plot", type=Path, default=Path("out/seed004_rl.png"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)  # a small MLP: one thread is faster than several fighting for two cores
    _, means = pd_episode(make(dict.fromkeys(env.TERMS, 1.0)))
    weights = {k: 1.0 / (3.0 * means[k]) for k in env.TERMS}
    pd_return, _ = pd_episode(make(weights))
    print("weights:", {k: f"{w:.4g}" for k, w in weights.items()}, f"hand-tuned PD return {pd_return:.2f}", flush=True)

    def train_env():
        return Monitor(gymnasium.wrappers.RescaleAction(make(weights), -1.0, 1.0))

    vec = VecNormalize(DummyVecEnv([train_env]), gamma=0.99)
    model = PPO("MlpPolicy", vec, n_steps=1500, batch_size=150, gamma=0.99, learning_rate=3e-4, seed=args.seed,
                policy_kwargs={"net_arch": [32, 32], "log_std_init": -1.0}, device="cpu", verbose=0)
    curve, wall, cpu = Curve(), time.perf_counter(), time.process_time()
    model.learn(total_timesteps=args.steps, callback=curve)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    vec.training = False
    learnt = policy_episode(model, vec, gymnasium.wrappers.RescaleAction(make(weights), -1.0, 1.0))
    print(f"trained {args.steps} steps in {wall:.0f} s wall, {cpu:.0f} s CPU; "
          f"return over one 1.5 s episode: learnt {learnt:.2f}, hand-tuned PD {pd_return:.2f}")
    plot(curve.points, pd_return, learnt, args.plot)
    print(f"wrote {args.plot}")
    print("curve:", " ".join(f"{n}:{r:.1f}" for n, r in curve.points))


if __name__ == "__main__":
    main()
