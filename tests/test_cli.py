"""The installed console script: modes, export, and one-line errors for bad scenarios."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest
import tomli_w
from conftest import SCENARIOS

from flexlink import modal

FLEXLINK = str(Path(sys.executable).with_name("flexlink"))
SCENARIO = SCENARIOS / "seed004_clamped_chain.toml"


def run(*args):
    return subprocess.run([FLEXLINK, *map(str, args)], capture_output=True, text=True, timeout=300)


def test_modes_json_schema():
    out = run("modes", SCENARIO, "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    row = report["links"]["beam"]
    assert row["discretization"] == "chain" and row["elements"] == 20
    for key in ("model_hz", "analytic_hz", "error_pct", "damping_ratio"):
        assert len(row[key]) == 3
    # the analytic column is the textbook clamped-free beam: f1 = 1.875104^2/(2 pi L^2) sqrt(EI/mu)
    EI, mu, L = 209e9 * 0.02 * 0.001**3 / 12, 7850 * 0.02 * 0.001, 0.5
    assert row["analytic_hz"][0] == pytest.approx(1.875104**2 / (2 * np.pi * L**2) * np.sqrt(EI / mu), rel=1e-6)


def test_modes_table_prints():
    out = run("modes", SCENARIO)
    assert out.returncode == 0 and "reference Hz" in out.stdout


def test_export_loads_in_stock_mujoco_with_same_modes(tmp_path):
    target = tmp_path / "model.xml"
    out = run("export", SCENARIO, "-o", target)
    assert out.returncode == 0, out.stderr
    model = mujoco.MjModel.from_xml_path(str(target))
    exported = modal.model_modes(modal.linearise(model, np.arange(model.nv)))
    report = json.loads(run("modes", SCENARIO, "--json").stdout)["links"]["beam"]
    # MuJoCo's MJCF writer keeps 6 significant digits, which bounds the agreement
    assert np.allclose(exported.hz[:3], report["model_hz"], rtol=1e-5)
    assert np.allclose(exported.damping_ratio[:3], report["damping_ratio"], rtol=1e-5)


BAD = {
    "unknown key": ("[links.beam]\nlenght = 0.5", "links.beam.lenght"),
    "wrong type": ("[links.beam]\nlength = 'long'", "links.beam.length"),
    "negative length": ("[links.beam]\nlength = -0.5", "links.beam.length"),
    "unknown discretization": ("[links.beam]\ndiscretization = 'fem'", "links.beam.discretization"),
    "bad section": ("[links.beam.section]\nthickness = -1", "links.beam.section.thickness"),
    "planar chain": ("[links.beam]\nplanar = true", "links.beam"),
}


def _merge(base: dict, patch: dict) -> dict:
    for key, value in patch.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = value
    return base


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenario_gives_one_line_error(tmp_path, case):
    patch, key = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(_merge(tomllib.loads(SCENARIO.read_text()), tomllib.loads(patch))))
    out = run("modes", path)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert str(path) in lines[0] and key in lines[0], lines[0]


def test_missing_file_and_bad_set_path(tmp_path):
    out = run("modes", tmp_path / "missing.toml")
    assert out.returncode != 0 and "missing.toml" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    out = run("modes", SCENARIO, "--set", "links.nothere.elements=3")
    assert out.returncode != 0 and "links.nothere" in out.stderr
