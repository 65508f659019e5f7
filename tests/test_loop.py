"""The experiment loop: controller clocks, zero-order hold, computation delay, determinism."""

from functools import partial
from typing import Literal

import mujoco
import numpy as np
import pytest
from conftest import SCENARIOS, experiment, log_physics_steps

from flexlink.controllers import Controller, ControllerConfig
from flexlink.instruments.sensors import StrainGauge
from flexlink.loop import Experiment
from flexlink.registry import CONTROLLERS
from flexlink.scenario import ScenarioError

DT = 1e-4
SCALE = 1e-6  # N m per call: small enough to keep the beam linear


class CallCounterConfig(ControllerConfig):
    kind: Literal["call_counter"] = "call_counter"


@CONTROLLERS.register("call_counter")
class CallCounter(Controller):
    """Outputs SCALE x (its call number), so every call changes the output; records call times."""

    Config = CallCounterConfig

    def reset(self):
        self.calls = []

    def step(self, t, inputs):
        self.calls.append(t)
        return np.array([SCALE * len(self.calls)])


def rig_tables(slow_delay: bool = False, duration: float = 1.0) -> str:
    """A 1 kHz counter on a motor (native ctrl) at hinge 0 and a 10 kHz counter on a joint
    force (qfrc_applied) at hinge 1 of a 4-element Mohamed 2005 chain, simulated at dt = 1e-4."""
    return f"""
[simulation]
dt = {DT}
duration = {duration}
[actuators.motor]
kind = "motor"
joint = "beam_hinge0"
[actuators.force]
kind = "joint_force"
joint = "beam_hinge1"
[controllers.slow]
kind = "call_counter"
rate = 1000
outputs = ["motor"]
delay = {str(slow_delay).lower()}
[controllers.fast]
kind = "call_counter"
rate = 10000
outputs = ["force"]
"""


def run_logged(exp, monkeypatch):
    """Run, logging (t, motor ctrl, hinge-1 qfrc_applied) as every physics step starts."""
    log = []
    motor = exp.rig.model.actuator("motor_motor").id
    dof = exp.rig.model.joint("beam_hinge1").dofadr[0]
    log_physics_steps(monkeypatch, exp, lambda d: log.append((d.time, d.ctrl[motor], d.qfrc_applied[dof])))
    result = exp.run()
    t, ctrl, qfrc = map(np.array, zip(*log))
    return result, t, ctrl, qfrc


@pytest.fixture
def loop_exp(tmp_path):
    return lambda **kw: experiment(tmp_path, "seed004_clamped_chain", rig_tables(**kw), "links.beam.elements=4")


def held(calls: list[float], t: np.ndarray) -> np.ndarray:
    """The counter's output held from each call to the next: SCALE x (calls made by t)."""
    return SCALE * np.searchsorted(calls, t + DT / 2, side="right")


def test_clocks_call_each_controller_at_its_rate_and_hold_its_output(loop_exp, monkeypatch):
    """1 kHz and 10 kHz in one run: calls at t = k / rate for k = 0 .. rate x T (the last at
    t = T), i.e. 1000 and 10000 per simulated second; the output of each call is applied over
    every physics step until the next call (zero-order hold), through ctrl and qfrc_applied."""
    exp = loop_exp()
    assert exp.rig.model.opt.timestep == DT
    result, t, ctrl, qfrc = run_logged(exp, monkeypatch)
    slow, fast = exp.controllers["slow"].calls, exp.controllers["fast"].calls
    np.testing.assert_allclose(slow, np.arange(1001) / 1000, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast, np.arange(10001) / 10000, rtol=0, atol=1e-12)
    assert sum(c < 1.0 for c in slow) == 1000 and sum(c < 1.0 for c in fast) == 10000
    assert len(t) == 10000 and result.time == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_array_equal(ctrl, held(slow, t))
    np.testing.assert_array_equal(qfrc, held(fast, t))


def test_delay_applies_each_output_one_sample_late(loop_exp, monkeypatch):
    """With delay = true the output computed at t_k acts over [t_k+1, t_k+2): the applied
    command is the undelayed one shifted by one 1 ms sample, zero during the first."""
    runs = [run_logged(loop_exp(slow_delay=delay, duration=0.1), monkeypatch) for delay in (False, True)]
    (plain, t, ctrl, _), (late, t_late, ctrl_late, _) = runs
    np.testing.assert_array_equal(t, t_late)
    shift = round(1e-3 / DT)
    np.testing.assert_array_equal(ctrl_late[shift:], ctrl[:-shift])
    assert not ctrl_late[:shift].any()
    np.testing.assert_array_equal(late["actuators/motor"][1:], plain["actuators/motor"][:-1])
    assert late["actuators/motor"][0] == 0.0


