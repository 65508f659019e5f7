"""The signal bus as a plain value, without MuJoCo: the slot layout, the summed commands'
routing, the clock logs and the series they give back."""

import subprocess
import sys

import numpy as np
import pytest

from flexlink.bus import ClockLog, Layout, Wires
from flexlink.errors import ScenarioError

CHANNELS = {"encoder": ["hub_angle"], "accel": ["tip_accel.x", "tip_accel.y"]}
WIRES = {"pd": Wires(["hub_angle"], ["motor"], ["motor"]),
         "ppf": Wires(["tip_accel.y", "pd.motor"], ["motor", "pzt"], ["motor", "pzt", "eta"])}


def layout() -> Layout:
    return Layout.of(CHANNELS, WIRES, ["motor", "pzt"], "x.toml")


def test_slots_are_the_channels_then_the_outputs_then_the_commands():
    lay = layout()
    assert list(lay.slots) == ["hub_angle", "tip_accel.x", "tip_accel.y", "pd.motor", "ppf.motor", "ppf.pzt", "ppf.eta"]
    assert lay.keys[3] == "controllers/pd/motor" and lay.channels == ["hub_angle", "tip_accel.x", "tip_accel.y"]
    assert lay.sensor_slots["accel"] == slice(1, 3) and lay.outputs["ppf"] == range(4, 7)
    assert lay.inputs["ppf"].tolist() == [2, 3]
    # the motor is driven by pd and ppf (their commands add), the PZT by ppf alone
    assert lay.drivers == [[3, 4], [5]] and lay.size == 9 and lay.command(1) == 8


def test_reading_the_bus_keys_every_slot_and_command_like_the_result():
    bus = np.arange(9.0)
    values = layout().read(bus)
    assert values["sensors/tip_accel.y"] == 2.0 and values["controllers/ppf/eta"] == 6.0
    assert values["actuators/motor"] == 7.0 and values["actuators/pzt"] == 8.0 and len(values) == 9


@pytest.mark.parametrize("wires, key", [
    ({"pd": Wires(["hub_angle"], ["brake"], ["brake"])}, "x.toml: controllers.pd.outputs[0]: no actuator 'brake'"),
    ({"pd": Wires(["tip"], [], [])}, "x.toml: controllers.pd.inputs[0]: no sensor channel or controller signal 'tip'"),
])
def test_a_wire_to_nothing_names_its_key(wires, key):
    with pytest.raises(ScenarioError, match="^" + key.replace("[", r"\[").replace("]", r"\]")):
        Layout.of(CHANNELS, wires, ["motor"], "x.toml")


def test_a_clock_log_gives_its_rows_back_at_its_instants():
    """A clock of period 4 steps at dt = 0.25 ms logs at t = k * 1 ms: its sensor's channels,
    its controller's outputs and the commands it drives; ``fresh`` gives only the new rows."""
    lay = layout()
    bus = np.zeros(lay.size)
    log = ClockLog(lay, bus, 4, 0.25e-3, ["accel"], ["ppf"], ["pzt"])
    log.reserve(8)
    for k in range(3):
        bus[:] = 10.0 * k + np.arange(lay.size)
        log.write()
    series = log.series()
    assert list(series) == ["sensors/tip_accel.x", "sensors/tip_accel.y", "actuators/pzt",
                            "controllers/ppf/motor", "controllers/ppf/pzt", "controllers/ppf/eta"]
    np.testing.assert_array_equal(series["sensors/tip_accel.y"].t, [0.0, 1e-3, 2e-3])
    np.testing.assert_array_equal(series["actuators/pzt"].values, [8.0, 18.0, 28.0])
    assert len(log.fresh()["controllers/ppf/eta"].values) == 3
    log.reserve(100)  # growing keeps the rows written
    bus[:] = 30.0
    log.write()
    assert log.fresh()["controllers/ppf/eta"].values.tolist() == [30.0]
    assert log.series()["controllers/ppf/eta"].values.tolist() == [6.0, 16.0, 26.0, 30.0]


def test_the_bus_needs_no_mujoco():
    code = "import sys; sys.modules['mujoco'] = None; import flexlink.bus, flexlink.schedule"
    subprocess.run([sys.executable, "-c", code], check=True)
