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


def test_series_are_grouped_by_unit_and_titled_with_it():
    exp = experiment("seed004_single_link_pd_chain")
    views = {v.name: v for v in recording._panels(exp)}
    assert set(views) == {"angle [rad]", "angular rate [rad/s]", "voltage [V]", "acceleration [m/s^2]",
                          "command: torque [N m]", "reference, error [rad]"}
    volts = str(views["voltage [V]"].contents)  # the gauges' bridge output, V = K_s w'' (eq. 1)
    assert all(f"/sensors/gauge_{x}" in volts for x in ("045", "180", "320")) and "hub_angle" not in volts


def test_slider_positions_are_metres_and_modal_coordinates_have_their_panel():
    """The 3-PRR's prismatic joints measure metres (not "angle"), their rates m/s, their servos
    newtons; the modal_coordinate sensors sqrt(kg) m; the IMSC's modal estimates are bus signals."""
    exp = experiment("seed000_3prr_circle_imsc_chain")
    views = {v.name: str(v.contents) for v in recording._panels(exp)}
    assert "angle [rad]" not in views and "angular rate [rad/s]" not in views
    assert all(f"/sensors/slider{i}'" in views["displacement [m]"] for i in (1, 2, 3))
    assert all(f"/sensors/slider{i}_rate" in views["velocity [m/s]"] for i in (1, 2, 3))
    assert "/sensors/link3_q1" in views["modal coordinate [sqrt(kg) m]"]
    assert "/actuators/slider1" in views["command: force [N]"] and "/actuators/link1_a1" in views["command: voltage [V]"]
    assert "/controllers/imsc1/eta1" in views["bus signals (units of their controller)"]
    assert "/controllers/imsc1/link1_a1" not in views["bus signals (units of their controller)"]


def test_panels_fill_their_rows_and_crowded_legends_are_hidden():
    exp = experiment("seed000_3prr_circle_imsc_chain")
    panels = recording._panels(exp)
    rows = recording._rows(panels)
    sizes = [len(r.contents) for r in rows]
    assert sum(sizes) == len(panels) and max(sizes) <= recording.GRID_COLUMNS and max(sizes) - min(sizes) <= 1
    legends = {v.name: "PlotLegend" in v.properties for v in panels}
    assert legends["voltage [V]"] and not legends["displacement [m]"]  # nine patches, three sliders


def test_drawn_beam_is_the_models_line_attached_to_its_hub():
    """Seed 004's beam is clamped at r = 0.075 m from the hub axis (Mohamed 2005): the drawn
    root sits on the rim of the hub disc, r from the hub joint's axis; at rest the drawn line
    passes through every link geom's centre (the model's own bodies), and with magnification 1
    it is the model's line in any state (piece bodies' origins)."""
    import mujoco

    exp = experiment("seed004_single_link_pd_chain")
    model, link = exp.rig.model, exp.rig.links["beam"]
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rest = recording.rest_centerlines(exp.rig)["beam"]
    hub = model.joint("hub").id
    (body, radius), = recording.hub_discs(exp).values()
    assert radius == pytest.approx(0.075) and body == model.jnt_bodyid[hub]

    def check(state, magnification):
        drawn = recording.drawn_centerline(link, state, rest, magnification)
        assert np.linalg.norm(drawn[0] - state.xanchor[hub]) == pytest.approx(0.075, abs=1e-12)
        return drawn

    drawn = check(data, 20.0)
    pieces = [g for g in range(model.ngeom) if model.body(model.geom_bodyid[g]).name.startswith("beam_")]
    seg = drawn[1:] - drawn[:-1]
    for g in pieces:  # distance of each geom centre from the polyline
        p = data.geom_xpos[g]
        u = np.clip(np.einsum("ij,ij->i", p - drawn[:-1], seg) / np.einsum("ij,ij->i", seg, seg), 0, 1)
        assert np.min(np.linalg.norm(drawn[:-1] + u[:, None] * seg - p, axis=1)) < 1e-9
    rng = np.random.default_rng(0)
    data.qpos[:] = model.qpos0 + 0.02 * rng.standard_normal(model.nq)
    mujoco.mj_forward(model, data)
    drawn = check(data, 1.0)
    bodies = [model.body(link.piece_body(j)).id for j in range(len(drawn) - 1)]
    assert np.allclose(drawn[:-1], data.xpos[bodies], atol=1e-12)
    check(data, 20.0)  # the root stays on the hub under any magnification


def test_spectra_in_db_with_the_links_modes_marked():
    exp = experiment("seed004_single_link_pd_chain")
    assert exp.scenario.recording.spectrum_db  # on by default
    assert recording.spectrum_db(np.array([1e-6, 1.0, 0.0, 1e-9])).tolist() == pytest.approx([0.0, 120.0, 0.0, 0.0])
    assert recording.spectrum_unit("V", True) == "[dB re 1 \u00b5V]" and recording.spectrum_unit("V", False) == "[V]"


def test_readme_shows_the_viewer():
    assert (ROOT / "docs" / "viewer.png").stat().st_size < 300_000
    assert "docs/viewer.png" in Path(ROOT / "README.md").read_text()
