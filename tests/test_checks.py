"""Issue 23: what can be checked before running is checked before running, with one line per
problem (``file: key: message``), and results that cannot be right are refused or warned about.
Each test runs the command of the issue (shortened where the issue's would take minutes); a
check that must come before the run makes the run itself fail the test."""

import math
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
import tomli_w
from conftest import ROOT, SCENARIOS
from typer.testing import CliRunner

from flexlink import cli, compare, evaluation, identification, rig, scenario
from flexlink.loop import Experiment

PD = SCENARIOS / "seed004_single_link_pd_chain.toml"
TUBE = SCENARIOS / "seed003_tube_arx_chain.toml"
# the tube at 6 elements and a 1.3 s record: one estimation block and one held-out block
SHORT_TUBE = ["--duration", "1.3", "--set", "links.tube.elements=6",
              "--set", "links.tube.damping_ratios=[0.005, 0.005, 0.005, 0.005, 0.005, 0.005]"]


def invoke(*args):
    return CliRunner().invoke(cli.app, [str(a) for a in args])


def errors(out) -> list[str]:
    assert out.exception is None or isinstance(out.exception, SystemExit), repr(out.exception)
    lines = out.stderr.strip().splitlines()
    assert all(line.startswith("flexlink: error: ") for line in lines), out.stderr
    return [line.removeprefix("flexlink: error: ") for line in lines]


@pytest.fixture
def no_runs(monkeypatch):
    """Any run (``Experiment.run``, the workers' ``evaluation.run``) fails the test."""
    def ran(*args, **kwargs):
        raise AssertionError("a run started before the input was checked")

    monkeypatch.setattr(Experiment, "run", ran)
    monkeypatch.setattr(evaluation, "run", ran)
    monkeypatch.setattr(compare, "run_tasks", ran)


def scenario_with(tmp_path, base: Path = PD, **edits) -> Path:
    data = tomllib.loads(base.read_text())
    for key, change in edits.items():
        change(data)
    path = tmp_path / "x.toml"
    path.write_text(tomli_w.dumps(data))
    return path


# ---- [paper] keys, metric names, series --------------------------------------------------------
def test_a_misspelt_paper_key_is_refused_with_the_nearest_metric(tmp_path, no_runs):
    """`"step.hub_pd.rise_tim"` in [paper]: refused, naming file, key and the real metric."""
    def typo(data):
        data["paper"]["step.hub_pd.rise_tim"] = data["paper"].pop("step.hub_pd.rise_time")

    path = scenario_with(tmp_path, paper=typo)
    out = invoke("run", path, "--duration", "0.002", "--metrics", tmp_path / "m.json")
    assert out.exit_code == 2 and errors(out) == [
        f"{path}: paper.step.hub_pd.rise_tim: no metric 'step.hub_pd.rise_tim' in the run "
        "(did you mean 'step.hub_pd.rise_time'?)"]
    assert not (tmp_path / "m.json").exists()


def test_a_scenario_of_50_mb_is_refused_at_once_and_many_paper_keys_in_ten_lines(tmp_path, no_runs):
    """The issue's 50 MB file of 663,742 [paper] keys printed nothing for 8 minutes: a file
    beyond 4 MB is refused before it is parsed; 40,000 unknown keys (2 MB) are listed ten at a
    time, with a count."""
    text = PD.read_text()
    big = tmp_path / "big.toml"
    big.write_text(text + "".join(f'"vibration.x{i}.peak" = {i}.5\n' for i in range(400_000)) + "x" * 4_000_000)
    start = time.process_time()
    out = invoke("run", big, "--duration", "0.002")
    assert out.exit_code == 2 and time.process_time() - start < 1.0
    assert errors(out) == [f"{big}: {big.stat().st_size / 1e6:.3g} MB, beyond the 4 MB a scenario file may have "
                           "(the shipped ones are under 25 kB)"]
    many = tmp_path / "many.toml"
    many.write_text(text + "".join(f'"vibration.x{i}.peak" = {i}.5\n' for i in range(40_000)))
    out = invoke("run", many, "--duration", "0.002")
    lines = errors(out)
    assert out.exit_code == 2 and len(lines) == 11 and lines[-1] == f"{many}: paper: 39990 more keys that name no metric"


