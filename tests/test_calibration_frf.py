"""``flexlink calibrate`` with frequency-response targets (``[[response]]``, flexlink/calibration.py)
against the closed-form modal FRF of an Euler-Bernoulli cantilever with a tip mass, built from
flexlink/analytic.py's exact (mass-normalised) modes: the model's gain and phase at each
resonance, and a hidden tip mass and shaker force constant recovered from analytic FRF points."""

import json
import re

import numpy as np
import pytest
import tomli_w

from flexlink import analytic, calibration, lti, scenario
from flexlink.errors import ScenarioError
from flexlink.loop import Experiment

# Mohamed 2005's spring-steel strip (seed 004), clamped, with a tip mass; a shaker at the tip and
# a massless accelerometer there; the damping ratios those of seed004_clamped_chain.toml
ZETA = [0.005, 0.0036, 0.003]
RIG = {"name": "frf", "links": {"beam": {
    "discretization": "chain", "length": 0.5, "elements": 20, "modes": 3, "damping_ratios": ZETA,
    "material": {"young": 209e9, "density": 7850, "poisson": 0.3},
    "section": {"kind": "rectangle", "thickness": 0.001, "width": 0.02},
    "root": {"kind": "clamped"}, "tip": {"kind": "body", "mass": 0.01}}},
    "actuators": {"shaker": {"kind": "exciter", "link": "beam", "x": 0.5}},
    "sensors": {"tip": {"kind": "accelerometer", "link": "beam", "mass": False}}}
TERMS = 8  # the modal sum's terms; modes 4-8 take mode 3's damping ratio (they are far off resonance)
HIDDEN = {"links.beam.tip.mass": 0.02, "actuators.shaker.gain": 2.5}  # kg, N per unit command
FREE = {"links.beam.tip.mass": {"min": 0.002, "max": 0.2, "scale": "log"},
        "actuators.shaker.gain": {"min": 0.5, "max": 10.0, "scale": "log"}}
# off the resonances (there the gain hangs on the damping and on 0.01 % of frequency)
POINTS_HZ = [0.5, 1.0, 1.5, 3.0, 5.0, 8.0, 12.0, 15.0, 22.0, 30.0, 40.0]


def exact_modes(mass: float) -> analytic.Modes:
    spec = scenario.validate(RIG, "frf.toml").links["beam"]
    return analytic.modes(spec.bare_beam(), analytic.Clamped(), analytic.TipBody(mass), TERMS)


def accelerance(mass: float, hz, gain: float = 1.0, zeta=ZETA) -> np.ndarray:
    """Tip acceleration per shaker command: A = -omega^2 gain sum_r phi_r(L)^2 / (omega_r^2 -
    omega^2 + 2 j zeta_r omega_r omega) (modal superposition, mass-normalised modes; Ewins 2000,
    Modal Testing, eq. 2.69 times -omega^2)."""
    m = exact_modes(mass)
    phi_tip = m.phi(np.array([0.5]))[:, 0]
    zeta = np.array(list(zeta) + [zeta[-1]] * (TERMS - len(zeta)))
    w = 2 * np.pi * np.asarray(hz, float)[:, None]
    return -w[:, 0] ** 2 * gain * np.sum(phi_tip**2 / (m.omega**2 - w**2 + 2j * zeta * m.omega * w), axis=1)


@pytest.fixture(scope="module")
def rig_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("frf") / "frf.toml"
    path.write_text(tomli_w.dumps(RIG))
    return path


def response(hz, h, phase=True, uncertainty=1.0):
    table = {"input": "shaker", "output": "tip.y", "frequencies_hz": list(map(float, hz)),
             "gain": np.abs(h).tolist(), "uncertainty_pct": uncertainty, "source": "analytic"}
    if phase:
        table |= {"phase_deg": np.degrees(np.angle(h)).tolist(), "phase_uncertainty_deg": 1.0}
    return table


def test_gain_at_each_resonance_is_the_modal_peak(rig_path):
    """At its own natural frequencies the model's accelerance matches the exact modal sum at the
    exact ones: gain within 0.5 % (measured 0.001 / 0.008 / 0.26 % for modes 1-3), phase within
    1 deg (0.00 / 0.01 / 0.66 deg); the sum there is the single-mode peak j phi_r(L)^2 / (2 zeta_r)
    within 0.05 % (Ewins 2000 sec. 2.3: the other modes' share at resonance is small)."""
    free = {"links.beam.tip.mass": FREE["links.beam.tip.mass"]}
    probe = calibration.Target.model_validate({"response": [response([1.0], np.ones(1))], "free": free})
    model = calibration.Model(rig_path, probe, "t.toml")
    modes, bending = model._experiment(model.data({})).rig.bending_modes("beam")
    hz = modes.hz[bending[:3]]
    exact = exact_modes(0.01)
    a = accelerance(0.01, exact.hz[:3])
    assert np.abs(a) == pytest.approx(exact.phi(np.array([0.5]))[:3, 0] ** 2 / (2 * np.array(ZETA)), rel=5e-4)
    target = calibration.Target.model_validate({"response": [response(hz, np.ones(3))], "free": free})
    gain, phase = np.split(calibration.Model(rig_path, target, "t.toml").predict({}), 2)
    assert hz == pytest.approx(exact.hz[:3], rel=2e-3)
    assert gain == pytest.approx(np.abs(a), rel=5e-3)
    assert phase == pytest.approx(np.degrees(np.angle(a)), abs=1.0)


