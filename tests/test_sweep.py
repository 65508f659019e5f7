"""``flexlink sweep``: expansion of grids, lists and seeded samples, run ids that change with what
a run depends on, resuming after an interrupt, failures as rows, the same rows from the process
pool and a Dask LocalCluster, plots and the command line."""

import math
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import SCENARIOS
from typer.testing import CliRunner

from flexlink import cli, runner, sweep
from flexlink.scenario import apply_overrides

PD = SCENARIOS / "seed004_single_link_pd_chain.toml"
# a 20 ms hub step: long enough for the PD to move the hub and the beam to ring
TINY = f"""
scenario = "{PD}"
duration = 0.02
metrics = ["vibration.tip_accel.y.rms", "effort.drive.peak", "vibration.tip_accel.y.peaks_hz"]
[parameters]
"controllers.hub_pd.kp" = [1.0, 2.0]
"links.beam.elements" = [10, 1]          # 1: below the minimum of 2, an invalid point
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def without_wall(rows):
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


# ---- expansion --------------------------------------------------------------------------------
def test_grids_ranges_lists_and_variants_expand_to_their_cartesian_product(tmp_path):
    path = write(tmp_path, f"""
scenario = "{PD}"
metrics = ["effort.drive.peak"]
set = ["simulation.record_rate=500"]
[[variants]]
name = "slow"
set = ["controllers.hub_pd.kd=0.1"]
[[variants]]
name = "fast"
[parameters]
"controllers.hub_pd.kp" = {{ start = 1.0, stop = 2.0, num = 3 }}
"simulation.seed" = {{ start = 0, stop = 4, step = 2 }}
"controllers.hub_pd.reference" = [{{ kind = "step", amplitude = 0.5 }}]
""")
    s = sweep.load(path)
    assert len(s.runs) == 2 * 3 * 3 * 1
    first = s.runs[0]
    assert first.variant == "slow" and first.params["controllers.hub_pd.kp"] == 1.0
    assert [r.params["simulation.seed"] for r in s.runs[:3]] == [0, 2, 4]  # integers stay integers
    assert {r.params["controllers.hub_pd.kp"] for r in s.runs} == {1.0, 1.5, 2.0}
    assert first.params["controllers.hub_pd.reference"] == '{"kind" = "step", "amplitude" = 0.5}'
    assert first.overrides[:2] == ("simulation.record_rate=500", "controllers.hub_pd.kd=0.1")
    assert s.runs[-1].variant == "fast" and len(s.runs[-1].overrides) == 4
    assert len({r.run_id for r in s.runs}) == len(s.runs)


def test_random_samples_follow_their_seed_and_distribution(tmp_path):
    text = f"""
scenario = "{PD}"
metrics = ["effort.drive.peak"]
[parameters]
"controllers.hub_pd.kd" = [0.03, 0.06]
[random]
samples = 400
seed = 7
parameters = {{ "controllers.hub_pd.kp" = {{ uniform = [1.0, 3.0] }}, "links.beam.tip.mass" = {{ loguniform = [0.01, 1.0] }} }}
"""
    a, b = sweep.load(write(tmp_path, text)), sweep.load(write(tmp_path, text, "t.toml"))
    assert len(a.runs) == 800 and [r.params for r in a.runs] == [r.params for r in b.runs]
    kp = np.array([r.params["controllers.hub_pd.kp"] for r in a.runs[:400]])
    assert kp.min() >= 1.0 and kp.max() < 3.0
    # uniform on [1, 3]: mean 2, std 2/sqrt(12); 400 samples put the mean within 4 sigma/sqrt(n)
    assert abs(kp.mean() - 2.0) < 4 * (2 / math.sqrt(12)) / math.sqrt(400)
    mass = np.log10([r.params["links.beam.tip.mass"] for r in a.runs[:400]])
    assert abs(mass.mean() + 1.0) < 4 * (2 / math.sqrt(12)) / math.sqrt(400)  # log-uniform on [-2, 0]
    # the grid is crossed with the same samples
    assert [r.params["controllers.hub_pd.kp"] for r in a.runs[400:]] == kp.tolist()


def test_a_variant_may_be_a_run_of_a_reproduction_and_a_metric_a_window_table(tmp_path):
    rep = SCENARIOS.parent / "reproductions" / "seed004.toml"
    path = write(tmp_path, f"""
