"""``flexlink compare``: rows pass or fail on their tolerance, cross-run metrics, bad files."""

import json
import math

import numpy as np
import pytest
from conftest import ROOT, SCENARIOS
from typer.testing import CliRunner

from flexlink import cli, compare, evaluation, metrics, report_text
from flexlink import reproduction as reproduction_file
from flexlink.runner import LinkModes, RunRecord

PD = SCENARIOS / "seed004_single_link_pd_chain.toml"
KP, STEP = 2.0, 0.7853981633974483  # the PD scenario's motor-side K_p and its 45 deg step
FIRST_COMMAND = {"kind": "window", "series": "actuators/drive", "stat": "peak", "t0": 0.0, "t1": 0.0}


def reproduction(tmp_path, rows: str, runs: str | None = None) -> str:
    runs = runs or f"""
[runs.pd]
scenario = "{PD}"
set = ["simulation.duration=0.05"]

[runs.again]
scenario = "{PD}"
duration = 0.05
"""
    path = tmp_path / "rep.toml"
    path.write_text(f'name = "test"\nbaseline = "pd"\n{runs}\n{rows}')
    return str(path)


def invoke(*args):
    return CliRunner().invoke(cli.app, [str(a) for a in args])


ROWS = f"""
# at t = 0 the hub is at rest: the PD command is K_p times the step
[[rows]]
run = "pd"
metric = {{ kind = "window", series = "actuators/drive", stat = "peak", t0 = 0.0, t1 = 0.0 }}
paper = {KP * STEP}
tolerance = {{ rel = 1e-9 }}
source = "the PD law"

[[rows]]
run = "pd"
metric = {{ kind = "window", series = "actuators/drive", stat = "peak", t0 = 0.0, t1 = 0.0 }}
paper = {2 * KP * STEP}
tolerance = {{ rel = 0.1 }}
source = "a deliberately wrong paper value"

# the same deterministic run twice: no reduction
[[rows]]
run = "again"
metric = {{ kind = "reduction", of = "effort.drive.rms" }}
paper = 0.0
tolerance = {{ abs = 1e-9 }}
source = "determinism"
"""


def test_a_wrong_paper_value_fails_its_row_and_strict_exits_1(tmp_path):
    path = reproduction(tmp_path, ROWS)
    out = invoke("compare", path, "--json", "--save", tmp_path / "saved", "--plot", tmp_path / "runs.png")
    assert out.exit_code == 0, out.output
    report = json.loads(out.stdout)
    assert set(report) == {"reproduction", "description", "rows", "passed", "failed", "validation", "calibration",
                           "inputs", "paper_notes", "notes"}
    assert report["reproduction"] == "test" and (report["passed"], report["failed"]) == (2, 1)
    assert report["validation"] == {"passed": 2, "failed": 1} and report["calibration"] == {"passed": 0, "failed": 0}
    right, wrong, same = report["rows"]
    assert set(right) == {"id", "role", "run", "metric", "simulated", "paper", "tolerance", "pass", "reason", "source"}
    assert right["role"] == "validation"
    assert right["simulated"] == pytest.approx(KP * STEP, rel=1e-12) and right["pass"]
    assert not wrong["pass"] and wrong["tolerance"] == {"rel": 0.1}
    assert same["simulated"] == 0.0 and same["pass"] and same["metric"] == "reduction(effort.drive.rms vs pd)"
    assert sorted(p.name for p in (tmp_path / "saved").iterdir()) == ["again.rrd", "pd.rrd", "test.json"]
    assert (tmp_path / "runs.png").read_bytes()[:4] == b"\x89PNG"
    strict = invoke("compare", path, "--strict")
    assert strict.exit_code == 1 and "validation 2 passed, 1 failed" in strict.stdout and "FAIL" in strict.stdout
    # the saved comparison makes a static page without rerunning (the PNG beside it when given)
    (tmp_path / "saved" / "test.png").write_bytes((tmp_path / "runs.png").read_bytes())
    page = invoke("report", tmp_path / "saved" / "test.json", "-o", tmp_path / "page")
    assert page.exit_code == 0, page.output
    text = (tmp_path / "page" / "index.html").read_text()
    assert text.startswith("<!DOCTYPE html>") and "validation 2 passed, 1 failed; calibration 0 passed" in text
    assert '<img src="test.png"' in text and (tmp_path / "page" / "test.png").read_bytes()[:4] == b"\x89PNG"