@pytest.fixture(scope="module")
def fit(rig_path):
    h = accelerance(HIDDEN["links.beam.tip.mass"], POINTS_HZ, HIDDEN["actuators.shaker.gain"])
    modes = exact_modes(HIDDEN["links.beam.tip.mass"]).hz[:3]
    target = calibration.Target.model_validate({
        "measured": [{"link": "beam", "modes": [1, 2, 3], "frequencies_hz": modes.tolist(), "uncertainty_pct": 0.5,
                      "source": "analytic"}],
        "response": [response(POINTS_HZ, h)], "free": FREE})
    return calibration.calibrate(rig_path, "t.toml", target)


def test_recovers_tip_mass_and_force_constant_from_exact_frf(fit):
    """The exact FRF at 11 points off resonance (1 % gain, 1 deg phase) and the exact natural
    frequencies (0.5 %), fitted from 10 g and unit gain: 20 g and 2.5 N recovered within 0.1 %
    (the 20-element chain's own error; measured 0.003 %) and within 2 standard errors (0.6 and
    0.4 %); every datum within its uncertainty."""
    hidden = np.array(list(HIDDEN.values()))
    assert fit.values == pytest.approx(hidden, rel=1e-3)
    assert np.all(np.abs(fit.values - hidden) < 2 * fit.stderr), (fit.values, fit.stderr)
    assert not fit.unidentifiable and not fit.beyond_uncertainty


def test_recovers_a_damping_ratio_from_the_resonance_peak(rig_path):
    """Gain and phase at mode 1's exact frequency and its half-power points f_1 (1 -+ zeta_1)
    (Ewins 2000 sec. 4.3) of the exact FRF with zeta_1 = 0.8 % (the scenario's 0.5 %): the fit of
    ``links.beam.damping_ratios.0`` recovers it within 0.5 % (measured 0.001 %)."""
    zeta = [0.008, *ZETA[1:]]
    f1 = exact_modes(0.01).hz[0]
    hz = f1 * np.array([1 - zeta[0], 1.0, 1 + zeta[0]])
    target = calibration.Target.model_validate({
        "response": [response(hz, accelerance(0.01, hz, zeta=zeta))],
        "free": {"links.beam.damping_ratios.0": {"min": 1e-3, "max": 0.05, "scale": "log"}}})
    fit = calibration.calibrate(rig_path, "t.toml", target)
    assert fit.values[0] == pytest.approx(zeta[0], rel=5e-3)
    assert abs(fit.values[0] - zeta[0]) < 2 * fit.stderr[0] and not fit.beyond_uncertainty


def test_fit_record_names_the_response_data(fit, rig_path, tmp_path):
    text = calibration.overlay(fit, rig_path, tmp_path / "t.toml", tmp_path / "cal.toml", "cal")
    assert re.search(r"# +shaker -> tip.y gain at 30 Hz = [\d.]+ \+- [\d.]+: [\d.]+ -> [\d.]+ \([+-][\d.]+ %", text)
    assert re.search(r"# +shaker -> tip.y phase at 30 Hz = .* deg \([+-][\d.]+ deg", text)
    report = json.loads(json.dumps(fit.summary(), allow_nan=False))
    phases = [r["quantity"] == "phase_deg" for r in report["data"]]
    assert [p is None for p in report["residuals_pct"]] == phases and sum(phases) == len(POINTS_HZ)


def write(path, table, free='"links.beam.tip.mass" = { min = 0.002, max = 0.2 }'):
    lines = ["[[response]]"] + [f"{k} = {json.dumps(v)}" for k, v in table.items()] + ["[free]", free]
    path.write_text("\n".join(lines) + "\n")


GOOD = {"input": "shaker", "output": "tip.y", "frequencies_hz": [1.0, 2.0], "gain": [5.0, 20.0],
        "uncertainty_pct": 1.0, "source": "x"}