SWEEP = f"""
scenario = "{PD}"
duration = 0.02
metrics = ["step.hub_pd.rise_tim", {{ kind = "window", series = "sensors/tip_acel.y" }}, "effort.drive.peak"]
[parameters]
"controllers.hub_pd.kp" = [1.0, 2.0]
"""


def test_a_sweep_with_misspelt_metrics_is_refused_before_any_run(tmp_path, no_runs, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(SWEEP)
    out = invoke("sweep", "s.toml", "--workers", "1")
    assert out.exit_code == 2 and errors(out) == [
        "s.toml: metrics[0]: no metric 'step.hub_pd.rise_tim' in the run (did you mean 'step.hub_pd.rise_time'?)",
        "s.toml: metrics[1]: no series 'sensors/tip_acel.y' in the run (did you mean 'sensors/tip_accel.y'?)"]
    assert list(tmp_path.iterdir()) == [tmp_path / "s.toml"]


def test_a_reproduction_with_misspelt_metrics_is_refused_before_any_run(tmp_path, no_runs):
    path = tmp_path / "rep.toml"
    path.write_text(f"""name = "t"
[runs.pd]
scenario = "{PD}"
[[rows]]
run = "pd"
metric = "step.hub_pd.rise_tim"
paper = 0.1
tolerance = {{ rel = 0.3 }}
source = "x"
[[rows]]
run = "pd"
metric = {{ kind = "window", series = "sensors/tip_acel.y" }}
paper = 0.1
tolerance = {{ rel = 0.3 }}
source = "x"
[plot]
series = ["sensors/hub_angel"]
""")
    out = invoke("compare", path)
    assert out.exit_code == 2 and errors(out) == [
        f"{path}: rows[0].metric: no metric 'step.hub_pd.rise_tim' in run pd (did you mean 'step.hub_pd.rise_time'?)",
        f"{path}: rows[1].metric: no series 'sensors/tip_acel.y' in run pd (did you mean 'sensors/tip_accel.y'?)",
        f"{path}: plot.series[0]: no run of pd has a series 'sensors/hub_angel'"]


def test_the_names_known_before_a_run_are_those_the_run_gives(tmp_path):
    """``metrics.names`` and ``metrics.series_keys`` of the experiment built without its
    design are what a 0.3 s run of the PD step gives (it settles: the residual figures too)."""
    from flexlink import metrics

    checked = Experiment(scenario.load(PD), design=False)
    exp = Experiment.from_file(PD)
    result = exp.run(0.3)
    assert set(metrics.evaluate(exp, result)) == set(metrics.names(checked))
    assert set(result.keys()) == set(metrics.series_keys(checked))


# ---- output paths ------------------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["compare", ROOT / "reproductions" / "seed004.toml", "--plot", "nowhere/x.png"],
     "--plot nowhere/x.png: output folder does not exist"),
    (["compare", ROOT / "reproductions" / "seed004.toml", "--plot", "x.pdf"], "--plot x.pdf: give a .png file"),
    (["sweep", ROOT / "sweeps" / "seed004_robustness.toml", "-o", "x.csv"], "-o x.csv: give a .parquet file"),
    (["sweep", ROOT / "sweeps" / "seed004_robustness.toml", "-o", "nowhere/x.parquet"],
     "-o nowhere/x.parquet: output folder does not exist"),
    (["run", PD, "--metrics", "m.rrd"], "--metrics m.rrd: the metrics are a .json file"),
    (["identify", TUBE, "--input", "mfc2", "--output", "mfc2", "--na", "4", "--nb", "4", "--plot", "nowhere/f.png"],
     "--plot nowhere/f.png: output folder does not exist"),
    (["lti", PD, "--inputs", "drive", "--outputs", "hub_angle", "--plot", "a_file/f.png"],
     "--plot a_file/f.png: output folder does not exist"),
    (["synthesize", PD, "--method", "hinf", "-o", "k.mat"], "-o k.mat: give a .npz file"),
])
def test_output_paths_are_checked_before_running(tmp_path, monkeypatch, no_runs, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("")
    out = invoke(*args)
    assert out.exit_code == 2 and errors(out) == [message]


# ---- --set into a list -------------------------------------------------------------------------
def test_set_reaches_an_item_of_a_default_array():
    """`--set simulation.gravity.0=1`: the x component of gravity in the compiled model."""
    built = rig.build(scenario.load(SCENARIOS / "seed004_clamped_chain.toml", ["simulation.gravity.0=1"]))
    assert built.model.opt.gravity.tolist() == [1.0, 0.0, -9.81]
    with pytest.raises(scenario.ScenarioError, match=r"--set simulation.gravity.3: 'simulation.gravity' has no item '3' \(3 items, from 0\)"):
        scenario.load(PD, ["simulation.gravity.3=1"])


# ---- sweep parameters --------------------------------------------------------------------------
@pytest.mark.parametrize("parameter, message", [
    ('"controllers.hub_pd.kp" = { start = 1, stop = 2, num = 0 }',
     "parameters.controllers.hub_pd.kp.num: Input should be greater than or equal to 1"),
    ('"controllers.hub_pd.kp" = { start = 1, stop = 2, step = 0 }',
     "parameters.controllers.hub_pd.kp.step: Input should be greater than 0"),
    ('"controllers.hub_pd.kp" = 3', "parameters.controllers.hub_pd.kp: a list of values, { start, stop, num } or { start, stop, step }"),
])
def test_a_bad_grid_names_the_key_that_is_wrong(tmp_path, no_runs, parameter, message):
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "{PD}"\nmetrics = ["effort.drive.peak"]\n[parameters]\n{parameter}\n')
    out = invoke("sweep", path)
    assert out.exit_code == 2 and errors(out) == [f"{path}: {message}"]


def test_a_normal_with_a_negative_std_is_one_line(tmp_path, no_runs):
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "{PD}"\nmetrics = ["effort.drive.peak"]\n[random]\nsamples = 3\n'
                    'parameters = { "controllers.hub_pd.kd" = { normal = [0.06, -0.01] } }\n')
    out = invoke("sweep", path)
    assert out.exit_code == 2 and errors(out) == [
        f"{path}: random.parameters.controllers.hub_pd.kd: normal: [mean, std]: the standard deviation must be >= 0, got -0.01"]


