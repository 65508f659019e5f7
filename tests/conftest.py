from pathlib import Path

import pytest

from flexlink import rig, scenario
from flexlink.loop import Experiment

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