def test_a_row_without_tolerance_is_reported_and_neither_passes_nor_fails(tmp_path):
    """Figures that follow from values the paper omits (the hub-angle paper's efforts) are set beside the
    paper's number, not gated: --strict does not fail on them."""
    row = f"""
[[rows]]
run = "pd"
metric = {{ kind = "window", series = "actuators/drive", stat = "peak", t0 = 0.0, t1 = 0.0 }}
paper = {3 * KP * STEP}
reason = "the paper's gains are in other units"
source = "reported only"
"""
    path = reproduction(tmp_path, row)
    report = json.loads(invoke("compare", path, "--json").stdout)
    (only,) = report["rows"]
    assert only["pass"] is None and only["tolerance"] is None and only["simulated"] == pytest.approx(KP * STEP)
    assert only["reason"] == "the paper's gains are in other units"
    assert (report["passed"], report["failed"]) == (0, 0)
    strict = invoke("compare", path, "--strict")
    assert strict.exit_code == 0 and "reported" in strict.stdout
    unreasoned = reproduction(tmp_path, row.replace('reason = "the paper\'s gains are in other units"\n', ""))
    out = invoke("compare", unreasoned)
    assert out.exit_code == 2 and "rows[0]: reason: a row without tolerance says why" in out.stderr, out.stderr


@pytest.mark.parametrize("rows, key", [
    ('[[rows]]\nrun = "nope"\nmetric = "effort.drive.rms"\npaper = 1\ntolerance = { rel = 0.1 }\nsource = "x"',
     "rows[0].run: no run 'nope'"),
    ('[[rows]]\nrun = "pd"\nmetric = "effort.drive.rms"\npaper = 1\ntolerance = { rel = 0.1 }', "rows[0].source: Field required"),
    ('[[rows]]\nrun = "pd"\nmetric = "effort.drive.rms"\npaper = 1\ntolerance = {}\nsource = "x"', "rows[0].tolerance: give at least one"),
    ('[[rows]]\nrun = "pd"\nmetric = { kind = "window", series = "x", stat = "median" }\npaper = 1\ntolerance = { rel = 0.1 }\nsource = "x"',
     "rows[0].metric.stat"),
    ('[[rows]]\nrun = "pd"\nmetric = "no.such.metric"\npaper = 1\ntolerance = { rel = 0.1 }\nsource = "x"',
     "rows[0].metric: no metric 'no.such.metric' in run pd"),
    ('[[rows]]\nrun = "pd"\nmetric = { kind = "window", series = "sensors/nothing" }\npaper = 1\ntolerance = { rel = 0.1 }\nsource = "x"',
     "rows[0].metric: no series 'sensors/nothing' in run pd"),
])
def test_a_bad_reproduction_is_one_line_naming_file_and_key(tmp_path, rows, key):
    path = reproduction(tmp_path, rows, runs=f'[runs.pd]\nscenario = "{PD}"\nduration = 0.01\n')
    out = invoke("compare", path)
    assert out.exit_code == 2 and out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"flexlink: error: {path}: {key}"), lines


def test_a_missing_scenario_or_a_bad_override_is_named_by_its_run(tmp_path):
    path = reproduction(tmp_path, ROWS, runs='[runs.pd]\nscenario = "missing.toml"\n[runs.again]\nscenario = "missing.toml"\n')
    out = invoke("compare", path)
    assert out.exit_code == 2 and "runs.pd.scenario: no such file" in out.stderr
    path = reproduction(tmp_path, ROWS, runs=f'[runs.pd]\nscenario = "{PD}"\nset = ["links.beam.length=-1"]\n'
                                             f'[runs.again]\nscenario = "{PD}"\nduration = 0.01\n')
    out = invoke("compare", path)
    assert out.exit_code == 2 and len(out.stderr.strip().splitlines()) == 1
    assert f"{path}: runs.pd: {PD}: links.beam.length: Input should be greater than 0" in out.stderr


