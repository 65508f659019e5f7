import os
import tempfile
from pathlib import Path

# derived numerics go to a cache of this session's own (flexlink.cache), never the user's
os.environ["FLEXLINK_CACHE"] = tempfile.mkdtemp(prefix="flexlink-test-cache-")

import mujoco  # noqa: E402
import pytest  # noqa: E402

from flexlink import rig, scenario  # noqa: E402
from flexlink.loop import Experiment  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def load(name: str, *overrides: str) -> scenario.Scenario:
    return scenario.load(SCENARIOS / f"{name}.toml", list(overrides))


def build(name: str, *overrides: str) -> rig.Rig:
    return rig.build(load(name, *overrides))


def experiment(tmp_path: Path, name: str, tables: str, *overrides: str) -> Experiment:
    """Stock scenario ``name`` with extra TOML tables (instruments, controllers) appended."""
    path = tmp_path / f"{name}.toml"
    path.write_text((SCENARIOS / f"{name}.toml").read_text() + "\n" + tables)
    return Experiment.from_file(path, list(overrides))


@pytest.fixture(scope="session")
def seed004_chain() -> rig.Rig:
    return build("seed004_clamped_chain")


def log_physics_steps(monkeypatch, exp, record) -> None:
    """Call ``record(data)`` as every physics step of ``exp`` starts: the loop steps with
    ``mj_step`` and finishes a sample instant's step (``mj_step1`` ran there) with its
    stepping's ``finish``."""
    step, finish = mujoco.mj_step, exp.stepping.finish

    def logged_step(m, d, nstep=1):
        for _ in range(nstep):
            record(d)
            step(m, d)

    def logged_finish():
        record(exp.rig.data)
        finish()

    monkeypatch.setattr(mujoco, "mj_step", logged_step)
    monkeypatch.setattr(exp.stepping, "finish", logged_finish)