# ---- identification and synthesis --------------------------------------------------------------
def test_an_arx_of_a_damped_oscillator_is_recovered_and_plausible():
    """y of a 50 Hz mode damped 2 % (poles exp(s dt) at 1 kS/s) driven by white noise: ARX(2, 2)
    recovers the frequency and damping exactly; ``identify`` (means removed, the paper's
    pre-processing, which biases it slightly) within 1e-5, fits ~100 % and is not questioned."""
    dt, f, zeta = 1e-3, 50.0, 0.02
    s = -zeta * 2 * math.pi * f + 1j * 2 * math.pi * f * math.sqrt(1 - zeta ** 2)
    a = np.poly([np.exp(s * dt), np.exp(np.conj(s) * dt)]).real
    u = np.random.default_rng(0).standard_normal(4000)
    y = scipy.signal.lfilter([0.0, 1.0, 0.5], a, u)
    hz, damping = identification.arx(u, y, 2, 2, 1, dt).poles()
    assert hz[0] == pytest.approx(f, rel=1e-9) and damping[0] == pytest.approx(zeta, rel=1e-9)
    found = identification.identify(u, y, dt, 2, 2, 1)
    hz, damping = found.model.poles()
    assert hz[0] == pytest.approx(f, rel=1e-5) and damping[0] == pytest.approx(zeta, rel=1e-4)
    assert found.fit_pct > 99.9 and identification.plausibility(found) == (None, [])