BAD = [
    ({"input": "motor"}, r"t.toml: response\[0\].input: no actuator 'motor' in .*frf.toml \(actuators: shaker\)"),
    ({"output": "tip.x"}, r"t.toml: response\[0\].output: no sensor channel 'tip.x' in .*\(channels: tip.y\)"),
    ({"gain": [5.0]}, r"t.toml: response\[0\]: gain has 1 values for 2 frequencies"),
    ({"phase_deg": [1.0, 2.0, 3.0]}, r"t.toml: response\[0\]: phase_deg has 3 values for 2 frequencies"),
    ({"gain": [5.0, -1.0]}, r"t.toml: response\[0\].gain\[1\]: Input should be greater than 0"),
]


@pytest.mark.parametrize("change, message", BAD)
def test_bad_response_tables_are_one_line_errors(rig_path, tmp_path, change, message):
    t = tmp_path / "t.toml"
    write(t, GOOD | change)
    with pytest.raises(ScenarioError) as err:
        calibration.calibrate(rig_path, t)
    assert len(str(err.value).splitlines()) == 1 and re.search(message, str(err.value)), str(err.value)


def test_a_target_without_data_is_refused(tmp_path):
    t = tmp_path / "t.toml"
    t.write_text('[free]\n"links.beam.tip.mass" = { min = 0.002, max = 0.2 }\n')
    with pytest.raises(ScenarioError, match=r"t.toml: .*give measured data: \[\[measured\]\] .* or \[\[response\]\]"):
        calibration.load_target(t)


def test_a_response_csv_is_read_beside_the_target(tmp_path):
    h = accelerance(0.02, POINTS_HZ)
    rows = "\n".join(f"{f!r},{float(abs(v))!r},{float(np.degrees(np.angle(v)))!r}" for f, v in zip(POINTS_HZ, h))
    (tmp_path / "frf.csv").write_text("# exact FRF\nfrequency_hz, gain, phase_deg\n" + rows + "\n")
    t = tmp_path / "t.toml"
    write(t, {"input": "shaker", "output": "tip.y", "csv": "frf.csv", "uncertainty_pct": 1.0, "source": "x"})
    inline = calibration.Target.model_validate({"response": [response(POINTS_HZ, h)], "free": {
        "links.beam.tip.mass": {"min": 0.002, "max": 0.2}}}).response[0]
    read = calibration.load_target(t).response[0]
    assert read.frequencies_hz == inline.frequencies_hz and read.gain == pytest.approx(inline.gain, rel=1e-15)
    assert read.phase_deg == pytest.approx(inline.phase_deg, abs=1e-12)


CSV_BAD = [
    ("frequency_hz,phase_deg\n1,2\n", r"response\[0\].csv: frf.csv: line 1: the header must name frequency_hz, gain"),
    ("frequency_hz,gain\n1,2\n3,x\n", r"response\[0\].csv: frf.csv: line 3: needs 2 finite numbers, got '3,x'"),
    ("frequency_hz,gain\n", r"response\[0\].csv: frf.csv: has no data rows"),
    (None, r"response\[0\].csv: frf.csv: cannot read: No such file"),
]


@pytest.mark.parametrize("text, message", CSV_BAD)
def test_bad_response_csvs_are_one_line_errors(tmp_path, text, message):
    if text is not None:
        (tmp_path / "frf.csv").write_text(text)
    t = tmp_path / "t.toml"
    write(t, {"input": "shaker", "output": "tip.y", "csv": "frf.csv", "uncertainty_pct": 1.0, "source": "x"})
    with pytest.raises(ScenarioError) as err:
        calibration.load_target(t)
    assert len(str(err.value).splitlines()) == 1 and re.search(r"t.toml: " + message, str(err.value)), str(err.value)


def test_a_csv_and_inline_data_together_are_refused(tmp_path):
    (tmp_path / "frf.csv").write_text("frequency_hz,gain\n1,2\n")
    t = tmp_path / "t.toml"
    write(t, GOOD | {"csv": "frf.csv"})
    with pytest.raises(ScenarioError, match=r"t.toml: response\[0\].csv: give the data in the CSV or as frequencies_hz, gain, not both"):
        calibration.load_target(t)


def test_a_channel_the_input_cannot_reach_is_refused(rig_path, tmp_path):
    """A longitudinal accelerometer axis sees nothing of a transverse force in the linear model."""
    data = RIG | {"sensors": {"tip": {"kind": "accelerometer", "link": "beam", "mass": False, "axes": ["y", "x"]}}}
    path = tmp_path / "xy.toml"
    path.write_text(tomli_w.dumps(data))
    t = tmp_path / "t.toml"
    write(t, GOOD | {"output": "tip.x"})
    with pytest.raises(ScenarioError, match=r"t.toml: response\[0\]: 'shaker' does not reach 'tip.x'"):
        calibration.calibrate(path, t)


def test_a_dotted_channel_linearises_under_an_underscored_label(rig_path):
    """python-control forbids '.' in signal names: lti.linearize labels tip.y as tip_y."""
    assert lti.linearize(Experiment(scenario.load(rig_path)), ["shaker"], ["tip.y"]).output_labels == ["tip_y"]
