"""``flexlink.env`` and ``flexlink.gym``: dm_env's own conformance tests and Gymnasium's
``check_env`` on every shipped experiment with the defaults alone, and on short episodes of
Mohamed 2005's rig and the 3-PRR; specs from the instruments, rewards from their terms;
stepping either environment with the hub PD's own law reproduces ``flexlink run``'s series;
NaN and infinite actions are refused."""

import functools
import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import dm_env
import gymnasium
import numpy as np
import pytest
from absl.testing import absltest
from conftest import SCENARIOS
from dm_env import specs, test_utils
from gymnasium.utils.env_checker import check_env

from flexlink import env, gym
from flexlink.errors import ScenarioError
from flexlink.loop import Experiment
from flexlink.runner import run_one

PD = SCENARIOS / "seed004_single_link_pd_chain.toml"
PRR = SCENARIOS / "seed000_3prr_circle_chain.toml"
# the scenario's own PD silenced (never active): the agent drives the motor
NO_PD = ["controllers.hub_pd.active = [1e9, 2e9]"]
STEP = {"kind": "step", "amplitude": math.pi / 4}


def seed004_env(duration=0.03, overrides=(), **kw):
    return env.make(PD, actions=["drive"], observations=["hub_angle", "hub_rate", "gauge_045", "tip_accel.y"],
                    reward={"tip_vibration": 1e-4, "effort": 1.0,
                            "tracking_error": env.Term(1.0, channel="hub_angle", reference=STEP)},
                    rate=1000.0, duration=duration, overrides=[*NO_PD, *overrides], **kw)


class Seed004Conformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return seed004_env()

    def make_action_sequence(self):  # two and a half episodes of 30 steps: LAST, then FIRST
        for k in range(75):
            yield {"drive": np.float64(0.1 * math.sin(k / 5))}


class PRRConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return env.make(PRR, actions=["slider1", "link1_a1"], observations=["slider1", "slider1_rate", "link1_s1"],
                        reward={"tip_vibration": env.Term(1.0, channel="link1_s1"), "effort": 1e-4},
                        rate=1000.0, duration=0.02)

    def make_action_sequence(self):
        for _ in range(50):
            yield {"slider1": np.float64(1.0), "link1_a1": np.float64(0.0)}


@functools.cache
def experiment(path) -> Experiment:
    """One build per scenario for all the tests (``make`` restarts it at every reset)."""
    return Experiment.from_file(path)


# the papers' experiments: the scenarios that reproductions/*.toml run (flexlink.gym)
EXPERIMENTS = gym.experiments()


def _defaults_conformance(path):
    """dm_env's conformance tests on ``make(scenario)`` with every default (20 steps of the
    mixin's default action: zero, or the minimum of a bounded actuator)."""
    return type(f"Defaults_{path.stem}", (test_utils.EnvironmentTestMixin, absltest.TestCase),
                {"make_object_under_test": lambda self: env.make(experiment(path))})


for _path in EXPERIMENTS:
    globals()[f"TestDefaults_{_path.stem}"] = _defaults_conformance(_path)

# what check_env only advises: the spaces are the instruments' ranges, unbounded where the
# instrument has no limit, in its own units (not normalised to [-1, 1]); the other render modes
# it tries only on an env from gymnasium.make (test_gymnasium_ids_and_a_lazy_import makes one)
ADVICE = ("minimum value is -infinity", "maximum value is infinity", "symmetric and normalized space",
          "alternative render modes")


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.stem)
def test_gymnasium_check_env_passes_on_every_experiment_with_the_defaults(path):
    assert {"seed000", "seed001", "seed002", "seed003", "seed004"} == {
        p.stem[:7] for p in EXPERIMENTS}  # every paper: the 3-PRR, the PZT beam, the LSM, the tube, the beam
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.make_gymnasium(experiment(path)))
    assert [str(w.message) for w in caught if not any(a in str(w.message) for a in ADVICE)] == []


