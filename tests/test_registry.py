"""Third-party kinds arrive through entry points (``flexlink.sensors`` etc.)."""

import json
import subprocess
import sys
import textwrap

import pytest

from conftest import SCENARIOS

PLUGIN = '''
from typing import Literal
from flexlink.instruments.base import Sensor, SensorConfig


class TwiceTheTimeConfig(SensorConfig):
    kind: Literal["twice_the_time"] = "twice_the_time"


class TwiceTheTime(Sensor):
    """A test kind: reads 2 t."""

    Config = TwiceTheTimeConfig

    def measure(self, data):
        return 2.0 * data.time
'''


def test_sensor_kind_from_an_entry_point(tmp_path):
    (tmp_path / "flexlink_test_plugin.py").write_text(PLUGIN)
    dist = tmp_path / "flexlink_test_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: flexlink-test-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[flexlink.sensors]\ntwice_the_time = flexlink_test_plugin:TwiceTheTime\n")
    scenario = tmp_path / "plugin.toml"
    scenario.write_text((SCENARIOS / "seed004_clamped_chain.toml").read_text()
                        + '\n[sensors.clock]\nkind = "twice_the_time"\n[simulation]\nrecord_rate = 100\n')
    script = textwrap.dedent(f"""
        import json, sys
        sys.path.insert(0, {str(tmp_path)!r})
        from flexlink.loop import Experiment
        from flexlink.registry import SENSORS
        result = Experiment.from_file({str(scenario)!r}).run(0.05)
        print(json.dumps({{"kinds": SENSORS.kinds(), "t": result.t("sensors/clock").tolist(),
                          "y": result["sensors/clock"].tolist()}}))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.splitlines()[-1])
    assert "twice_the_time" in got["kinds"] and "strain_gauge" in got["kinds"]
    assert len(got["t"]) == 6  # 0, 0.01, ..., 0.05 s at the 100 Hz record rate
    assert got["y"] == pytest.approx([2.0 * t for t in got["t"]], rel=1e-9)
