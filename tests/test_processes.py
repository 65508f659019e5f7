"""Issue 23: processes that end with their command, signals that stop runs, sweeps with a budget,
viewers that are not there. Every command here is a subprocess (signals, process trees); each
test kills what it started, also when it fails."""

import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import psutil
import pyarrow.parquet as pq
from conftest import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]
FLEXLINK = str(Path(sys.executable).with_name("flexlink"))
CLAMPED = SCENARIOS / "seed004_clamped_chain.toml"
PD = SCENARIOS / "seed004_single_link_pd_chain.toml"


@contextmanager
def started(args, cwd):
    """``flexlink ARGS`` in ``cwd``; on the way out it and every process under it are killed."""
    proc = subprocess.Popen([FLEXLINK, *map(str, args)], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    tree = psutil.Process(proc.pid)
    seen: dict[int, psutil.Process] = {}
    try:
        yield proc, tree, seen
    finally:
        for p in [tree, *seen.values()]:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass
        proc.wait()
        proc.stdout.close()
        proc.stderr.close()


def wait_for(condition, timeout: float = 120.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def descendants(tree, seen) -> int:
    """Record every process under ``tree`` (kept in ``seen``); how many there are now."""
    try:
        children = tree.children(recursive=True)
    except psutil.NoSuchProcess:
        return 0
    seen.update((c.pid, c) for c in children)
    return len(children)


def alive(seen) -> list[str]:
    out = []
    for p in seen.values():
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(f"{p.pid} {' '.join(p.cmdline())[:90]}")
        except psutil.NoSuchProcess:
            pass
    return out


def killed_leaves_nothing(args, cwd, processes: int, settle: float = 1.0) -> None:
    """SIGKILL of ``flexlink ARGS`` ``settle`` s after ``processes`` processes run under it (a
    pool: the resource tracker, the forkserver, the workers) leaves none of them 10 s later."""
    with started(args, cwd) as (proc, tree, seen):
        wait_for(lambda: descendants(tree, seen) >= processes or proc.poll() is not None, what="the workers")
        time.sleep(settle)
        assert proc.poll() is None, proc.communicate()
        descendants(tree, seen)
        proc.kill()
        proc.wait()
        time.sleep(10.0)
        assert alive(seen) == []


ROBUSTNESS = f"""
reproduction = "{ROOT / 'reproductions' / 'seed004.toml'}"
metrics = ["step.hub_pd.rise_time"]
[[variants]]
name = "zvdd"
run = "zvdd"
[[variants]]
name = "lowpass"
run = "lowpass"
[parameters]
"controllers.hub_pd.reference.frequency_error" = [-0.3, 0.3]
"""


def test_sigkill_of_a_sweep_leaves_no_worker_nor_forkserver(tmp_path):
    """sweeps/seed004_robustness.toml cut down to 2 x 2 runs, --workers 2."""
    (tmp_path / "s.toml").write_text(ROBUSTNESS)
    killed_leaves_nothing(["sweep", "s.toml", "--workers", "2"], tmp_path, 4)


def test_sigkill_of_compare_leaves_no_worker(tmp_path):
    killed_leaves_nothing(["compare", ROOT / "reproductions" / "seed004.toml"], tmp_path, 4)


@contextmanager
def listener():
    """A TCP port that accepts and never says a word (a viewer that hangs); yields its URL."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        yield f"rerun+http://127.0.0.1:{server.getsockname()[1]}/proxy"


def test_connect_to_nothing_listening_is_one_line_at_once(tmp_path):
    """The issue's command: it deadlocked in half the tries and left a .tmp file."""
    start = time.monotonic()
    out = subprocess.run([FLEXLINK, "run", str(CLAMPED), "--duration", "0.3", "--connect",
                          "rerun+http://127.0.0.1:9/proxy"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 2 and out.stderr.splitlines() == [
        "flexlink: error: --connect rerun+http://127.0.0.1:9/proxy: no viewer listening at 127.0.0.1:9 "
        "(Connection refused): start one with `rerun`, or save the recording with --save"], out.stderr
    assert os.listdir(tmp_path) == [] and time.monotonic() - start < 60


def test_a_viewer_that_never_answers_neither_hangs_run_nor_leaves_a_process(tmp_path):
    """A viewer that accepts and falls silent: rerun's flush, disconnect and exit handler would
    wait forever. The run ends with the metrics and a warning; SIGTERM mid-run unwinds and writes
    nothing; SIGKILL leaves no process of ours."""
    with listener() as url:
        out = subprocess.run([FLEXLINK, "run", str(CLAMPED), "--duration", "0.3", "--connect", url], capture_output=True,
                             text=True, timeout=120, cwd=tmp_path)
        assert out.returncode == 0, out.stderr
        assert f"flexlink: warning: {url}: cannot send the recording: " in out.stderr
        args = ["run", PD, "--duration", "60", "--connect", url, "--metrics", "m.json"]
        with started(args, tmp_path) as (proc, tree, seen):
            time.sleep(8.0)  # under way
            assert proc.poll() is None
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=60)
            assert proc.returncode == 143, err
            assert "flexlink: interrupted by SIGTERM: nothing written under the requested names" in err
        assert os.listdir(tmp_path) == []
        killed_leaves_nothing(args, tmp_path, 0, settle=5.0)


BIG = f"""
scenario = "{PD}"
duration = 0.01
metrics = ["vibration.tip_accel.y.rms"]
[parameters]
"simulation.seed" = {{ start = 0, stop = 999, step = 1 }}
"links.beam.length" = {{ start = 0.4, stop = 0.6, num = 1000 }}
"""


def test_a_million_point_sweep_is_refused_up_front_without_force(tmp_path):
    (tmp_path / "big.toml").write_text(BIG)
    start = time.monotonic()
    out = subprocess.run([FLEXLINK, "sweep", "big.toml", "--workers", "1"], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    (line,) = out.stderr.splitlines()
    assert out.returncode == 2 and line.startswith("flexlink: error: big.toml: 1000000 runs (1000 x 1000), about ")
    assert line.endswith(" on 1 workers here: beyond the limit of 60 min; give --force to run it")
    assert os.listdir(tmp_path) == ["big.toml"] and time.monotonic() - start < 60


def test_a_forced_million_point_sweep_streams_rows_in_little_memory_and_stops_on_sigint(tmp_path):
    """The issue's 1000 x 1000 grid with --workers 1 grew 35 MB/s without writing a row: now the
    points are made as the worker takes them, rows reach the table as they finish, and ^C keeps them."""
    (tmp_path / "big.toml").write_text(BIG)
    table = tmp_path / "big.parquet"
    with started(["sweep", "big.toml", "--workers", "1", "--force"], tmp_path) as (proc, tree, seen):
        wait_for(lambda: table.exists() and pq.ParquetFile(table).metadata.num_rows >= 3 or proc.poll() is not None,
                 what="three rows")
        rss = tree.memory_info().rss / 1e6
        print(f"parent RSS {rss:.0f} MB with {pq.ParquetFile(table).metadata.num_rows} rows written")
        assert rss < 400
        descendants(tree, seen)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        assert out.startswith("1000000 runs (1000 x 1000), about ")
        held = pq.ParquetFile(table).metadata.num_rows
        assert proc.returncode == 130 and err.splitlines() == [
            f"flexlink: interrupted by SIGINT: big.parquet holds {held} finished runs ({held} of them run now); "
            "run again to complete it"]
        time.sleep(2.0)
        assert alive(seen) == [] and sorted(os.listdir(tmp_path)) == ["big.parquet", "big.toml"]


def test_sigint_in_compare_save_starts_no_run_and_says_which_recordings_it_kept(tmp_path):
    """One quick run and five long ones on two workers: ^C once the quick one is written stops the
    long one under way (its temporary removed), starts none of the queued, and names what was kept."""
    runs = f'[runs.quick]\nscenario = "{PD}"\nduration = 0.1\n' + "".join(
        f'[runs.long{k}]\nscenario = "{PD}"\nduration = 60\n' for k in range(5))
    row = '[[rows]]\nrun = "quick"\nmetric = "effort.drive.rms"\npaper = 1.0\ntolerance = { rel = 10 }\nsource = "x"\n'
    (tmp_path / "rep.toml").write_text(f'name = "rep"\nbaseline = "quick"\n{runs}\n{row}')
    save = tmp_path / "out"
    with started(["compare", "rep.toml", "--save", save], tmp_path) as (proc, tree, seen):
        wait_for(lambda: (save / "quick.rrd").exists() or proc.poll() is not None, what="the quick recording")
        time.sleep(1.0)
        descendants(tree, seen)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130 and err.splitlines() == [
            f"flexlink: interrupted by SIGINT: kept the recordings of the finished runs in {save}: quick.rrd; "
            "no comparison written"], err
        time.sleep(3.0)
        assert alive(seen) == [] and os.listdir(save) == ["quick.rrd"]


def test_outputs_of_one_command_may_not_be_one_file(tmp_path):
    """The same reproduction twice into one compare --save folder (its comparison JSON): one
    line before any run, nothing written. (--plot cannot meet --save's files: a figure's suffix
    is never .json or .rrd, checked first.)"""
    from typer.testing import CliRunner

    from flexlink import cli

    rep = ROOT / "reproductions" / "seed004.toml"
    out = CliRunner().invoke(cli.app, ["compare", str(rep), str(rep), "--save", str(tmp_path / "out")])
    (line,) = out.stderr.splitlines()
    assert out.exit_code == 2 and line.startswith("flexlink: error: --save (the comparison of ") and "both write" in line
    assert list(tmp_path.rglob("*")) == []


def test_after_a_worker_dies_every_item_comes_back():
    """The pool takes items a few ahead of its workers: those not yet submitted when the pool
    broke come back as ``WorkerDied`` too, none silently dropped (``os._exit``: a crash in MuJoCo)."""
    from flexlink import evaluation

    got = list(evaluation.in_processes(os._exit, [3] * 6, 1))
    assert len(got) == 6 and all(isinstance(done, evaluation.WorkerDied) for _, done in got)
