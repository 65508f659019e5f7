"""The rerun recording of a run: entity paths, sample counts, and what the 3D and modal frames show."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
import tomli_w
from conftest import SCENARIOS
from rerun.chunk import RrdReader

from flexlink import metrics, recording
from flexlink.analysis import analytic_modes
from flexlink.loop import Experiment

FLEXLINK = str(Path(sys.executable).with_name("flexlink"))
DURATION, CONTROL_RATE, RECORD_RATE, FRAME_RATE, MAGNIFICATION = 0.3, 500, 1000, 100, 20.0
STEP, T0, L = 0.5, 0.05, 0.5

TABLES = f"""
[sensors.enc]
kind = "encoder"
joint = "beam_hub_joint"

[sensors.tach]
kind = "tachometer"
joint = "beam_hub_joint"

[sensors.hub]
kind = "joint"
joint = "beam_hub_joint"

[sensors.tip]
kind = "tip_position"
link = "beam"

[sensors.sg]
kind = "strain_gauge"
link = "beam"
x = 0.045
K_s = 1.0

[actuators.motor]
kind = "motor"
joint = "beam_hub_joint"

[controllers.pd]
kind = "pid"
rate = {CONTROL_RATE}
inputs = ["enc", "tach"]
outputs = ["motor"]
kp = 2.0
kd = 0.2
reference = {{ kind = "step", amplitude = {STEP}, t0 = {T0} }}

[recording]
rate = {FRAME_RATE}
magnification = {MAGNIFICATION}
"""


def samples(rate: float) -> int:
    return int(round(DURATION * rate)) + 1


def hub_scenario(folder: Path) -> Path:
    """Mohamed 2005's beam on a free hub (I_h = 0.01 kg m^2) under a PD step, fully instrumented."""
    data = tomllib.loads((SCENARIOS / "seed004_clamped_chain.toml").read_text())
    data["name"] = "hub_step"
    data["links"]["beam"]["root"] = {"kind": "hub", "inertia": 0.01}
    data["simulation"] = {"record_rate": RECORD_RATE}
    path = folder / "hub_step.toml"
    path.write_text(tomli_w.dumps(data) + TABLES)
    return path


def read(path: Path) -> dict[str, list[pa.RecordBatch]]:
    out: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches, component: str) -> tuple[np.ndarray, list]:
    """(sim_time [s], values) of a component, in time order."""
    t = np.concatenate([b.column("sim_time").cast(pa.int64()).to_numpy() for b in batches]) / 1e9
    values = [v for b in batches for v in b.column(component).to_pylist()]
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