def test_rate_not_a_multiple_of_dt_is_a_one_line_error(tmp_path):
    tables = rig_tables().replace("rate = 10000", "rate = 3000")
    with pytest.raises(ScenarioError) as err:
        experiment(tmp_path, "seed004_clamped_chain", tables, "links.beam.elements=4")
    message = str(err.value)
    assert ": controllers.fast.rate: " in message and "\n" not in message


NOISY = """
[simulation]
duration = 0.2
seed = 7
[sensors.hinge]
kind = "joint"
joint = "beam_hinge0"
electrical = { noise_std = 1e-4 }
[sensors.tip_hinge]
kind = "joint"
joint = "beam_hinge3"
quantity = "velocity"
electrical = { noise_std = 1e-3 }
[actuators.force]
kind = "joint_force"
joint = "beam_hinge0"
[controllers.servo]
kind = "pid"
rate = 1000
inputs = ["hinge"]
outputs = ["force"]
kp = 0.5
kd = 0.01
reference = { kind = "step", amplitude = 0.01 }
"""


def test_same_seed_gives_identical_series_and_the_api_returns_arrays(tmp_path):
    """Sensor noise feeds back through the PID into the motion: identical seeds reproduce every
    series and the final state bit for bit (re-run or rebuilt); another seed does not."""
    exp = experiment(tmp_path, "seed004_clamped_chain", NOISY, "links.beam.elements=4")
    first, again = exp.run(), exp.run()
    rebuilt = experiment(tmp_path, "seed004_clamped_chain", NOISY, "links.beam.elements=4").run()
    other = experiment(tmp_path, "seed004_clamped_chain", NOISY, "links.beam.elements=4",
                       "simulation.seed=8").run()
    assert set(first.keys()) == {"sensors/hinge", "sensors/tip_hinge", "actuators/force", "controllers/servo/force"}
    samples = round(0.2 * 1000) + 1
    for key in first.keys():
        assert isinstance(first[key], np.ndarray) and first[key].shape == (samples,)
        np.testing.assert_allclose(first.t(key), np.arange(samples) / 1000, rtol=0, atol=1e-12)
        for same in (again, rebuilt):
            np.testing.assert_array_equal(same[key], first[key])
        assert not np.array_equal(other[key], first[key])
    np.testing.assert_array_equal(first.qpos, exp.rig.data.qpos)
    for same in (again, rebuilt):
        np.testing.assert_array_equal(same.qpos, first.qpos)
        np.testing.assert_array_equal(same.qvel, first.qvel)
    assert not np.array_equal(other.qpos, first.qpos)


def test_series_stream_in_chunks_that_add_up_to_the_result(tmp_path):
    """``on_series`` receives every recorded row exactly once, in time order, about every
    ``series_every`` simulated seconds and at the end."""
    exp = experiment(tmp_path, "seed004_clamped_chain", """
[sensors.gauge]
kind = "strain_gauge"
link = "beam"
x = 0.045
K_s = 1.0
[simulation]
record_rate = 100
""")
    chunks = []
    result = exp.run(0.55, on_series=lambda chunk: chunks.append(chunk), series_every=0.2)
    assert len(chunks) == 3  # at 0.2, 0.4 and the end 0.55 s
    t = np.concatenate([c["sensors/gauge"].t for c in chunks])
    np.testing.assert_array_equal(t, result.t("sensors/gauge"))


