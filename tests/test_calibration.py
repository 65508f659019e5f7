"""``flexlink calibrate`` (flexlink/calibration.py) on synthetic data from hidden parameter values:
recovery within the standard errors it reports, parameters the data cannot see flagged, and bad
target files refused with one line each, nothing written."""

import json
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest
import tomli_w

from flexlink import calibration, rig, scenario
from flexlink.errors import ScenarioError

# an aluminium strip with a tip mass, clamped: three modes at 3, 31 and 96 Hz
BEAM = tomli_w.dumps({"name": "syn", "links": {"beam": {
    "length": 0.5, "elements": 6, "material": {"young": 60e9, "density": 2700},
    "section": {"kind": "rectangle", "thickness": 0.002, "width": 0.02}, "tip": {"kind": "body", "mass": 0.02}}}})
HIDDEN = {"links.beam.tip.mass": 0.05, "links.beam.material.young": 70e9}
FREE = {"links.beam.tip.mass": {"min": 0.005, "max": 0.5, "scale": "log"},
        "links.beam.material.young": {"min": 3e10, "max": 2e11, "scale": "log"}}


@pytest.fixture(scope="module")
def beam(tmp_path_factory):
    path = tmp_path_factory.mktemp("cal") / "syn.toml"
    path.write_text(BEAM)
    return path


@pytest.fixture(scope="module")
def hidden_modes(beam):
    built = rig.build(scenario.load(beam, [f"{k}={v!r}" for k, v in HIDDEN.items()]))
    modes, bending = built.bending_modes("beam")
    return modes.hz[bending[:3]]


def target(frequencies, free=FREE, uncertainty=0.2):
    return calibration.Target.model_validate({
        "measured": [{"link": "beam", "modes": [1, 2, 3], "frequencies_hz": list(frequencies),
                      "uncertainty_pct": uncertainty, "source": "synthetic"}], "free": free})


def test_recovers_hidden_parameters_within_two_standard_errors(beam, hidden_modes):
    """20 seeded trials: the hidden modes with errors drawn uniformly within +-0.2 % (the
    target states 0.2 % as their uncertainty, so the reported standard errors are those of the
    bound, sqrt(3) x the errors' own spread). Every trial puts both parameters within 2
    standard errors of the hidden values, with errors of a few 0.1 %."""
    hidden = np.array(list(HIDDEN.values()))
    for seed in range(20):
        noisy = hidden_modes * (1.0 + 0.002 * np.random.default_rng(seed).uniform(-1.0, 1.0, 3))
        fit = calibration.calibrate(beam, "synthetic.toml", target(noisy))
        assert np.all(np.abs(fit.values - hidden) < 2.0 * fit.stderr), (seed, fit.values, fit.stderr)
        assert np.all(fit.stderr / fit.values < 0.01) and not fit.unidentifiable


def test_flags_parameters_the_data_cannot_see(beam, hidden_modes):
    """Poisson's ratio does not enter a (non-plate) beam's EI: its Jacobian column is zero and
    it is flagged with an unbounded standard error, while the others keep theirs. With E and
    the density both free and no tip mass, the modes see only E / rho: a singular direction,
    and both are flagged."""
    free = FREE | {"links.beam.material.poisson": {"min": 0.2, "max": 0.45}}
    fit = calibration.calibrate(beam, "synthetic.toml", target(hidden_modes, free))
    assert fit.unidentifiable == ["links.beam.material.poisson"]
    assert np.isinf(fit.stderr[2]) and np.all(np.isfinite(fit.stderr[:2]))
    assert fit.values[:2] == pytest.approx(list(HIDDEN.values()), rel=1e-4)
    free = {"links.beam.material.young": FREE["links.beam.material.young"],
            "links.beam.material.density": {"min": 1000.0, "max": 9000.0, "scale": "log"}}
    bare = beam.parent / "bare.toml"
    data = tomllib.loads(BEAM)
    del data["links"]["beam"]["tip"]
    bare.write_text(tomli_w.dumps(data))
    built = rig.build(scenario.load(bare, ["links.beam.material.young=70e9"]))
    modes, bending = built.bending_modes("beam")
    fit = calibration.calibrate(bare, "synthetic.toml", target(modes.hz[bending[:3]], free))
    assert sorted(fit.unidentifiable) == sorted(free)


def flexlink(*args, cwd):
    return subprocess.run([sys.executable, "-m", "flexlink.cli", *args], capture_output=True, text=True, cwd=cwd)


def write_target(path, measured, free):
    lines = ["[[measured]]"] + [f"{k} = {v}" for k, v in measured.items()] + ["[free]"]
    lines += [f'"{k}" = {v}' for k, v in free.items()]
    path.write_text("\n".join(lines) + "\n")