def test_an_unstable_identified_model_is_warned_about():
    """A model with a pole pair at |z| = 1.01 (negative damping) is not a passive rig."""
    dt = 1e-3
    a = np.poly([1.01 * np.exp(0.3j), 1.01 * np.exp(-0.3j)]).real
    found = identification.Identification(identification.ARX(a, np.array([1.0]), 1, dt), 50.0, [], [])
    wrong, doubts = identification.plausibility(found)
    assert wrong is None and len(doubts) == 1
    s = np.log(1.01 * np.exp(0.3j)) / dt  # s = ln(z) / T_s: omega_n = |s|, zeta = -Re(s) / |s|
    assert doubts[0] == (f"ARX(2, 1): 2 of the 2 poles of A(z) lie outside the unit circle (negative damping at "
                         f"{abs(s) / (2 * math.pi):.4g} Hz ({-s.real / abs(s):.3g})): an unstable model of a passive rig")


def test_an_arx_order_the_data_cannot_support_is_refused(tmp_path):
    """`identify ... --input mfc2 --output mfc2 --na 500 --nb 2` fitted -3e20 % with unstable
    resonances and exit 0. On a 1.3 s record of the 6-element tube ARX(60, 2) does the same
    (ARX(500, 2) costs 20 s of CPU): refused, with the fit and the growing poles."""
    out = invoke("identify", TUBE, "--input", "mfc2", "--output", "mfc2", "--na", "60", "--nb", "2",
                 "--plot", tmp_path / "f.png", *SHORT_TUBE)
    (line,) = errors(out)
    assert out.exit_code == 2 and line.startswith(f"{TUBE}: --na 60 --nb 2: ARX(60, 2) fits the held-out half -")
    assert "worse than the output's mean" in line and "outside the unit circle (negative damping at" in line
    assert line.endswith("; lower --na / --nb") and not (tmp_path / "f.png").exists()


def test_a_record_too_short_for_the_fit_is_refused_before_running(no_runs):
    """`identify --duration 0.5` said "need at least one array to concatenate": a 1 s block to
    estimate on and a held-out block longer than the lag need 1.0005 s at 10 kS/s."""
    out = invoke("identify", TUBE, "--input", "mfc2", "--output", "mfc2", "--na", "4", "--nb", "4", "--duration", "0.5")
    assert out.exit_code == 2 and errors(out) == [
        f"{TUBE}: --duration: 5001 samples at 10000 S/s: the fit needs a 1 s block to estimate on and a held-out "
        "block longer than the model's lag (4 samples): give at least 1.0005 s"]
    out = invoke("identify", TUBE, "--input", "mfc9", "--output", "mfc2", "--na", "4", "--nb", "4")
    assert out.exit_code == 2 and errors(out)[0].startswith(f"{TUBE}: --input: the run has no actuators/mfc9 (has: ")


def test_synthesize_names_the_default_perturbation_when_it_does_not_fit_the_rig(no_runs):
    out = invoke("synthesize", PD, "--method", "hinf", "-o", "k.npz")
    assert out.exit_code == 2 and errors(out) == [
        f"{PD}: links.beam.tip.mass: unknown key (in the perturbed model: the default --perturb links.beam.tip.mass=0.4)"]


# ---- view, rates -------------------------------------------------------------------------------
def test_view_refuses_what_is_not_a_recording():
    out = invoke("view", PD)
    assert out.exit_code == 2 and errors(out) == [f"{PD}: not a recording: view opens the .rrd files of flexlink run --save"]


def test_a_rate_that_forces_a_tiny_timestep_is_warned_about_with_its_cost():
    """`--set controllers.hub_pd.rate=1234.5` beside the 1 kHz record clock: the periods 2/2469 s
    and 1/1000 s have the common period 1/2469000 s, the timestep; the links allow 1.27e-4 s."""
    built = rig.build(scenario.load(PD, ["controllers.hub_pd.rate=1234.5"]))
    assert built.model.opt.timestep == pytest.approx(1 / 2469000, rel=1e-12)
    (warning,) = built.warnings
    factor = rig.DT_MARGIN * min(rig.link_stability_limit(built, n) for n in built.links) * 2469000
    assert warning.startswith("simulation.dt: the sample clocks (controllers.hub_pd.rate = 1234.5 Hz, "
                              "simulation.record_rate = 1000 Hz) share a period of only 4.05e-07 s")
    assert f"{factor:.0f}x below" in warning and 300 < factor < 330
    assert rig.build(scenario.load(PD)).warnings == []
