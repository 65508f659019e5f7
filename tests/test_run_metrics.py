"""``flexlink run`` writes strict JSON: undefined metrics as null with their reasons, and a
warning when the run is too short for a spectrum to resolve the link's modes."""

import json

from conftest import SCENARIOS
from typer.testing import CliRunner

from flexlink import cli


def test_a_short_run_reports_undefined_metrics_and_warns(tmp_path):
    out_file = tmp_path / "m.json"
    out = CliRunner().invoke(cli.app, ["run", str(SCENARIOS / "seed004_single_link_pd_chain.toml"),
                                       "--duration", "0.05", "--metrics", str(out_file)])
    assert out.exit_code == 0, out.output
    report = json.loads(out_file.read_text(), parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    # 0.05 s: the hub is still rising (rise 0.074 s at the full run), so nothing of the step is defined
    assert report["metrics"]["step.hub_pd.settling_time"] is None
    assert "outside the 2 % band" in report["undefined"]["step.hub_pd.settling_time"]
    assert "has not reached the target" in report["undefined"]["step.hub_pd.overshoot_pct"]
    # the first mode (3.3 Hz) needs 2 / 3.3 = 0.6 s of record
    assert len(report["warnings"]) == 1 and "cannot resolve its modes" in report["warnings"][0]
    assert "flexlink: warning:" in out.stderr


def test_a_rigs_analytic_modes_are_computed_once_and_renewed_with_the_model():
    """The metrics, the recording and the sensors share one analytic basis per compiled rig
    (``Rig.derived``); recompiling the model (which may change a hub's inertia) renews it."""
    from flexlink.link_modes import analytic_modes
    from flexlink.loop import Experiment

    rig = Experiment.from_file(SCENARIOS / "seed004_clamped_chain.toml").rig
    modes = analytic_modes(rig, "beam")
    assert analytic_modes(rig, "beam") is modes and analytic_modes(rig, "beam", 2) is not modes
    rig.recompile()
    assert analytic_modes(rig, "beam") is not modes
    assert (analytic_modes(rig, "beam").hz == modes.hz).all()  # same model, same modes


def test_metrics_json_traces_the_result_back_to_its_run(tmp_path, monkeypatch):
    """The scenario file and its SHA-256 (of a copy, so the hash is of what ran), the ``--set``
    overrides in order, the seed they chose, the code version and the git commit of this checkout."""
    import hashlib
    import shutil
    import subprocess

    from flexlink import provenance

    scenario = tmp_path / "pd.toml"
    shutil.copy(SCENARIOS / "seed004_single_link_pd_chain.toml", scenario)
    scenario.write_text(scenario.read_text() + "\n# a local edit changes the hash\n")
    out_file = tmp_path / "m.json"
    overrides = ["simulation.seed=7", "controllers.hub_pd.kp=3.0"]
    out = CliRunner().invoke(cli.app, ["run", str(scenario), "--duration", "0.02", "--metrics", str(out_file),
                                       *(a for o in overrides for a in ("--set", o))])
    assert out.exit_code == 0, out.output
    p = json.loads(out_file.read_text())["provenance"]
    assert p["scenario_path"] == str(scenario)
    assert p["scenario_sha256"] == hashlib.sha256(scenario.read_bytes()).hexdigest()
    assert p["overrides"] == overrides and p["seed"] == 7
    assert p["code_version"] == provenance.code_version() and len(p["code_version"]) == 16
    head = subprocess.run(["git", "-C", str(SCENARIOS.parent), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:
        assert p["git_commit"].removesuffix("-dirty") == head.stdout.strip()
    # outside a git checkout, or without git at all: None, not a failure
    assert provenance.git_commit(tmp_path) is None
    monkeypatch.setenv("PATH", str(tmp_path))
    assert provenance.git_commit.__wrapped__(SCENARIOS.parent) is None