def test_tolerances():
    assert reproduction_file.Tolerance(rel=0.3).passes(1.29, 1.0) and not reproduction_file.Tolerance(rel=0.3).passes(1.31, 1.0)
    assert reproduction_file.Tolerance(abs=2).passes(0.2, 2.2) and not reproduction_file.Tolerance(abs=2).passes(4.3, 2.2)
    assert reproduction_file.Tolerance(min=90).passes(90.0, 100) and not reproduction_file.Tolerance(min=90).passes(89.9, 100)
    assert reproduction_file.Tolerance(max=0.5).passes(0.0, 0.04) and not reproduction_file.Tolerance(max=0.5).passes(0.6, 0.04)
    assert not reproduction_file.Tolerance(rel=1.0).passes(None, 1.0)  # undefined fails
    assert report_text.tolerance(reproduction_file.Tolerance(rel=0.3, min=0)) == "±30 %, >= 0"


def test_the_shipped_reproductions_load():
    for path in sorted((ROOT / "reproductions").glob("*.toml")):
        loaded = reproduction_file.load(path)
        assert all(loaded.scenario_path(r).is_file() for r in loaded.reproduction.runs)
        assert not math.isnan(sum(r.paper for r in loaded.reproduction.rows if isinstance(r.paper, float)))
    # issue 17: the stated results each have a row; the hub-angle paper's gated on their order and sign
    rows = {p.stem: reproduction_file.load(p).reproduction.rows for p in (ROOT / "reproductions").glob("seed00?.toml")}
    gated = {name: sum(r.tolerance is not None or r.reason is None for r in rs) for name, rs in rows.items()}
    assert len(rows["seed004"]) >= 30 and len(rows["seed002"]) >= 14 and gated["seed001"] >= 6
    assert len(rows["seed003"]) >= 6 and len(rows["seed000"]) >= 4


def synthetic_run(name: str, amplitude_late: float) -> evaluation.RunData:
    """A run whose channel "sensors/x" is 1.0 sin(2 pi 5 t) + 0.2 sin(2 pi 31 t) over 0-2 s and
    ``amplitude_late`` times that over 2-4 s, sampled at 1 kHz; the model's modes 5.1 / 30 Hz."""
    from flexlink.loop import Result, Series

    t = np.arange(0, 4, 1e-3)
    y = np.where(t < 2, 1.0, amplitude_late) * (np.sin(2 * np.pi * 5 * t) + 0.2 * np.sin(2 * np.pi * 31 * t))
    result = Result({"sensors/x": Series(t, y)}, 4.0, np.zeros(1), np.zeros(1))
    return evaluation.RunData(name, RunRecord("x", [], "ok", result=result, modes={"beam": LinkModes([5.1, 30.0], [5.0, 31.0])}))


def row_value(metric: dict, run="b", baseline="a"):
    rep = reproduction_file.Reproduction.model_validate({
        "name": "s", "baseline": baseline, "runs": {"a": {"scenario": "x"}, "b": {"scenario": "x"}},
        "rows": [{"run": run, "metric": metric, "paper": 0, "tolerance": {"abs": 1}, "source": "-"}]})
    runs = {"a": synthetic_run("a", 1.0), "b": synthetic_run("b", 0.25)}
    return compare._row_value(rep, rep.rows[0], runs, "s.toml", "rows[0].metric")


def test_spectral_attenuation_reduction_and_difference_rows_on_known_signals():
    late = {"t0": 2.0, "t1": 4.0}
    # the Welch peak nearest the model's second mode (30 Hz) is the 31 Hz line
    assert row_value({"kind": "spectral_peak", "series": "sensors/x", "mode": 2}) == pytest.approx(31.0, abs=0.1)
    # its amplitude over 2-4 s: 0.25 x 0.2 (a sine on a bin of the 0.5 Hz grid)
    assert row_value({"kind": "mode_amplitude", "series": "sensors/x", "mode": 2, **late}) == pytest.approx(0.05, rel=1e-3)
    # attenuation of the 5 Hz amplitude from 0-2 s to 2-4 s within one run: 75 %
    att = {"kind": "attenuation", "before": [0.0, 1.999], "after": [2.0, 4.0],
           "of": {"kind": "mode_amplitude", "series": "sensors/x", "frequencies_hz": [5.0, 31.0]}}
    assert row_value(att) == pytest.approx(75.0, rel=1e-3)
    # reduction of the late RMS against the baseline run a: 100 (1 - 0.25) = 75 %
    rms = {"kind": "window", "series": "sensors/x", "stat": "rms", **late}
    assert row_value({"kind": "reduction", "of": rms}) == pytest.approx(75.0, rel=1e-9)
    # b's reduction minus a's own (0): 75 points
    assert row_value({"kind": "difference", "minus": "a", "of": {"kind": "reduction", "of": rms}}) == pytest.approx(75.0)
    # a window outside the run is undefined, with the reason
    missing = row_value({"kind": "window", "series": "sensors/x", "t0": 5.0, "t1": 6.0})
    assert isinstance(missing, metrics.Undefined) and "no samples" in missing.reason