def test_sensors_land_in_their_slots_whatever_the_scenario_order(tmp_path):
    """Two gauges of one link read in one product although a joint sensor sits between their
    bus slots, and a two-axis accelerometer through a chain that is not neutral (its array
    path): the last sample of each is the sensor's reading of the final state."""
    exp = experiment(tmp_path, "seed004_clamped_chain", """
[simulation]
duration = 0.05
[sensors.near]
kind = "strain_gauge"
link = "beam"
x = 0.045
K_s = 1.0
electrical = { gain = 2.0 }
[sensors.hinge]
kind = "joint"
joint = "beam_hinge1"
[sensors.far]
kind = "strain_gauge"
link = "beam"
x = 0.3
K_s = 1.0
electrical = { gain = -3.0 }
[sensors.tip]
kind = "accelerometer"
link = "beam"
axes = ["x", "y"]
electrical = { gain = 2.0 }
[actuators.force]
kind = "joint_force"
joint = "beam_hinge0"
[controllers.drive]
kind = "open_loop"
rate = 1000
outputs = ["force"]
signal = { kind = "sine", amplitude = 0.002, frequency_hz = 20.0 }
""", "links.beam.elements=4")
    result = exp.run()
    d, s = exp.rig.data, exp.sensors
    assert [exp.slots[k] for k in ("near", "hinge", "far")] == [0, 1, 2]
    expected = {"near": 2.0 * s["near"].measure(d), "hinge": s["hinge"].measure(d), "far": -3.0 * s["far"].measure(d),
                "tip.x": 2.0 * s["tip"].measure(d)[0], "tip.y": 2.0 * s["tip"].measure(d)[1]}
    for channel, value in expected.items():
        assert value != 0.0
        assert result[f"sensors/{channel}"][-1] == pytest.approx(value, rel=1e-12)


def test_gauges_in_one_product_sample_their_own_chains(tmp_path, monkeypatch):
    """Gauges of one link on two clocks (a 1 kHz PID reads one, the 500 Hz record clock takes
    two more), through chains with gain, offset and noise, and one with a low-pass that the
    product cannot take: the series equal those of each gauge read on its own through its
    chain (the product off), to rounding; so each keeps its own noise stream, and the noise fed
    back through the PID moves the beam the same way."""
    tables = """
[simulation]
duration = 0.05
record_rate = 500
[sensors.near]
kind = "strain_gauge"
link = "beam"
x = 0.045
K_s = 1.0
electrical = { gain = 2.0, offset = 0.1, noise_std = 1e-3 }
[sensors.mid]
kind = "strain_gauge"
link = "beam"
x = 0.2
K_s = 1.0
electrical = { noise_std = 2e-3, lowpass_hz = 100.0 }
[sensors.far]
kind = "strain_gauge"
link = "beam"
x = 0.3
K_s = 1.0
electrical = { noise_std = 2e-3 }
[actuators.force]
kind = "joint_force"
joint = "beam_hinge0"
[controllers.servo]
kind = "pid"
rate = 1000
inputs = ["near"]
outputs = ["force"]
kp = 0.05
reference = { kind = "step", amplitude = 0.2 }
"""
    batched = experiment(tmp_path, "seed004_clamped_chain", tables, "links.beam.elements=4").run()
    monkeypatch.setattr(StrainGauge, "linear_readout", lambda self: None)
    alone = experiment(tmp_path, "seed004_clamped_chain", tables, "links.beam.elements=4").run()
    assert batched.keys() == alone.keys()
    for key in batched.keys():
        np.testing.assert_allclose(batched[key], alone[key], rtol=1e-9, atol=1e-12)
    assert np.std(np.diff(batched["sensors/far"])) > 1e-3  # the noise is there


@pytest.mark.parametrize("integrator", ["mjINT_EULER", "mjINT_IMPLICIT", "mjINT_IMPLICITFAST"])
def test_an_instant_step_is_finished_as_mj_step2_finishes_it(integrator):
    """Mohamed 2005's PD rig has an accelerometer, so the loop finishes a sample instant's step
    without the acceleration-stage sensors: from a moving state, with new commands after the
    sample, the state that follows is mj_step2's bit for bit, for each integrator it is used
    with."""
    exp = Experiment.from_file(SCENARIOS / "seed004_single_link_pd_chain.toml",
                               ["links.beam.elements=6", "simulation.duration=0.3"])
    exp.run()
    m, d = exp.rig.model, exp.rig.data
    q, v = d.qpos.copy(), d.qvel.copy()
    m.opt.integrator = getattr(mujoco.mjtIntegrator, integrator)
    states = []
    for finish in (partial(mujoco.mj_step2, m, d), exp.stepping.finisher()):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)  # the instant's forward pass where an accelerometer is read
        d.ctrl[:] = 0.1
        finish()
        states.append((d.qpos.copy(), d.qvel.copy(), d.time))
    assert np.any(states[0][1] != v)
    for a, b in zip(*states):
        assert np.array_equal(a, b)
