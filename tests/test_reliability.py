"""What a run does when things go wrong: divergence, interruptions, stale temporaries, bad
durations, budgets, viewers that fail; and that a seed makes a run repeatable."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from conftest import SCENARIOS
from rerun.chunk import RrdReader
from typer.testing import CliRunner

from flexlink import budget, cli, recording
from flexlink.loop import Experiment

FLEXLINK = str(Path(sys.executable).with_name("flexlink"))
PD = SCENARIOS / "seed004_single_link_pd_chain.toml"  # gauges and accelerometer with noise


@pytest.fixture
def flexlink(monkeypatch, tmp_path):
    """The CLI in process, in ``tmp_path``."""
    monkeypatch.chdir(tmp_path)
    return lambda *args: CliRunner().invoke(cli.app, [str(a) for a in args])


# ---- divergence -----------------------------------------------------------------------------
@pytest.mark.parametrize("overrides, integrator", [(["simulation.dt=2e-4"], "Euler"),
                                                   (["simulation.dt=1e-3", "simulation.integrator=RK4"], "RK4")])
def test_divergence_exits_3_with_one_line_and_leaves_nothing(flexlink, tmp_path, overrides, integrator):
    """Mohamed 2005 PD above its stability limit (issue 10: gauge RMS 61 instead of 8.8, or 4e8). The
    issue's 1e-4 s Euler is now the auto dt (the chain's higher modes are damped): 2x that."""
    args = [a for o in overrides for a in ("--set", o)]
    out = flexlink("run", PD, "--save", tmp_path / "out" / "run.rrd", *args)
    assert out.exit_code == 3, out.output
    (line,) = out.stderr.splitlines()
    assert line.startswith(f"flexlink: error: {PD}: simulation.dt: the simulation diverged at t = ")
    assert f"({integrator})" in line and "dof" in line and 'dt = "auto" gives ' in line
    assert [p.name for p in tmp_path.rglob("*") if p.is_file()] == []  # no recording, metrics, MUJOCO_LOG.TXT


def test_at_the_auto_dt_it_runs(flexlink, tmp_path):
    out = flexlink("run", PD, "--duration", "0.3", "--metrics", "metrics.json")
    assert out.exit_code == 0, out.output
    assert json.loads((tmp_path / "metrics.json").read_text())["metrics"]["vibration.gauge_045.rms"] > 0


# ---- durations and budgets -----------------------------------------------------------------
@pytest.mark.parametrize("args, named", [
    (["--duration", "inf"], "--duration: must be a finite number > 0, got inf"),
    (["--duration", "1e-9"], "--duration: 1e-09 s is shorter than one step"),
    (["--set", "simulation.duration=inf"], "simulation.duration: must be a finite number, got inf"),
    (["--set", "simulation.dt=1e-12"], "simulation.duration: 4 s at dt = 1e-12 s is 4e+12 steps"),
])
def test_durations_that_cannot_run_give_one_line(flexlink, tmp_path, args, named):
    start = time.perf_counter()
    out = flexlink("run", PD, *args)
    assert out.exit_code == 2 and out.stderr.count("\n") == 1 and named in out.stderr, out.output
    assert time.perf_counter() - start < 30 and os.listdir(tmp_path) == []


def test_budget_estimate_is_near_the_measured_wall_time():
    """The estimate times the loop itself; on a shared machine it is only a guide: within 3x."""
    exp = Experiment.from_file(PD)
    estimate = budget.estimate(exp, 1.0)
    start = time.perf_counter()
    exp.run(1.0)
    wall = time.perf_counter() - start
    print(f"estimate {estimate.wall_s:.2f} s, measured {wall:.2f} s")
    assert estimate.steps == round(1.0 / exp.dt) and wall / 3 < estimate.wall_s < 3 * wall


# ---- interruptions and temporaries ----------------------------------------------------------
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_run_leaves_nothing(tmp_path, signum):
    out = tmp_path / "out"
    proc = subprocess.Popen([FLEXLINK, "run", str(PD), "--save", str(out / "run.rrd"), "--duration", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    deadline = time.monotonic() + 60
    while not (out.is_dir() and any(out.iterdir())) and time.monotonic() < deadline:
        time.sleep(0.1)  # the temporaries exist: the run is under way
    time.sleep(0.5)
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum
    assert stderr.splitlines() == [f"flexlink: interrupted by {signal.Signals(signum).name}: "
                                   "nothing written under the requested names"]
    assert list(out.iterdir()) == []


def test_stale_temporaries_of_dead_processes_are_removed(flexlink, tmp_path):
    dead = tmp_path / ".metrics.json.999999999.abcd1234.tmp"  # beyond any pid_max
    alive = tmp_path / f".metrics.json.{os.getpid()}.abcd1234.tmp"  # a run still going
    dead.write_text("")
    alive.write_text("")
    assert flexlink("run", SCENARIOS / "seed004_clamped_chain.toml", "--duration", "0.01",
                    "--metrics", "metrics.json").exit_code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([alive.name, "metrics.json"])


# ---- outputs ----------------------------------------------------------------------------------
def test_save_creates_its_folder_and_metrics_go_beside_the_recording(flexlink, tmp_path):
    out = flexlink("run", SCENARIOS / "seed004_clamped_chain.toml", "--duration", "0.01", "--save", "a/b/demo.rrd")
    assert out.exit_code == 0, out.output
    assert sorted(p.name for p in (tmp_path / "a" / "b").iterdir()) == ["demo.metrics.json", "demo.rrd"]


def test_viewer_failing_after_the_run_keeps_the_metrics(flexlink, tmp_path, monkeypatch):
    def unreachable(self, *args, **kwargs):
        raise RuntimeError("gRPC has been unable to connect")

    monkeypatch.setattr(recording, "check_listening", lambda url: None)  # a viewer there at the start
    monkeypatch.setattr(rr.RecordingStream, "connect_grpc", lambda self, *a, **k: None)
    monkeypatch.setattr(rr.RecordingStream, "flush", unreachable)
    out = flexlink("run", SCENARIOS / "seed004_clamped_chain.toml", "--duration", "0.01", "--connect",
                   "rerun+http://127.0.0.1:1/proxy", "--metrics", "metrics.json")
    assert out.exit_code == 0, out.output
    assert "flexlink: warning: rerun+http://127.0.0.1:1/proxy: cannot send the recording" in out.stderr
    assert (tmp_path / "metrics.json").is_file()


# ---- seeds -----------------------------------------------------------------------------------
def recorded(path: Path) -> dict[str, list]:
    """The sensor series of a recording, by entity path, in time order."""
    out: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        if chunk.entity_path.startswith("/sensors/"):
            batch = chunk.to_record_batch()
            out.setdefault(chunk.entity_path, []).extend(
                zip(batch.column("sim_time").to_pylist(), batch.column("Scalars:scalars").to_pylist()))
    return {k: sorted(v) for k, v in out.items()}


def test_same_seed_is_byte_identical_and_another_seed_differs(flexlink, tmp_path):
    runs = {}
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        out = flexlink("run", PD, "--duration", "0.2", "--set", f"simulation.seed={seed}", "--save", f"{name}.rrd")
        assert out.exit_code == 0, out.output
        runs[name] = ((tmp_path / f"{name}.metrics.json").read_bytes(), recorded(tmp_path / f"{name}.rrd"))
    assert runs["a"][0] == runs["b"][0] and runs["a"][1] == runs["b"][1]
    a, c = json.loads(runs["a"][0])["metrics"], json.loads(runs["c"][0])["metrics"]
    assert a["vibration.gauge_045.rms"] != c["vibration.gauge_045.rms"]
    assert runs["a"][1]["/sensors/gauge_045"] != runs["c"][1]["/sensors/gauge_045"]
    assert runs["a"][1]["/sensors/hub_angle"] == runs["c"][1]["/sensors/hub_angle"]  # no noise on the encoder


def test_noise_is_what_the_scenario_documents():
    """The gauge noise is white with the documented 1 mV rms: the difference of two seeds' gauge
    signals has std sqrt(2) x 1 mV (2000 samples: within 10 %)."""
    exp = Experiment.from_file(PD)
    a = exp.run(2.0, seed=1)["sensors/gauge_045"]
    b = exp.run(2.0, seed=2)["sensors/gauge_045"]
    assert np.std(a - b) == pytest.approx(np.sqrt(2) * 1e-3, rel=0.1)
