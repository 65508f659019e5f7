"""The run state (start / advance / observe / reset) and the signal bus: named ports, signals
read in the same tick, summed commands, dependency order and its one-sample delay in a cycle."""

import time
from typing import Literal

import numpy as np
import pytest
from conftest import experiment, log_physics_steps

from flexlink.controllers import Controller, ControllerConfig
from flexlink.registry import CONTROLLERS
from flexlink.runner import run_one
from flexlink.scenario import ScenarioError

DT = 1e-4


# ---- test kinds -----------------------------------------------------------------------------
class RampConfig(ControllerConfig):
    kind: Literal["test_ramp"] = "test_ramp"
    slope: float


@CONTROLLERS.register("test_ramp")
class Ramp(Controller):
    """Publishes the signal ``value`` = slope t and drives nothing."""

    Config = RampConfig
    input_ports = ()

    def signal_names(self):
        return ["value"]

    def step(self, t, inputs):
        return np.array([self.config.slope * t])


class GainConfig(ControllerConfig):
    kind: Literal["test_gain"] = "test_gain"
    gain: float


@CONTROLLERS.register("test_gain")
class Gain(Controller):
    """u = gain x (its input ``x``) on each output, and the signal ``seen``: the x it read."""

    Config = GainConfig
    input_ports = ("x",)

    def signal_names(self):
        return ["seen"]

    def step(self, t, inputs):
        return np.array([self.config.gain * inputs[0]] * len(self.config.outputs) + [inputs[0]])


RIG = f"""
[simulation]
dt = {DT}
duration = 0.05
[actuators.force]
kind = "joint_force"
joint = "beam_hinge1"
limit = 0.5
"""


def bus_exp(tmp_path, tables: str):
    return experiment(tmp_path, "seed004_clamped_chain", RIG + tables, "links.beam.elements=4")


def applied_force(exp, monkeypatch):
    """Run, logging (t, qfrc_applied on hinge 1) as every physics step starts."""
    log = []
    dof = exp.rig.model.joint("beam_hinge1").dofadr[0]
    log_physics_steps(monkeypatch, exp, lambda d: log.append((d.time, d.qfrc_applied[dof])))
    result = exp.run()
    t, qfrc = map(np.array, zip(*log))
    return result, t, qfrc


def test_a_published_signal_is_read_by_another_controller_in_the_same_tick(tmp_path):
    """The reader is listed first but reads the ramp's signal: the dependency order runs the
    ramp first, so at every instant u = 3 x (0.2 t) with the t of that instant."""
    exp = bus_exp(tmp_path, """
[controllers.reader]
kind = "test_gain"
rate = 1000
inputs = { x = "ramp.value" }
outputs = ["force"]
gain = 3.0
[controllers.ramp]
kind = "test_ramp"
rate = 1000
slope = 0.2
""")
    assert [c.name for c in exp.order] == ["ramp", "reader"]
    result = exp.run()
    t = result.t("controllers/ramp/value")
    np.testing.assert_array_equal(result["controllers/ramp/value"], 0.2 * t)
    np.testing.assert_allclose(result["controllers/reader/force"], 3.0 * 0.2 * t, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(result["actuators/force"], result["controllers/reader/force"])


def test_two_controllers_on_one_actuator_add_before_its_limit(tmp_path, monkeypatch):
    """A constant 0.3 N m plus a 0.4 N m sine at 50 Hz drive one joint force limited to 0.5:
    the command is their sum, and what acts on the joint is the sum clipped to +-0.5."""
    exp = bus_exp(tmp_path, """
[controllers.bias]
kind = "open_loop"
rate = 1000
outputs = ["force"]
signal = { kind = "constant", value = 0.3 }
[controllers.wave]
kind = "open_loop"
rate = 10000
outputs = ["force"]
signal = { kind = "sine", amplitude = 0.4, frequency_hz = 50 }
""")
    result, t, qfrc = applied_force(exp, monkeypatch)
    tu = result.t("actuators/force")
    np.testing.assert_allclose(tu, np.arange(len(tu)) * DT, atol=1e-12)  # logged at the faster driver's clock
    wave = 0.4 * np.sin(2 * np.pi * 50 * tu)
    np.testing.assert_allclose(result["actuators/force"], 0.3 + wave, rtol=0, atol=1e-15)
    np.testing.assert_allclose(qfrc, np.clip(0.3 + 0.4 * np.sin(2 * np.pi * 50 * t), -0.5, 0.5), rtol=0, atol=1e-12)


def test_a_cycle_reads_against_the_order_one_sample_late(tmp_path):
    """a reads b's signal and b reads a's: the scenario order runs a first, so b sees what a
    saw in the same instant and a sees what b saw one instant earlier (0 at the first)."""
    exp = bus_exp(tmp_path, """
[controllers.a]
kind = "test_gain"
rate = 1000
inputs = ["b.seen"]
gain = 1.0
[controllers.b]
kind = "test_gain"
rate = 1000
inputs = ["a.seen"]
gain = 1.0
""")
    assert [c.name for c in exp.order] == ["a", "b"]
    result = exp.run()
    a_seen, b_seen = result["controllers/a/seen"], result["controllers/b/seen"]
    np.testing.assert_array_equal(b_seen, a_seen)  # b reads a in the same instant
    np.testing.assert_array_equal(a_seen[1:], b_seen[:-1])  # a reads b one instant late
    assert a_seen[0] == 0.0


def test_active_window_steps_a_controller_only_inside_it(tmp_path):
    exp = bus_exp(tmp_path, """
[controllers.ramp]
kind = "test_ramp"
rate = 1000
slope = 1.0
active = [0.01, 0.03]
""")
    result = exp.run()
    t, y = result.t("controllers/ramp/value"), result["controllers/ramp/value"]
    inside = (t >= 0.01 - 1e-12) & (t < 0.03 - 1e-12)
    np.testing.assert_allclose(y[inside], t[inside], atol=1e-15)
    assert not y[~inside].any()


@pytest.mark.parametrize("tables, key", [
    ('[controllers.r]\nkind = "test_gain"\nrate = 1000\ninputs = { y = "nothing" }\ngain = 1\n', "controllers.r"),
    ('[controllers.r]\nkind = "test_gain"\nrate = 1000\ninputs = ["nowhere.value"]\ngain = 1\n', "controllers.r.inputs[0]"),
    ('[controllers.r]\nkind = "test_gain"\nrate = 1000\ninputs = ["a", "b"]\ngain = 1\n', "controllers.r"),
    ('[controllers.r]\nkind = "test_ramp"\nrate = 1000\nslope = 1\nactive = [0.2, 0.1]\n', "controllers.r.active"),
])
def test_miswired_ports_are_one_line_errors_naming_the_key(tmp_path, tables, key):
    with pytest.raises(ScenarioError) as err:
        bus_exp(tmp_path, tables)
    assert f": {key}: " in str(err.value) and "\n" not in str(err.value)


# ---- the run state ----------------------------------------------------------------------------
NOISY_PD = """
[sensors.angle]
kind = "encoder"
joint = "hub"
electrical = { noise_std = 1e-4 }
[sensors.gauge]
kind = "strain_gauge"
link = "beam"
x = 0.045
K_s = 1.0
electrical = { noise_std = 1e-5, lowpass_hz = 200 }
"""


@pytest.fixture(scope="module")
def pd_exp(tmp_path_factory):
    """Mohamed 2005's PD rig with noisy sensors on two clocks (1 kHz PD, 1 kHz record)."""
    tmp = tmp_path_factory.mktemp("pd")
    return experiment(tmp, "seed004_single_link_pd_chain", NOISY_PD, "links.beam.elements=8", "simulation.duration=0.25",
                      "simulation.seed=3", "simulation.record_rate=500", 'controllers.hub_pd.inputs=["angle", "hub_rate"]')


def assert_same(a, b):
    assert a.keys() == b.keys()
    for key in a.keys():
        np.testing.assert_array_equal(a.t(key), b.t(key))
        np.testing.assert_array_equal(a[key], b[key])
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.qvel, b.qvel)