def scalars(batches) -> tuple[np.ndarray, np.ndarray]:
    t, v = column(batches, "Scalars:scalars")
    return t, np.array([x[0] for x in v])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recording")
    out = subprocess.run([FLEXLINK, "run", str(hub_scenario(folder)), "--save", str(folder / "run.rrd"),
                          "--duration", str(DURATION)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return folder, read(folder / "run.rrd")


def test_documented_entity_paths_with_their_sample_counts(run):
    folder, rrd = run
    control, record, frames = samples(CONTROL_RATE), samples(RECORD_RATE), samples(FRAME_RATE)
    expected = {
        "/sensors/enc": control, "/sensors/tach": control,  # read by the controller: its rate
        "/sensors/hub": record, "/sensors/tip": record, "/sensors/sg": record,  # simulation.record_rate
        "/actuators/motor": control, "/controllers/pd/reference": control, "/controllers/pd/error": control,
        "/world/links/beam": frames, **{f"/links/beam/modal/q{i}": frames for i in (1, 2, 3)},
        "/spectrum/sg": 1, "/spectrum/tip": 1, "/metrics": 1,
    }
    counts = {path: sum(b.num_rows for b in rrd[path]) for path in expected if path in rrd}
    assert counts == expected
    t, _ = column(rrd["/world/links/beam"], "LineStrips3D:strips")
    assert np.allclose(t, np.arange(frames) / FRAME_RATE, atol=1e-9)
    (bars,) = rrd["/spectrum/sg"][0].column("BarChart:values").to_pylist()[0]
    # single-sided spectrum of the full-rate series, bins k / (N dt) up to the band of the modes
    exp = Experiment.from_file(hub_scenario(folder))
    band = recording.SPECTRUM_BAND * analytic_modes(exp.rig, "beam").hz.max()
    assert bars["shape"] == [int(band * record / RECORD_RATE) + 1]
    (marks,) = rrd["/spectrum/sg/modes"][0].column("BarChart:abscissa").to_pylist()[0]
    modes = analytic_modes(exp.rig, "beam").hz
    assert np.allclose(marks["buffer"], modes[modes <= band], rtol=1e-6)  # the link's analytic modes, marked
    text = rrd["/metrics"][0].column("TextDocument:text").to_pylist()[0][0]
    assert "step.pd.overshoot_pct" in text and "vibration.tip.peaks_hz" in text
    report = json.loads((folder / "run.metrics.json").read_text())
    assert report["scenario"] == "hub_step" and report["duration"] == DURATION
    assert report["metrics"]["effort.motor.peak"] == pytest.approx(2.0 * STEP)  # kp * step, at t0


def test_reference_is_the_step_and_error_is_reference_minus_measured(run):
    _, rrd = run
    t, r = scalars(rrd["/controllers/pd/reference"])
    _, e = scalars(rrd["/controllers/pd/error"])
    te, enc = scalars(rrd["/sensors/enc"])
    assert np.array_equal(r, np.where(t >= T0, STEP, 0.0))
    assert np.allclose(t, te) and np.allclose(e, r - enc)


def test_centre_line_tip_is_the_magnified_tip_deflection(run):
    """In the hub's frame (angle theta about z), the drawn tip sits MAGNIFICATION w(L) off the
    undeformed line, w(L) read by the tip-position sensor at the same instants."""
    _, rrd = run
    t, strips = column(rrd["/world/links/beam"], "LineStrips3D:strips")
    tip = np.array([s[0][-1] for s in strips])
    ts, theta = scalars(rrd["/sensors/hub"])
    _, w = scalars(rrd["/sensors/tip"])
    at = np.searchsorted(ts, t - 1e-9)
    theta, w = theta[at], w[at]
    lateral = -np.sin(theta) * tip[:, 0] + np.cos(theta) * tip[:, 1]
    assert np.abs(w).max() > 0.01  # the step bends the beam by centimetres
    assert np.allclose(lateral / MAGNIFICATION, w, atol=1e-5 * np.abs(w).max())  # float32 points


def test_modal_coordinates_rebuild_the_tip_deflection(run, tmp_path):
    """w(L) = sum_i q_i (phi_i(L) - phi_i'(0) L) in the hub's rotating frame (hub modes include
    the rotation phi_i'(0)); three modes carry the step response to within 1 %."""
    _, rrd = run
    modes = analytic_modes(Experiment.from_file(hub_scenario(tmp_path)).rig, "beam")
    t, q1 = scalars(rrd["/links/beam/modal/q1"])
    q = np.column_stack([q1] + [scalars(rrd[f"/links/beam/modal/q{i}"])[1] for i in (2, 3)])
    ts, w = scalars(rrd["/sensors/tip"])
    w = w[np.searchsorted(ts, t - 1e-9)]
    shape = modes.phi(np.array([L]))[:, 0] - modes.dphi(np.array([0.0]))[:, 0] * L
    assert np.abs(q @ shape - w).max() < 0.01 * np.abs(w).max()
    assert np.abs(q[:, 0]).max() > 10 * np.abs(q[:, 2]).max()  # the first mode dominates


def test_rigid_geoms_ride_on_their_bodies_and_link_geoms_are_left_out(tmp_path):
    exp = Experiment.from_file(hub_scenario(tmp_path))
    box, cyl = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
    exp.rig.spec.body("beam_hub").add_geom(name="rotor", type=box, size=[0.03, 0.02, 0.01], pos=[0.01, 0, 0], density=0)
    exp.rig.spec.worldbody.add_geom(name="base", type=cyl, size=[0.05, 0.02, 0], pos=[0, 0, -0.05], density=0)
    exp.rig.recompile()
    path = tmp_path / "geoms.rrd"
    with recording.record(exp, save=path) as rec:
        result = exp.run(DURATION, rec.on_sample, rec.on_series)
        rec.finish(result, metrics.evaluate(exp, result))
    rrd = read(path)
    bodies = sorted(p for p in rrd if p.startswith("/world/bodies/"))
    assert bodies == ["/world/bodies/beam_hub", "/world/bodies/beam_hub/rotor", "/world/bodies/world/base"]
    (half,), = rrd["/world/bodies/beam_hub/rotor"][0].column("Boxes3D:half_sizes").to_pylist()
    assert np.allclose(half, [0.03, 0.02, 0.01])
    assert "Cylinders3D:lengths" in rrd["/world/bodies/world/base"][0].schema.names
    t, mats = column(rrd["/world/bodies/beam_hub"], "Transform3D:mat3x3")
    assert len(t) == samples(FRAME_RATE)
    angle = np.array([np.arctan2(m[0][1], m[0][0]) for m in mats])  # column-major: R[1, 0] = sin
    ts, theta = scalars(rrd["/sensors/hub"])
    assert np.allclose(angle, theta[np.searchsorted(ts, t - 1e-9)], atol=1e-6)
