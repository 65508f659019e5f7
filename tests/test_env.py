"""``flexlink.env``: dm_env's own conformance tests on Mohamed 2005's rig and the 3-PRR, specs
from the instruments, rewards from their terms, and stepping with the hub PD's own actions
reproduces ``flexlink run``'s series."""

import math

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from conftest import SCENARIOS
from dm_env import specs, test_utils

from flexlink import env
from flexlink.errors import ScenarioError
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
])
def test_bad_arguments_are_one_line_naming_the_key(kwargs, message):
    args = {"actions": ["drive"], "observations": ["hub_angle"], "reward": {"effort": 1.0}, "rate": 1000.0} | kwargs
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
        env.make(PD, **args)


def test_stepping_with_the_pds_own_actions_reproduces_flexlink_run():
    duration = 0.6
    reference = run_one(PD, duration=duration).result
    e = env.make(PD, actions=["drive"], observations=["hub_angle", "hub_rate", "gauge_045", "gauge_320", "tip_accel.y"],
                 reward={"effort": 1.0}, rate=1000.0, duration=duration, overrides=NO_PD)
    c = e.experiment.controllers["hub_pd"].config
    assert c.ki == 0.0  # a PD: u = K_p (r - theta) - K_v theta_dot (Mohamed 2005 eq. 3), as the PID computes it
    ts, observed, actions = e.reset(), [], []
    while True:
        o = ts.observation
        observed.append([o[k] for k in ("hub_angle", "hub_rate", "gauge_045", "gauge_320", "tip_accel.y")])
        if ts.last():
            break
        error = float(c.reference(e.experiment.time)) - o["hub_angle"]
        u = c.kp * error - c.kd * o["hub_rate"]
        actions.append(u)
        ts = e.step({"drive": np.float64(u)})
    observed = np.array(observed)
    for j, key in enumerate(("hub_angle", "hub_rate", "gauge_045", "gauge_320", "tip_accel.y")):
        ref = reference[f"sensors/{key}"]
        assert len(ref) == len(observed) == 601
        np.testing.assert_allclose(observed[:, j], ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_allclose(actions, reference["actuators/drive"][:-1], rtol=1e-12, atol=1e-15)