def test_the_defaults_are_the_scenario_as_it_stands():
    pd = env.make(experiment(PD))
    # every actuator, every channel, the PD's 1 kHz clock, the accelerometer's vibration
    assert pd.actions == ["drive"] and pd.defaults == ["actions", "observations", "reward", "rate"]
    assert pd.observations == [f"sensors/{c}" for c in
                               ("hub_angle", "hub_rate", "gauge_045", "gauge_180", "gauge_320", "tip_accel.y")]
    assert pd.rate == 1000.0 and pd.ticks == 8 and pd.steps == 4000  # dt 0.125 ms, the scenario's 4 s
    assert pd.describe()["reward"] == [{"term": "tip_vibration", "weight": 1.0, "channel": "tip_accel.y"}]
    pd.reset()
    reward = pd.act([0.0])
    assert reward == -float(pd.experiment.observe()["sensors/tip_accel.y"]) ** 2
    prr = env.make(experiment(PRR))  # no tip sensor on the 3-PRR: effort
    assert prr.describe()["reward"] == [{"term": "effort", "weight": 1.0, "channel": None}]
    assert len(prr.actions) == 12 and len(prr.observations) == 17
    robust = env.make(experiment(SCENARIOS / "seed001_single_link_robust_chain.toml"))
    assert robust.rate == 30000.0  # the fastest of the PID's 30 kHz and the PZT loop's 10 kHz
    lsm = env.make(experiment(SCENARIOS / "seed002_lsm_two_link_pd_chain.toml"))
    assert lsm.rate == 100.0  # the LSM paper's 100 Hz joint PD
    free = env.make(experiment(SCENARIOS / "seed004_clamped_chain.toml"))
    assert free.rate == env.RATE == 1000.0 and free.actions == []  # no controller, no actuator


