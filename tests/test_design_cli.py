"""`flexlink synthesize` and `flexlink identify` from the console script: the controller file the
statespace kind reads, the JSON reports, and one-line errors that leave no file behind."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from conftest import SCENARIOS, build

FLEXLINK = str(Path(sys.executable).with_name("flexlink"))
SEED001 = SCENARIOS / "seed001_single_link_pid_chain.toml"


def run(*args):
    return subprocess.run([FLEXLINK, *map(str, args)], capture_output=True, text=True, timeout=600)


def test_synthesize_writes_a_controller_for_the_statespace_kind(tmp_path):
    out = run("synthesize", SEED001, "--method", "lsdp", "-o", tmp_path / "k.npz", "--rate", 1000, "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["epsilon"] >= 0.2 and report["checks"]["unstable_vertices"] == 0
    assert len(report["ranges"]) == 9
    with np.load(tmp_path / "k.npz") as k:
        assert float(k["dt"]) == 1e-3 and k["A"].shape == (report["order"], report["order"])


def test_synthesize_bad_method_is_one_line_and_writes_nothing(tmp_path):
    out = run("synthesize", SEED001, "--method", "lqg", "-o", tmp_path / "k.npz")
    assert out.returncode == 2 and out.stderr.strip().count("\n") == 0 and "--method lqg" in out.stderr
    assert not list(tmp_path.iterdir())


def test_synthesize_unknown_actuator_names_it(tmp_path):
    out = run("synthesize", SEED001, "--method", "hinf", "--input", "motorx", "-o", tmp_path / "k.npz")
    assert out.returncode == 2 and "--input: no actuator 'motorx'" in out.stderr and "pzt" in out.stderr
    assert not list(tmp_path.iterdir())


COARSE = ["--set", "links.tube.elements=6", "--set", "links.tube.damping_ratios=[0.005, 0.005, 0.005, 0.005, 0.005, 0.005]"]


def test_identify_json_on_a_short_chirp():
    """A 2 s chirp 1-100 Hz on a 6-element tube (the 30 s study is the reproduction): the first
    resonance within 2 % of the model's first mode."""
    out = run("identify", SCENARIOS / "seed003_tube_arx_chain.toml", "--input", "mfc2", "--output", "mfc4",
              "--na", 8, "--nb", 8, "--band", 100, "--duration", 2, "--json", *COARSE,
              "--set", "controllers.chirp.signal.duration=2.0", "--set", "controllers.chirp.signal.f1_hz=100.0")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert {"resonances_hz", "damping", "fit_pct"} <= set(report)
    overrides = [a for a in COARSE if a != "--set"]
    modes, inplane = build("seed003_tube_arx_chain", *overrides).bending_modes("tube")
    assert abs(report["resonances_hz"][0] / modes.hz[inplane[0]] - 1) < 0.02


def test_identify_needs_both_series_on_one_clock():
    out = run("identify", SCENARIOS / "seed003_tube_chirp_chain.toml", "--input", "mfc1", "--output", "mfc4",
              "--na", 4, "--nb", 4, "--duration", 0.01, "--set", "links.tube.elements=6")
    assert out.returncode == 2 and "--output: mfc4 is sampled at" in out.stderr and "record_rate" in out.stderr


def test_identify_design_needs_an_output_file(tmp_path):
    out = run("identify", SCENARIOS / "seed003_tube_arx_chain.toml", "--input", "mfc2", "--output", "mfc2",
              "--na", 4, "--nb", 4, "--design", "lqg")
    assert out.returncode == 2 and out.stderr.strip().count("\n") == 0 and "-o" in out.stderr
    out = run("identify", SCENARIOS / "seed003_tube_arx_chain.toml", "--input", "mfc2", "--output", "mfc2",
              "--na", 4, "--nb", 4, "--design", "place", "-o", tmp_path / "k.npz")
    assert out.returncode == 2 and "--design place" in out.stderr
    assert not list(tmp_path.iterdir())
