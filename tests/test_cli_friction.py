"""The command line's rough edges: --version, list from elsewhere, the viewer without a display."""

import os
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

from conftest import SCENARIOS

FLEXLINK = str(Path(sys.executable).with_name("flexlink"))
HEADLESS = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


def flexlink(*args, cwd=None, env=None):
    return subprocess.run([FLEXLINK, *map(str, args)], capture_output=True, text=True, timeout=120, cwd=cwd, env=env)


def test_version():
    out = flexlink("--version")
    assert out.returncode == 0 and out.stdout == f"flexlink {version('flexlink')}\n"


def test_list_prints_paths_that_run_from_another_folder(tmp_path):
    out = flexlink("list", cwd=tmp_path)
    assert out.returncode == 0
    printed = [line.split()[0] for line in out.stdout.splitlines()]
    assert len(printed) == len(list(SCENARIOS.glob("*.toml")))
    assert all((tmp_path / p).is_file() for p in printed)


def test_view_and_spawn_without_a_display_give_one_line(tmp_path):
    rrd = tmp_path / "run.rrd"
    rrd.write_bytes(b"")
    out = flexlink("view", rrd, env=HEADLESS)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "no display" in out.stderr
    out = flexlink("run", SCENARIOS / "seed004_clamped_chain.toml", "--spawn", "--duration", "0.01", cwd=tmp_path,
                   env=HEADLESS)
    assert out.returncode == 2 and out.stderr.startswith("flexlink: error: --spawn: no display")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]