def test_amplitude_error_row_compares_two_series_of_one_run():
    """An estimate "controllers/e/q" at 100 Hz equal to 0.9 times the reference "sensors/q"
    (1 kHz) from 1 s on, and to it before: 10 % over the run, 0 % over 0-0.99 s."""
    from flexlink.loop import Result, Series

    t_ref, t = np.arange(0, 2, 1e-3), np.arange(0, 2, 1e-2)
    q = lambda t: np.sin(2 * np.pi * 2 * t)  # noqa: E731
    result = Result({"sensors/q": Series(t_ref, q(t_ref)), "controllers/e/q": Series(t, np.where(t < 1, 1.0, 0.9) * q(t))},
                    2.0, np.zeros(1), np.zeros(1))
    run = evaluation.RunData("r", RunRecord("x", [], "ok", result=result))
    rep = reproduction_file.Reproduction.model_validate({
        "name": "s", "runs": {"r": {"scenario": "x"}},
        "rows": [{"run": "r", "metric": {"kind": "amplitude_error", "series": "controllers/e/q", "reference": "sensors/q",
                                         "t1": t1}, "paper": 10, "tolerance": {"max": 15}, "source": "-"}
                 for t1 in (None, 0.99)]})
    values = [compare._row_value(rep, row, {"r": run}, "s.toml", "rows[0].metric") for row in rep.rows]
    assert values == [pytest.approx(10.0, rel=1e-9), pytest.approx(0.0, abs=1e-12)]
    assert rep.label(rep.rows[1]) == "amplitude_error(controllers/e/q vs sensors/q, -0.99 s)"


def ranked(paper: list[str]) -> bool:
    """A ranking row of runs a (late amplitude 1) and b (0.25) by their late RMS, against ``paper``."""
    rms = {"kind": "window", "series": "sensors/x", "stat": "rms", "t0": 2.0, "t1": 4.0}
    rep = reproduction_file.Reproduction.model_validate({
        "name": "s", "runs": {"a": {"scenario": "x"}, "b": {"scenario": "x"}},
        "rows": [{"metric": {"kind": "ranking", "runs": ["a", "b"], "of": rms}, "paper": paper, "source": "-"}]})
    runs = {"a": synthetic_run("a", 1.0), "b": synthetic_run("b", 0.25)}
    value = compare._row_value(rep, rep.rows[0], runs, "s.toml", "rows[0].metric")
    assert list(value) == ["b", "a"] and value["a"] == pytest.approx(4 * value["b"])
    return compare._passes(rep.rows[0], value)


def test_a_ranking_row_passes_on_the_papers_order_and_fails_on_the_swapped_one():
    assert ranked(["b", "a"]) is True
    assert ranked(["a", "b"]) is False


def test_a_trend_row_passes_on_the_papers_sign():
    rms = {"kind": "window", "series": "sensors/x", "stat": "rms", "t0": 2.0, "t1": 4.0}
    for paper, expected in (("falls", True), ("rises", False)):
        rep = reproduction_file.Reproduction.model_validate({
            "name": "s", "runs": {"a": {"scenario": "x"}, "b": {"scenario": "x"}},
            "rows": [{"metric": {"kind": "trend", "runs": ["a", "b"], "of": rms}, "paper": paper, "source": "-"}]})
        runs = {"a": synthetic_run("a", 1.0), "b": synthetic_run("b", 0.25)}
        value = compare._row_value(rep, rep.rows[0], runs, "s.toml", "rows[0].metric")
        assert value < 0 and compare._passes(rep.rows[0], value) is expected


def test_dominant_peaks_are_the_highest_wherever_they_lie():
    """Lines at 5 Hz (1.0) and 31 Hz (0.2) and a weaker one at 12 Hz (0.05): the two highest PSD
    peaks are 5 and 31 Hz, with no model frequency to search near."""
    t = np.arange(0, 8, 1e-3)
    y = np.sin(2 * np.pi * 5 * t) + 0.2 * np.sin(2 * np.pi * 31 * t) + 0.05 * np.sin(2 * np.pi * 12 * t)
    found = metrics.dominant_peaks(*metrics.welch_psd(t, y), 2)
    assert found == pytest.approx([5.0, 31.0], abs=0.1)
    assert metrics.dominant_peaks(*metrics.welch_psd(t, y), 3) == pytest.approx([5.0, 12.0, 31.0], abs=0.1)


