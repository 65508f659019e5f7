from pathlib import Path

import pytest

from flexlink import rig, scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def load(name: str, *overrides: str) -> scenario.Scenario:
    return scenario.load(SCENARIOS / f"{name}.toml", list(overrides))


def build(name: str, *overrides: str) -> rig.Rig:
    return rig.build(load(name, *overrides))


@pytest.fixture(scope="session")
def seed004_chain() -> rig.Rig:
    return build("seed004_clamped_chain")