reproduction = "{rep}"
duration = 0.05
metrics = [{{ kind = "window", series = "actuators/drive", stat = "peak", t0 = 0.0, t1 = 0.01 }}]
[[variants]]
name = "err30"
run = "zvdd_err30"
[[variants]]
name = "pd"
scenario = "{PD}"
""")
    s = sweep.load(path)
    shaped, pd = s.runs
    assert shaped.path == str(SCENARIOS / "seed004_single_link_zvdd_chain.toml")
    assert shaped.overrides == ('controllers.hub_pd.reference={kind="shaped_step", amplitude=0.7853981633974483, '
                                'shaper="zvdd", frequencies_hz=[4.3, 24.7, 62.4], damping=[0.005, 0.0036, 0.003]}',)  # the run's own set
    assert s.spec.metric_names == ["peak(actuators/drive, 0-0.01 s)"]
    rows = [sweep.execute(r) for r in s.runs]
    # the PD's first command is K_p times the whole step; the shaper's first impulse is a share of it
    assert rows[1]["peak(actuators/drive, 0-0.01 s)"] == pytest.approx(2.0 * math.pi / 4, rel=1e-12)
    assert 0 < rows[0]["peak(actuators/drive, 0-0.01 s)"] < 2.0 * math.pi / 4
    with pytest.raises(sweep.SweepError, match=r"variants\[0\]\.run: no run 'nope'"):
        sweep.load(write(tmp_path, path.read_text().replace('"zvdd_err30"', '"nope"')))


@pytest.mark.parametrize("value", [0.1, 1e-5, -3, 1.0 / 3.0, True, "flex", [0.01, 2], {"kind": "step", "t0": 0.5},
                                   float("inf")])
def test_a_parameter_value_reaches_the_scenario_unchanged(value):
    data = apply_overrides({"a": {}}, [f"a.b={sweep.toml_value(value)}"], "x.toml")
    assert data["a"]["b"] == value


def test_run_ids_change_with_the_scenario_the_parameters_and_the_code(tmp_path, monkeypatch):
    scenario = write(tmp_path, PD.read_text(), "pd.toml")
    text = TINY.replace(str(PD), "pd.toml")
    ids = [r.run_id for r in sweep.load(write(tmp_path, text)).runs]
    assert ids == [r.run_id for r in sweep.load(write(tmp_path, text)).runs]
    assert set(ids).isdisjoint(r.run_id for r in sweep.load(write(tmp_path, text.replace("2.0]", "3.0]"))).runs[2:])
    scenario.write_text(PD.read_text() + "\n# edited\n")
    assert set(ids).isdisjoint(r.run_id for r in sweep.load(write(tmp_path, text)).runs)
    scenario.write_text(PD.read_text())
    monkeypatch.setattr(sweep, "code_version", lambda: "another")
    assert set(ids).isdisjoint(r.run_id for r in sweep.load(write(tmp_path, text)).runs)


@pytest.mark.parametrize("text, message", [
    ("metrics = ['x']", "s.toml: (top level): give a scenario"),
    (f"scenario = '{PD}'", "s.toml: metrics: Field required"),
    (f"scenario = '{PD}'\nmetrics = ['x']\n[parameters]\n'a.b' = {{ start = 0, stop = 1 }}", "s.toml: parameters.a.b"),
    (f"scenario = '{PD}'\nmetrics = ['x']\n[parameters]\n'a.b' = {{ start = 1, stop = 0, step = 1 }}",
     "s.toml: parameters.a.b: stop must be >= start"),
    (f"scenario = '{PD}'\nmetrics = ['x']\n[parameters]\n'a.b' = [1, 'z']", "s.toml: parameters.a.b: values must"),
    ("scenario = 'nowhere.toml'\nmetrics = ['x']", "s.toml: scenario: no such scenario file 'nowhere.toml'"),
    (f"scenario = '{PD}'\nmetrics = ['status']", "s.toml: status: the name of one of the table's own columns"),
    (f"scenario = '{PD}'\nmetrics = ['x']\n[random]\nsamples = 2\nparameters = {{ 'a.b' = {{ uniform = [0, 1], normal = [0, 1] }} }}",
     "s.toml: random.parameters.a.b: give exactly one of"),
])
def test_a_bad_sweep_file_is_one_line_naming_its_key(tmp_path, text, message):
    with pytest.raises(sweep.SweepError) as err:
        sweep.load(write(tmp_path, text))
    assert str(err.value).startswith(str(tmp_path / message.split(": ", 1)[0]) + ": " + message.split(": ", 1)[1])
    assert "\n" not in str(err.value)


# ---- running ----------------------------------------------------------------------------------
def in_process(runs):
    for r in runs:
        yield sweep.execute(r)


@pytest.fixture(scope="module")
def tiny_rows(tmp_path_factory):
    """The tiny sweep run in this process: the reference rows."""
    folder = tmp_path_factory.mktemp("tiny")
    s = sweep.load(write(folder, TINY))
    out = folder / "r.parquet"
    outcome = sweep.run_sweep(s, out, in_process)
    assert (outcome.done, outcome.reused) == (4, 0)
    return pq.read_table(out).to_pylist()


def test_each_run_is_a_row_and_a_failed_run_is_a_row_too(tiny_rows):
    assert [r["index"] for r in tiny_rows] == [0, 1, 2, 3]
    assert [r["status"] for r in tiny_rows] == ["ok", "invalid", "ok", "invalid"]
    bad = tiny_rows[1]
    assert "links.beam.elements" in bad["error"] and bad["vibration.tip_accel.y.rms"] is None
    good = tiny_rows[0]
    assert good["error"] is None and good["wall_s"] > 0 and good["controllers.hub_pd.kp"] == 1.0
    assert good["links.beam.elements"] == 10 and good["git_commit"] and len(good["code_version"]) == 16
    # the kept metrics are the run's own: the motor's command peak is kp times the 45 deg step
    # (the hub starts at rest on the reference's zero)
    assert good["effort.drive.peak"] == pytest.approx(1.0 * math.pi / 4, rel=1e-12)
    assert tiny_rows[2]["effort.drive.peak"] == pytest.approx(2.0 * math.pi / 4, rel=1e-12)
    assert isinstance(good["vibration.tip_accel.y.peaks_hz"], list)


def test_a_metric_no_run_computes_is_null_and_named_at_the_end(tmp_path):
    s = sweep.load(write(tmp_path, TINY.replace('"effort.drive.peak"', '"effort.nothing.peak"').replace("[10, 1]", "[10]")))
    outcome = sweep.run_sweep(s, tmp_path / "r.parquet", in_process)
    rows = pq.read_table(tmp_path / "r.parquet").to_pylist()
    assert [r["status"] for r in rows] == ["ok", "ok"] and all(r["effort.nothing.peak"] is None for r in rows)
    assert outcome.empty == ["effort.nothing.peak"]


def test_an_interrupted_sweep_reruns_only_the_missing_rows(tmp_path, tiny_rows):
    s = sweep.load(write(tmp_path, TINY))
    out = tmp_path / "r.parquet"

    def interrupted(runs):
        for k, r in enumerate(runs):
            if k == 2:
                raise KeyboardInterrupt
            yield sweep.execute(r)

    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(s, out, interrupted)
    assert [r["index"] for r in pq.read_table(out).to_pylist()] == [0, 1]  # what finished is kept
    ran = []

    def counting(runs):  # the points come one at a time (an iterator)
        runs = list(runs)
        ran.extend(r.index for r in runs)
        return in_process(runs)

    outcome = sweep.run_sweep(s, out, counting)
    assert ran == [2, 3] and (outcome.done, outcome.reused, outcome.failed) == (2, 2, 2)
    assert without_wall(pq.read_table(out).to_pylist()) == without_wall(tiny_rows)
    ran.clear()
    assert sweep.run_sweep(s, out, counting).done == 0 and ran == []
    sweep.run_sweep(s, out, counting, retry_failed=True)
    assert ran == [1, 3]


def test_a_sweep_interrupted_by_ctrl_c_keeps_its_rows_and_a_rerun_runs_only_the_rest(tmp_path):
    n = 30  # 0.3 s runs on one reused rig: seconds in all, so the signal lands mid-sweep
    kp = ", ".join(f"{1.0 + 0.1 * k:.1f}" for k in range(n))
    write(tmp_path, TINY.replace("[1.0, 2.0]", f"[{kp}]").replace("[10, 1]", "[10]").replace("0.02", "0.3"), "s.toml")
    flexlink = [str(Path(sys.executable).with_name("flexlink")), "sweep", "s.toml", "--workers", "1"]
    proc = subprocess.Popen(flexlink, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    table = tmp_path / "s.parquet"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (table.exists() and len(pq.read_table(table)) >= 2):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err
    kept = len(pq.read_table(table))
    assert 2 <= kept < n
    done = subprocess.run(flexlink, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{n - kept} runs done, {kept} already in the table, 0 failed" in done.stdout
    assert [r["index"] for r in pq.read_table(table).to_pylist()] == list(range(n))


def test_the_process_pool_and_a_dask_local_cluster_give_the_same_rows(tmp_path, tiny_rows):
    s = sweep.load(write(tmp_path, TINY))
    pool, cluster = tmp_path / "pool.parquet", tmp_path / "dask.parquet"
    sweep.run_sweep(s, pool, sweep.local_pool(2))
    sweep.run_sweep(s, cluster, sweep.dask_cluster("local", 2))
    assert without_wall(pq.read_table(pool).to_pylist()) == without_wall(tiny_rows)
    assert without_wall(pq.read_table(cluster).to_pylist()) == without_wall(tiny_rows)
    assert pq.read_table(pool).schema == pq.read_table(cluster).schema


def test_rows_of_other_points_are_dropped_from_the_table(tmp_path, tiny_rows):
    s = sweep.load(write(tmp_path, TINY.replace("[10, 1]", "[10]")))
    out = tmp_path / "r.parquet"
    import pyarrow as pa

    pq.write_table(pa.Table.from_pylist(tiny_rows), out)
    outcome = sweep.run_sweep(s, out, in_process)
    # the points with 10 elements are the same runs (a run id does not depend on its index)
    assert (outcome.done, outcome.reused, outcome.dropped) == (0, 2, 2)
    rows = pq.read_table(out).to_pylist()
    assert [r["index"] for r in rows] == [0, 1]
    assert [r["run_id"] for r in rows] == [tiny_rows[0]["run_id"], tiny_rows[2]["run_id"]]


def test_a_spectral_metric_without_frequencies_rings_at_the_first_clamped_free_mode(tmp_path):
    """A sweep's spectral metric takes the target from the model's modes of the run (no
    ``frequencies_hz``). After the PD's hub step the beam rings on its friction-held hub, i.e.
    clamped-free: Euler-Bernoulli f1 = (1.8751^2 / 2 pi) sqrt(EI / mu) / L^2 = 3.33 Hz for the
    Mohamed 2005 beam (L = 0.5 m, 1 x 20 mm steel, E = 209 GPa, rho = 7850)."""
    path = write(tmp_path, f'scenario = "{PD}"\nmetrics = [{{ kind = "spectral_peak", series = "sensors/tip_accel.y" }}]\n')
    (run,) = sweep.load(path).runs
    row = sweep.execute(run)
    EI, mu, L = 209e9 * 0.02 * 0.001**3 / 12, 7850 * 0.02 * 0.001, 0.5
    f1 = 1.8751**2 / (2 * math.pi) * math.sqrt(EI / mu) / L**2
    assert row["status"] == "ok", row["error"]
    assert row[run.metric_names[0]] == pytest.approx(f1, rel=0.02)


def test_a_worker_process_that_dies_comes_back_as_worker_died():
    """The one pool of compare and sweep hands back an item whose process exited under it
    (``os._exit``, as a crash in MuJoCo would) instead of raising; sweep makes it an error row."""
    import os

    from flexlink import evaluation

    ((item, done),) = list(evaluation.in_processes(os._exit, [3], 1))
    assert item == 3 and isinstance(done, evaluation.WorkerDied) and "worker process died" in done.reason


# ---- plots and the command line ------------------------------------------------------------------
def test_plot_writes_a_figure_of_a_metric_against_a_parameter(tmp_path, tiny_rows):
    fig = tmp_path / "f.png"
    sweep.plot(tiny_rows, "effort.drive.peak", "controllers.hub_pd.kp", "variant", fig)
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(sweep.SweepError, match="not a scalar metric"):
        sweep.plot(tiny_rows, "vibration.tip_accel.y.peaks_hz", "controllers.hub_pd.kp", None, fig)
    with pytest.raises(sweep.SweepError, match="no column 'nope'"):
        sweep.plot(tiny_rows, "nope", "controllers.hub_pd.kp", None, fig)


def test_the_sweep_command_runs_resumes_and_plots(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, TINY.replace("[10, 1]", "[10]"), "tiny.toml")
    cli_run = CliRunner().invoke
    out = cli_run(cli.app, ["sweep", "tiny.toml", "--workers", "1"])
    assert out.exit_code == 0, out.stderr or out.exception
    assert "2 runs done, 0 already in the table, 0 failed; wrote tiny.parquet" in out.stdout
    out = cli_run(cli.app, ["sweep", "tiny.toml"])
    assert "0 runs done, 2 already in the table" in out.stdout
    out = cli_run(cli.app, ["sweep", "tiny.parquet", "--plot", "effort.drive.peak:controllers.hub_pd.kp", "-o", "f.png"])
    assert out.exit_code == 0 and (tmp_path / "f.png").is_file(), out.stderr


def test_the_sweep_command_rejects_bad_input_with_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, TINY.replace("kp", "kq").replace("[10, 1]", "[10]"), "bad.toml")
    out = CliRunner().invoke(cli.app, ["sweep", "bad.toml"])
    assert out.exit_code == 2 and "no point is a valid scenario" in out.stderr and "controllers.hub_pd.kq" in out.stderr
    assert not (tmp_path / "bad.parquet").exists()
    assert CliRunner().invoke(cli.app, ["sweep", "bad.toml", "--plot", "x"]).exit_code == 2
    write(tmp_path, TINY.replace("[10, 1]", "[10]"), "good.toml")
    out = CliRunner().invoke(cli.app, ["sweep", "good.toml", "-o", "nowhere/r.parquet"])
    assert out.exit_code == 2 and "nowhere/r.parquet: output folder does not exist" in out.stderr


def test_shipped_sweeps_load(tmp_path):
    for path in sorted((SCENARIOS.parent / "sweeps").glob("*.toml")):
        assert sweep.load(path).runs, path
        assert tomllib.loads(path.read_text())["metrics"]


def test_a_point_that_changes_only_controllers_or_the_seed_reuses_the_rig_bit_for_bit(tmp_path):
    """A worker keeps the rig it built: a point whose overrides touch only controllers or the
    seed runs on it (the experiment reset, its controllers made anew) and gives the row of a
    fresh build to the last bit; a point that changes a link builds its own rig."""
    s = sweep.load(write(tmp_path, f"""
scenario = "{PD}"
duration = 0.05
metrics = ["vibration.tip_accel.y.rms", "effort.drive.peak", "vibration.tip_accel.y.peaks_hz"]
[parameters]
"links.beam.elements" = [10, 12]
"controllers.hub_pd.kp" = [1.5, 2.0]
"simulation.seed" = [0, 1]
"""))
    fresh = [sweep.execute(r, reuse=False) for r in s.runs]
    reused = [sweep.execute(r) for r in s.runs]
    assert all(r["status"] == "ok" for r in fresh)
    assert without_wall(reused) == without_wall(fresh)
    rigs: dict = {}
    took = []
    for r in s.runs:
        runner.run_one(r.path, r.overrides, r.duration, r.seed, rigs=rigs)
        took.append(rigs[r.path].reused)
    elements = [r.params["links.beam.elements"] for r in s.runs]
    # the first point of each element count builds; the others take its rig
    assert took == [i > 0 and elements[i] == elements[i - 1] for i in range(len(s.runs))]