PROVENANCE_ROW = f"""
[[rows]]
id = "first_command"
role = "ROLE"
run = "pd"
metric = {{ kind = "window", series = "actuators/drive", stat = "peak", t0 = 0.0, t1 = 0.0 }}
paper = {KP * STEP}
tolerance = {{ rel = 1e-9 }}
source = "the PD law"
"""
PROVENANCE_RUN = f"""
[runs.pd]
scenario = "{PD}"
duration = 0.01

[[runs.pd.inputs]]
key = "controllers.hub_pd.kp"
value = VALUE
provenance = "PROVENANCE"
source = "a rule"
CALIBRATED
"""


def provenance_file(tmp_path, role="validation", provenance="assumed", value=KP, calibrated="", extra=""):
    runs = (PROVENANCE_RUN.replace("VALUE", repr(value)).replace("PROVENANCE", provenance)
            .replace("CALIBRATED", calibrated))
    return reproduction(tmp_path, PROVENANCE_ROW.replace("ROLE", role) + extra, runs=runs)


def test_a_validation_row_an_input_was_calibrated_on_is_an_error(tmp_path):
    calibrated = 'calibrated_by = ["first_command"]'
    out = invoke("compare", provenance_file(tmp_path, provenance="calibrated", calibrated=calibrated))
    assert out.exit_code == 2 and out.stdout == ""
    (line,) = out.stderr.strip().splitlines()
    assert "runs.pd.inputs[0].calibrated_by: row 'first_command' (rows[0]) is role = \"validation\"" in line, line
    # the same row marked calibration is one, counted apart
    path = provenance_file(tmp_path, role="calibration", provenance="calibrated", calibrated=calibrated)
    report = json.loads(invoke("compare", path, "--json").stdout)
    assert report["calibration"] == {"passed": 1, "failed": 0} and report["validation"] == {"passed": 0, "failed": 0}
    assert report["rows"][0]["role"] == "calibration" and report["inputs"]["pd"][0]["calibrated_by"] == ["first_command"]
    # a calibration row no input names is an error too
    out = invoke("compare", provenance_file(tmp_path, role="calibration"))
    assert out.exit_code == 2 and "rows[0].role: calibration, but no input of its runs (pd) names it" in out.stderr


def test_a_stated_input_the_scenario_does_not_hold_is_an_error(tmp_path):
    out = invoke("compare", provenance_file(tmp_path, value=3.0))
    assert out.exit_code == 2
    assert "runs.pd: input controllers.hub_pd.kp: the file says 3.0, the scenario as run has 2.0" in out.stderr


def test_sensitivity_reruns_an_assumed_input_at_its_low_and_high_factors(tmp_path):
    """The PD's first command is K_p times the step: with K_p an assumed input at x0.5 and x2,
    the row's value moves to half and twice the nominal (the PD law, eq. 3 of Mohamed 2005)."""
    path = reproduction(tmp_path, PROVENANCE_ROW.replace("ROLE", "validation") + 'sensitivity = ["controllers.hub_pd.kp"]\n',
                        runs=PROVENANCE_RUN.replace("VALUE", repr(KP)).replace("PROVENANCE", "assumed")
                        .replace("CALIBRATED", ""))
    out = invoke("compare", path, "--json", "--sensitivity")
    assert out.exit_code == 0, out.output
    (row,) = json.loads(out.stdout)["rows"]
    (s,) = row["sensitivity"]
    assert s["input"] == "controllers.hub_pd.kp" and (s["low"], s["high"]) == (0.5, 2.0)
    assert row["simulated"] == pytest.approx(KP * STEP, rel=1e-12)
    assert s["at_low"] == pytest.approx(0.5 * KP * STEP, rel=1e-12) and s["at_high"] == pytest.approx(2 * KP * STEP, rel=1e-12)
    text = invoke("compare", path, "--sensitivity").stdout
    assert "sensitivity: first_command: controllers.hub_pd.kp x0.5 -> " in text