@pytest.mark.parametrize("piece", [1, 7, 1000])
def test_advance_in_pieces_reproduces_run_to_the_last_bit(pd_exp, piece):
    whole = pd_exp.run()
    pd_exp.start()
    total = round(pd_exp.scenario.simulation.duration / pd_exp.dt)
    while round(pd_exp.time / pd_exp.dt) < total:
        pd_exp.advance(min(piece, total - round(pd_exp.time / pd_exp.dt)))
    assert_same(pd_exp.result(), whole)


def test_reset_then_run_again_is_identical_and_another_seed_differs(pd_exp):
    first = pd_exp.run()
    pd_exp.start()
    pd_exp.advance(until=0.1)
    pd_exp.reset()
    pd_exp.advance(until=pd_exp.scenario.simulation.duration)
    assert_same(pd_exp.result(), first)
    pd_exp.reset(seed=4)
    pd_exp.advance(until=pd_exp.scenario.simulation.duration)
    assert not np.array_equal(pd_exp.result()["sensors/gauge"], first["sensors/gauge"])


def test_observe_gives_the_latest_bus_and_inject_adds_to_the_command(pd_exp):
    pd_exp.start()
    pd_exp.advance(until=0.05)
    seen = pd_exp.observe()
    result = pd_exp.result()
    for key in ("sensors/angle", "sensors/gauge", "controllers/hub_pd/drive", "actuators/drive"):
        assert seen[key] == result[key][-1]
    pd_exp.inject({"drive": 0.01})
    assert pd_exp.observe()["actuators/drive"] == seen["controllers/hub_pd/drive"] + 0.01
    with pytest.raises(KeyError):
        pd_exp.inject({"nope": 1.0})


def test_reset_costs_under_a_tenth_of_building_the_rig(tmp_path, monkeypatch):
    """Against a build that designs its rig (nothing from ``flexlink.cache``)."""
    path = tmp_path / "pd.toml"
    from conftest import SCENARIOS

    from flexlink import cache

    path.write_text((SCENARIOS / "seed004_single_link_pd_chain.toml").read_text())
    monkeypatch.setenv(cache.ENV, "off")
    cache.clear_memory()
    from flexlink.loop import Experiment

    t0 = time.perf_counter()
    exp = Experiment.from_file(path)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(10):
        exp.reset()
    reset = (time.perf_counter() - t0) / 10
    assert reset < 0.1 * build, (reset, build)


def test_run_one_gives_a_record_and_an_invalid_scenario_is_a_record_too(tmp_path):
    from conftest import SCENARIOS

    record = run_one(SCENARIOS / "seed004_single_link_pd_chain.toml", ["links.beam.elements=6"], duration=0.2)
    assert record.ok and record.error is None and record.wall_s > 0
    assert record.metrics["step.hub_pd.rise_time"] is None or record.metrics["step.hub_pd.rise_time"] > 0
    assert record.report()["metrics"] == record.metrics and record.result.time == pytest.approx(0.2)
    bad = run_one(SCENARIOS / "seed004_single_link_pd_chain.toml", ["links.beam.length=-1"])
    assert bad.status == "invalid" and ": links.beam.length: " in bad.error and bad.result is None