MEASURED = {"link": '"beam"', "modes": "[1, 2]", "frequencies_hz": "[3.2, 31.0]", "uncertainty_pct": "1.0",
            "source": '"synthetic"'}
LOG_MASS = {"links.beam.tip.mass": '{ min = 0.005, max = 0.5, scale = "log" }'}


def test_cli_writes_an_overlay_that_loads(beam, tmp_path):
    """The overlay extends the base with the fitted keys; --json has the documented shape."""
    t = tmp_path / "t.toml"
    write_target(t, MEASURED, LOG_MASS)
    out = tmp_path / "cal.toml"
    run = flexlink("calibrate", str(beam), str(t), "-o", str(out), "--json", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert set(report) >= {"parameters", "residuals_pct", "unidentifiable"}
    value = report["parameters"]["links.beam.tip.mass"]["value"]
    assert set(report["parameters"]["links.beam.tip.mass"]) == {"value", "stderr"}
    calibrated = scenario.load(out)
    assert calibrated.links["beam"].tip.mass == value and calibrated.name == "cal"
    assert "extends = " in out.read_text() and "# fitted" in out.read_text()


BAD = [
    ({"frequencies_hz": "[3.2]"}, LOG_MASS, r"t.toml: measured\[0\]: frequencies_hz has 1 values for 2 modes"),
    ({"link": '"rod"'}, LOG_MASS, r"t.toml: measured\[0\].link: no link 'rod'"),
    ({"modes": "[1, 40]"}, LOG_MASS, r"t.toml: measured\[0\].modes: link 'beam' has \d+ in-plane bending modes"),
    ({"frequencies_hz": "[3.2, -1.0]"}, LOG_MASS, r"t.toml: measured\[0\].frequencies_hz\[1\]: Input should be greater than 0"),
    ({}, {"links.beam.tip.mass": '{ min = 0.0, max = 0.5, scale = "log" }'}, r"t.toml: free.links.beam.tip.mass: a log scale needs min > 0"),
    ({}, {"links.beam.tip.mas": "{ min = 0.01, max = 0.5 }"}, r"t.toml: free.links.beam.tip.mas: unknown key"),
    ({}, {"links.rod.length": "{ min = 0.1, max = 0.5 }"}, r"t.toml: free.links.rod.length: no key 'links.rod'"),
    ({"source": None}, LOG_MASS, r"t.toml: measured\[0\].source: Field required"),
]


@pytest.mark.parametrize("measured, free, message", BAD)
def test_bad_targets_are_one_line_errors(beam, tmp_path, measured, free, message):
    t = tmp_path / "t.toml"
    write_target(t, {k: v for k, v in (MEASURED | measured).items() if v is not None}, free)
    with pytest.raises(ScenarioError) as err:
        calibration.calibrate(beam, t)
    assert len(str(err.value).splitlines()) == 1 and re.search(message, str(err.value)), str(err.value)


def test_cli_bad_target_writes_nothing(beam, tmp_path):
    t = tmp_path / "t.toml"
    t.write_text("[[measured]]\nlink = ")
    out = tmp_path / "cal.toml"
    run = flexlink("calibrate", str(beam), str(t), "-o", str(out), cwd=tmp_path)
    assert run.returncode == 2 and not out.exists()
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and re.match(r"flexlink: error: .*t.toml: invalid TOML", lines[0]), run.stderr


def test_flags_a_mass_at_a_modes_node(beam):
    """A point mass at the node of mode 2 (x / L = 0.7834 on a clamped-free beam, Blevins
    table 8-1) does not move in that mode: fitted to mode 2 alone it is flagged; the same mass
    at the tip, fitted to modes 1-3, is determined."""
    data = tomllib.loads(BEAM)
    del data["links"]["beam"]["tip"]
    data["links"]["beam"]["elements"] = 20
    bare = beam.parent / "node.toml"
    bare.write_text(tomli_w.dumps(data))
    free = {"links.beam.masses.0.mass": {"min": 1e-4, "max": 0.05, "scale": "log"}}
    for x, modes, flagged in ((0.7834 * 0.5, [2], True), (0.5, [1, 2, 3], False)):
        built = rig.build(scenario.load(bare, [f"links.beam.masses=[{{ x = {x!r}, mass = 0.01 }}]"]))
        hz, bending = built.bending_modes("beam")
        measured = hz.hz[bending[np.asarray(modes) - 1]]
        t = calibration.Target.model_validate({
            "measured": [{"link": "beam", "modes": modes, "frequencies_hz": list(measured), "uncertainty_pct": 0.2,
                          "source": "synthetic"}],
            "free": free, "fixed": {"links.beam.masses": [{"x": x, "mass": 0.002}]}})
        fit = calibration.calibrate(bare, "synthetic.toml", t)
        assert (fit.unidentifiable == list(free)) is flagged, (x, fit.values, fit.stderr)