def modal_run() -> evaluation.RunData:
    """Two modes, f = 2 and 9 Hz, zeta = 1 %, driven by a force u (a 0.5-30 Hz log sweep over
    20 s and its 80 s ring-down, 1 kHz): q_i'' + 2 zeta w_i q_i' + w_i^2 q_i = u, solved exactly
    by ``scipy.signal.lsim``; two sensors a = 3 q1 + 0.5 q2 and b = -q1 + 2 q2."""
    import scipy.signal
    from flexlink.loop import Result, Series

    t = np.arange(0, 100, 1e-3)
    u = np.where(t <= 20, scipy.signal.chirp(t, 0.5, 20, 30, method="logarithmic"), 0.0)
    q = [scipy.signal.lsim(([1.0], [1.0, 2 * ZETA * w, w * w]), u, t)[1] for w in OMEGA]
    series = {"actuators/u": u, "sensors/a": 3 * q[0] + 0.5 * q[1], "sensors/b": -q[0] + 2 * q[1]}
    result = Result({k: Series(t, v) for k, v in series.items()}, 100.0, np.zeros(1), np.zeros(1))
    return evaluation.RunData("r", RunRecord("x", [], "ok", result=result,
                                             modes={"beam": LinkModes(list(OMEGA / (2 * np.pi)), [2.0, 9.0])}))


ZETA, OMEGA = 0.01, 2 * np.pi * np.array([2.0, 9.0])


def modal_frf(w, c):
    """The closed-form response of sum_i c_i q_i to u at w [rad/s]."""
    return sum(ci / (wi * wi - w * w + 2j * ZETA * wi * w) for ci, wi in zip(c, OMEGA))


def test_frf_gain_and_ratio_against_a_two_mode_transfer_function():
    run = modal_run()
    value = lambda m: compare._single(run, evaluation.FrfGainMetric.model_validate(m) if m["kind"] == "frf_gain"  # noqa: E731
                                      else evaluation.RatioMetric.model_validate(m), "s.toml", "metric")
    gain = {"kind": "frf_gain", "input": "actuators/u", "series": "sensors/a", "link": "beam"}
    # at a given frequency, off resonance: |H(j 2 pi 5)| of the closed form, within 0.5 %
    at5 = value({**gain, "frequencies_hz": [5.0]})
    assert at5 == pytest.approx(abs(modal_frf(2 * np.pi * 5, [3, 0.5])), rel=5e-3)
    # at mode 1's resonance (peak): the closed form's largest |H| near 2 Hz, within 0.5 %
    w = np.linspace(0.95, 1.05, 20001) * OMEGA[0]
    peak1 = value({**gain, "mode": 1, "peak": True})
    assert peak1 == pytest.approx(np.abs(modal_frf(w, [3, 0.5])).max(), rel=5e-3)
    # b's gain at mode 2 against at mode 1, in dB: the closed form's, within 0.1 dB
    db = value({"kind": "ratio", "db": True, "of": {**gain, "series": "sensors/b", "mode": 2, "peak": True},
                "over": {**gain, "series": "sensors/b", "mode": 1, "peak": True}})
    w2 = np.linspace(0.95, 1.05, 20001) * OMEGA[1]
    exact = 20 * np.log10(np.abs(modal_frf(w2, [-1, 2])).max() / np.abs(modal_frf(w, [-1, 2])).max())
    assert db == pytest.approx(exact, abs=0.1)
    # between two sensors at a mode: H_b->a = (sum c_a G) / (sum c_b G), signed by Re (in phase
    # or in opposition); near mode 1 it is about c_a1 / c_b1 = -3, near mode 2 c_a2 / c_b2 = 0.25
    between = {"kind": "frf_gain", "input": "sensors/b", "series": "sensors/a", "link": "beam", "signed": True}
    for mode, c in ((1, -3.0), (2, 0.25)):
        h = modal_frf(OMEGA[mode - 1], [3, 0.5]) / modal_frf(OMEGA[mode - 1], [-1, 2])
        assert value({**between, "mode": mode}) == pytest.approx(abs(h) * np.sign(h.real), rel=5e-3)
        assert value({**between, "mode": mode}) == pytest.approx(c, rel=0.1)
    # at its resonance a mode's response lags the force by 90 deg: neither in phase nor in opposition
    quadrature = value({**gain, "mode": 1, "signed": True})
    assert isinstance(quadrature, metrics.Undefined) and "-90 deg" in quadrature.reason
    # a gain in dB with a sign is refused
    with pytest.raises(ValueError, match="no sign"):
        evaluation.FrfGainMetric.model_validate({**between, "db": True})