def test_flexlink_env_describe_prints_the_defaults():
    out = subprocess.run([str(Path(sys.executable).with_name("flexlink")), "env", str(PD), "--describe", "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["actions"] == [{"name": "drive", "kind": "motor", "min": -0.156, "max": 0.156}]
    assert report["observations"][0] == {"name": "hub_angle", "kind": "encoder", "min": None, "max": None}
    assert (report["rate"], report["steps"], report["defaults"]) == (1000.0, 4000, ["actions", "observations", "reward", "rate"])


def test_specs_come_from_the_instruments():
    e = seed004_env()
    drive = e.action_spec()["drive"]
    # the motor's torque limit on the motor side (0.156 N m, scenario)
    assert isinstance(drive, specs.BoundedArray) and (drive.minimum, drive.maximum) == (-0.156, 0.156)
    obs = e.observation_spec()
    assert set(obs) == {"hub_angle", "hub_rate", "gauge_045", "tip_accel.y"}
    assert not isinstance(obs["hub_angle"], specs.BoundedArray)  # no ADC on the encoder
    prr = env.make(PRR, actions=["link1_a1", "link1_a2", "slider1"], observations=["link1_s1"], reward={"effort": 1.0},
                   rate=1000.0, overrides=["actuators.link1_a1.voltage_limits = [-150.0, 300.0]"])
    a = prr.action_spec()
    # the patch voltage limits over the SS08 amplifier's gain of 30: amplifier inputs -5 ... +10 V
    assert (a["link1_a1"].minimum, a["link1_a1"].maximum) == (-5.0, 10.0)
    assert not isinstance(a["link1_a2"], specs.BoundedArray)  # no voltage limits in the scenario
    assert (a["slider1"].minimum, a["slider1"].maximum) == (-300.0, 300.0)  # the sliders' 300 N
    assert (prr.observation_spec()["link1_s1"].minimum, prr.observation_spec()["link1_s1"].maximum) == (-10.0, 10.0)


def test_episodes_are_deterministic_given_the_seed_and_differ_between_episodes():
    def episode(e):
        ts, out = e.reset(), []
        while not ts.last():
            ts = e.step({"drive": np.float64(0.05)})
            out.append((ts.observation["hub_angle"], ts.observation["gauge_045"], ts.reward))
        return out

    noisy = ["sensors.gauge_045.electrical = { noise_std = 1e-3 }"]
    a, b = seed004_env(seed=3, overrides=noisy), seed004_env(seed=3, overrides=noisy)
    first = episode(a)
    assert first == episode(b) and len(first) == 30
    assert episode(a) != first  # the next episode draws seed 4: other gauge noise
    assert episode(seed004_env(seed=4, overrides=noisy)) == episode(b)


def test_the_reward_is_minus_the_weighted_costs_at_the_step_end():
    e = seed004_env()
    e.reset()
    ts = e.step({"drive": np.float64(0.1)})
    o = ts.observation
    expected = -(1e-4 * o["tip_accel.y"] ** 2 + 1.0 * 0.1**2 + (math.pi / 4 - o["hub_angle"]) ** 2)
    assert ts.reward == pytest.approx(expected, rel=1e-15)
    assert ts.step_type is dm_env.StepType.MID and ts.discount == 1.0


@pytest.mark.parametrize("kwargs, message", [
    ({"actions": ["nothing"]}, "actions[0]: no actuator 'nothing'"),
    ({"observations": ["hub_angle", "nope"]}, "observations[1]: no channel 'nope'"),
    ({"reward": {"speed": 1.0}}, "reward.speed: not a reward term"),
    ({"reward": {"tracking_error": 1.0}}, "reward.tracking_error: give the channel and the reference"),
    ({"rate": 3000.0}, "rate: 1/rate = 0.000333333 s must be a whole multiple"),
    ({"duration": -1.0}, "duration: -1 s is not one step of 1/rate = 0.001 s or more"),
    ({"duration": 0.0004}, "duration: 0.0004 s is not one step"),
])
def test_bad_arguments_are_one_line_naming_the_key(kwargs, message):
    args = {"actions": ["drive"], "observations": ["hub_angle"], "reward": {"effort": 1.0}, "rate": 1000.0} | kwargs
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
        env.make(PD, **args)


KEYS = ("hub_angle", "hub_rate", "gauge_045", "gauge_320", "tip_accel.y")


def dm_env_episode(e, law):
    """The observed rows and the actions of one episode of ``law(t, observation)``."""
    ts, observed, actions = e.reset(), [], []
    while True:
        observed.append([ts.observation[k] for k in KEYS])
        if ts.last():
            return observed, actions
        actions.append(law(e.experiment.time, observed[-1]))
        ts = e.step({"drive": np.float64(actions[-1])})


def gymnasium_episode(e, law):
    (observation, info), truncated, actions = e.reset(), False, []
    observed = [observation]
    while not truncated:
        actions.append(law(info["time"], observation))
        observation, _, terminated, truncated, info = e.step(np.array([actions[-1]]))
        assert not terminated  # no terminal state on the rig: only the time limit ends an episode
        observed.append(observation)
    with pytest.raises(RuntimeError, match="the episode is over: call reset"):
        e.step(np.array([0.0]))
    return observed, actions


@pytest.mark.parametrize("make, episode", [(env.make, dm_env_episode), (env.make_gymnasium, gymnasium_episode)],
                         ids=["dm_env", "gymnasium"])
def test_stepping_with_the_pds_own_law_reproduces_flexlink_run(make, episode):
    duration = 0.6
    reference = run_one(PD, duration=duration).result
    e = make(PD, actions=["drive"], observations=list(KEYS), reward={"effort": 1.0}, rate=1000.0, duration=duration,
             overrides=NO_PD)
    c = (e.env if isinstance(e, gymnasium.Env) else e).experiment.controllers["hub_pd"].config
    assert c.ki == 0.0  # a PD: u = K_p (r - theta) - K_v theta_dot (Mohamed 2005 eq. 3), as the PID computes it
    observed, actions = episode(e, lambda t, o: c.kp * (float(c.reference(t)) - o[0]) - c.kd * o[1])
    observed = np.array(observed)
    for j, key in enumerate(KEYS):
        ref = reference[f"sensors/{key}"]
        assert len(ref) == len(observed) == 601
        np.testing.assert_allclose(observed[:, j], ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_allclose(actions, reference["actuators/drive"][:-1], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_infinite_actions_are_refused_before_anything_moves(bad):
    dm, gymn = seed004_env(), env.make_gymnasium(experiment(PD))
    dm.reset()
    with pytest.raises(ValueError, match=f"seed004_single_link_pd_chain.toml: action drive: {bad} is not a finite number"):
        dm.step({"drive": bad})
    gymn.reset()
    with pytest.raises(ValueError, match=f"action drive: {bad} is not a finite number"):
        gymn.step(np.array([bad]))
    assert dm.experiment.time == gymn.env.experiment.time == 0.0  # refused: no step taken
    with pytest.raises(ValueError, match=r"action: shape \(2,\), expected \(1,\) \(drive\)"):
        gymn.step(np.zeros(2))
    with pytest.raises(ValueError, match=r"action: 2 values, expected 1 \(drive\)"):
        dm.act([0.0, 0.0])


def test_gymnasium_reset_seed_is_deterministic_and_the_next_episodes_draw_on():
    noisy = ["sensors.gauge_045.electrical = { noise_std = 1e-3 }"]
    e = env.make_gymnasium(PD, duration=0.01, overrides=[*NO_PD, *noisy])

    def episode(seed=None):
        rows = [e.reset(seed=seed)[0]]
        rows += [e.step(np.array([0.05]))[0] for _ in range(10)]
        return np.array(rows)

    first = episode(seed=7)
    second = episode()  # noise seed 8
    np.testing.assert_array_equal(episode(seed=7), first)
    assert not np.array_equal(second, first)
    np.testing.assert_array_equal(episode(seed=8), second)


def test_gymnasium_ids_and_a_lazy_import():
    ids = gym.register()
    assert "flexlink/seed004_single_link_pd_chain-v0" in ids and len(ids) == len(EXPERIMENTS)
    made = gymnasium.make("flexlink.gym:flexlink/seed004_single_link_pd_chain-v0", duration=0.002)
    assert made.unwrapped.env.steps == 2 and made.action_space.shape == (1,)
    assert made.unwrapped.spec.id == "flexlink/seed004_single_link_pd_chain-v0"
    made.reset(seed=0)
    assert made.step(np.zeros(1))[3] is False and made.step(np.zeros(1))[3] is True  # truncated after 2 ms
    code = "import sys, flexlink.cli, flexlink.env; assert 'gymnasium' not in sys.modules, 'imported at start-up'"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


RENDER = """
import numpy as np
from flexlink import env
e = env.make_gymnasium({path!r}, render_mode="rgb_array", width=160, height=120, overrides={no_pd!r})
e.reset()
before = e.render()
for _ in range(100):
    e.step(np.array([0.156]))
after = e.render()
print(before.shape, before.dtype, int(np.abs(after.astype(int) - before).sum() > 0))
"""


def test_rgb_array_renders_offscreen_where_gl_exists_else_one_clear_line():
    code = RENDER.format(path=str(PD), no_pd=NO_PD)
    run = functools.partial(subprocess.run, [sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    none = run(env={k: v for k, v in os.environ.items() if k != "DISPLAY"} | {"MUJOCO_GL": "glfw"})
    assert none.returncode != 0
    last = none.stderr.strip().splitlines()[-1]
    assert last.startswith("RuntimeError: render_mode='rgb_array': MuJoCo found no OpenGL context with "
                           "MUJOCO_GL='glfw'") and "set MUJOCO_GL=egl" in last
    egl = run(env=os.environ | {"MUJOCO_GL": "egl"})
    if "no OpenGL context" in egl.stderr:
        pytest.skip("no EGL on this machine")
    assert egl.returncode == 0, egl.stderr
    # the frame of the camera; the motor's full torque for 0.1 s turns the beam in the picture
    assert egl.stdout.split() == ["(120,", "160,", "3)", "uint8", "1"]
