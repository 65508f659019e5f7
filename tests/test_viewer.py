"""What the viewer shows: frame rates that cannot alias the reported modes, a camera that frames
the arm, time series grouped by quantity, spectra limited to the band of the modes."""

from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS

from flexlink import recording
from flexlink.analysis import analytic_modes
from flexlink.loop import Experiment


def experiment(name: str, *overrides: str) -> Experiment:
    return Experiment.from_file(SCENARIOS / f"{name}.toml", list(overrides))


@pytest.mark.parametrize("name", ["seed000_3prr_chirp_chain", "seed004_single_link_pd_chain",
                                  "seed002_lsm_one_link_pd_chain", "seed001_single_link_pid_chain"])
def test_auto_frame_rate_resolves_the_highest_reported_mode_on_sample_instants(name):
    """At least 4 frames per period of the highest reported mode (the 3-PRR's 242 Hz second
    mode: the old 100 Hz frames showed its 75 Hz first mode as a 25 Hz sawtooth), and a whole
    divisor of the fastest sample clock, so every frame is a sample instant."""
    exp = experiment(name)
    highest = max(analytic_modes(exp.rig, link).hz.max() for link in exp.rig.links)
    rate = recording.frame_rate(exp)
    fastest = 1.0 / (exp.clocks[0].period * exp.dt)
    ratio = fastest / rate
    assert rate >= 4 * highest or rate == pytest.approx(fastest)
    assert ratio == pytest.approx(round(ratio), abs=1e-9)
    assert rate < 8 * highest or ratio == 1  # not needlessly fast


def test_explicit_frame_rate_is_kept():
    assert recording.frame_rate(experiment("seed004_single_link_pd_chain", "recording.rate=50")) == 50.0


def test_camera_looks_at_the_arm_from_above_far_enough_to_see_its_reach():
    exp = experiment("seed002_lsm_two_link_pd_chain")
    view = recording.camera(exp)
    position = np.asarray(view.position.as_arrow_array().to_pylist()[0])
    target = np.asarray(view.look_target.as_arrow_array().to_pylist()[0])
    # LSM at qpos0: shoulder at the origin, inner link 0.911 m along x, outer link along +y
    assert 0.0 < target[0] < 0.911 + 0.1 and 0.0 < target[1] < 0.153 + 0.736 + 0.03
    assert position[2] > target[2] and np.linalg.norm(position - target) > 2 * 0.736


def test_series_are_grouped_by_quantity():
    exp = experiment("seed004_single_link_pd_chain")
    views = {v.name: v for v in recording._panels(exp)}
    assert set(views) == {"angle", "angular rate", "strain", "acceleration", "command", "reference and error"}
    strain = str(views["strain"].contents)
    assert all(f"/sensors/gauge_{x}" in strain for x in ("045", "180", "320")) and "hub_angle" not in strain


def test_readme_shows_the_viewer():
    assert (ROOT / "docs" / "viewer.png").stat().st_size < 300_000
    assert "docs/viewer.png" in Path(ROOT / "README.md").read_text()
