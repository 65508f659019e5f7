"""``flexlink run``, ``list`` and ``view``: every shipped scenario runs; bad input gives one line
naming it and leaves nothing under the requested names. In process (``CliRunner``) but for one
run of the installed console script."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SCENARIOS
from typer.testing import CliRunner

from flexlink import cli
from flexlink.loop import Experiment

FLEXLINK = str(Path(sys.executable).with_name("flexlink"))
SCENARIO = SCENARIOS / "seed004_clamped_chain.toml"
SHIPPED = sorted(SCENARIOS.glob("*.toml"))


@pytest.fixture
def flexlink(monkeypatch):
    """Invoke the CLI in process, in a given folder; the result has exit_code, stdout, stderr."""

    def invoke(*args, cwd=None):
        if cwd is not None:
            monkeypatch.chdir(cwd)
        return CliRunner().invoke(cli.app, [str(a) for a in args])

    return invoke


@pytest.mark.parametrize("scenario", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_scenario_runs_and_writes_metrics(flexlink, tmp_path, scenario):
    out = flexlink("run", scenario, "--duration", "0.02", "--save", tmp_path / "run.rrd")
    assert out.exit_code == 0, out.stderr or out.exception
    assert (tmp_path / "run.rrd").stat().st_size > 0
    report = json.loads((tmp_path / "run.metrics.json").read_text())  # beside the recording
    assert report["duration"] == 0.02 and isinstance(report["metrics"], dict)
    assert sorted(os.listdir(tmp_path)) == ["run.metrics.json", "run.rrd"]  # no temporary files left


def test_installed_script_runs_headless_and_writes_nothing_unless_asked(tmp_path):
    """Issue 23: without --save or --metrics a run writes no file (a stray metrics.json was committed once)."""
    out = subprocess.run([FLEXLINK, "run", str(SCENARIO), "--duration", "0.01"], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert os.listdir(tmp_path) == [] and "wrote no file (keep the metrics with --metrics FILE.json)" in out.stdout


# case: tmp folder -> (arguments, text the error must name, path that must not exist afterwards)
BAD = {
    "missing scenario": lambda tmp: (["run", tmp / "nothere.toml", "--save", tmp / "x.rrd"], "nothere.toml", tmp / "x.rrd"),
    "unknown key": lambda tmp: (["run", tmp / "unknown_key.toml", "--save", tmp / "x.rrd"], "simulation.sped", tmp / "x.rrd"),
    "bad --set path": lambda tmp: (["run", SCENARIO, "--set", "links.nothere.elements=3", "--save", tmp / "x.rrd"],
                                   "links.nothere", tmp / "x.rrd"),
    "output folder is a file": lambda tmp: (["run", SCENARIO, "--save", tmp / "a_file" / "x.rrd"], "a_file/x.rrd", None),
    "not a .rrd": lambda tmp: (["run", SCENARIO, "--save", tmp / "x.txt"], "x.txt", tmp / "x.txt"),
    "two outputs, one file": lambda tmp: (["run", SCENARIO, "--save", tmp / "same.rrd", "--metrics", tmp / "same.rrd"],
                                          "--metrics", tmp / "same.rrd"),  # a .json file: never the .rrd
    "two sinks": lambda tmp: (["run", SCENARIO, "--save", tmp / "x.rrd", "--spawn"], "--spawn", tmp / "x.rrd"),
    "missing recording": lambda tmp: (["view", tmp / "nothere.rrd"], "nothere.rrd", None),
    "missing --dir": lambda tmp: (["list", "--dir", tmp / "nofolder"], "nofolder", None),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gives_one_line_naming_it(flexlink, tmp_path, case):
    (tmp_path / "a_file").write_text("")
    (tmp_path / "unknown_key.toml").write_text(SCENARIO.read_text() + "\n[simulation]\nsped = 2\n")
    args, named, absent = BAD[case](tmp_path)
    out = flexlink(*args, cwd=tmp_path)
    assert out.exit_code != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flexlink: error:") and named in lines[0], out.stderr
    assert absent is None or not absent.exists()
    assert not (tmp_path / "metrics.json").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_output_folder(flexlink, tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    out = flexlink("run", SCENARIO, "--save", folder / "x.rrd")
    assert out.exit_code != 0 and "x.rrd" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert os.listdir(folder) == []


def test_failure_during_the_run_leaves_no_recording(flexlink, tmp_path, monkeypatch):
    def broken(self, duration=None, on_sample=None, on_series=None, seed=None):
        on_sample(0.0, self.rig.data)  # a frame is already written to the temporary file
        raise RuntimeError("physics diverged")

    monkeypatch.setattr(Experiment, "run", broken)
    result = flexlink("run", SCENARIO, "--save", tmp_path / "x.rrd")
    assert isinstance(result.exception, RuntimeError)
    assert os.listdir(tmp_path) == []


def test_list_shows_every_shipped_scenario_with_its_description(flexlink):
    out = flexlink("list", "--dir", SCENARIOS)
    assert out.exit_code == 0, out.stderr
    lines = {Path(line.split()[0]).name: line for line in out.stdout.splitlines()}  # paths that run from here
    assert sorted(lines) == [p.name for p in SHIPPED]
    assert "spring-steel beam" in lines["seed004_clamped_chain.toml"]


def test_list_defaults_to_the_repository_scenarios(flexlink, tmp_path):
    out = flexlink("list", cwd=tmp_path)  # no ./scenarios here: the package's repository's
    assert out.exit_code == 0 and all(p.name in out.stdout for p in SHIPPED)
