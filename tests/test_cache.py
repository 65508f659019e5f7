"""Derived numerics computed once (``flexlink.cache``): a rig whose dampers and timestep come
from the cache is, array for array, the model designed anew, and compiles once."""

import json

import mujoco
import numpy as np
import pytest
from conftest import load

from flexlink import cache, rig

SCENARIO = "seed004_single_link_pd_chain"


def arrays(model: mujoco.MjModel) -> dict:
    out = {k: getattr(model, k) for k in dir(model) if not k.startswith("_") and isinstance(getattr(model, k), np.ndarray)}
    out.update({f"opt.{k}": getattr(model.opt, k) for k in ("timestep", "integrator", "solver", "disableflags")})
    return out


def compiles(monkeypatch) -> dict:
    count = {"n": 0}
    compile_ = mujoco.MjSpec.compile

    def counted(spec, *args):
        count["n"] += 1
        return compile_(spec, *args)

    monkeypatch.setattr(mujoco.MjSpec, "compile", counted)
    return count


def fresh(monkeypatch, tmp_path, value=None):
    monkeypatch.setenv(cache.ENV, str(tmp_path) if value is None else value)
    cache.clear_memory()


@pytest.mark.parametrize("overrides", [(), ("simulation.phase_correction=true",), ("controllers.hub_pd.rate=1234.5",)],
                         ids=["as shipped", "phase-corrected (armature)", "clock-forced timestep (warning)"])
def test_a_rig_from_the_cache_is_the_rig_designed_anew_and_compiles_once(monkeypatch, tmp_path, overrides):
    fresh(monkeypatch, tmp_path)
    count = compiles(monkeypatch)
    designed = rig.build(load(SCENARIO, *overrides))
    assert count["n"] > 1 and len(list((tmp_path / "dampers").glob("*.json"))) == 1
    cache.clear_memory()  # as in a new process: only the disk holds it
    count["n"] = 0
    kept = rig.build(load(SCENARIO, *overrides))
    assert count["n"] == 1
    a, b = arrays(designed.model), arrays(kept.model)
    assert a.keys() == b.keys()
    assert [k for k in a if not np.array_equal(a[k], b[k], equal_nan=True)] == []
    assert kept.warnings == designed.warnings
    assert bool(designed.warnings) == ("controllers.hub_pd.rate=1234.5" in overrides)


def test_a_changed_input_or_an_unreadable_entry_is_designed_anew(monkeypatch, tmp_path):
    fresh(monkeypatch, tmp_path)
    rig.build(load(SCENARIO))
    entries = list((tmp_path / "dampers").glob("*.json"))
    rig.build(load(SCENARIO, "links.beam.damping_ratios=[0.02, 0.02]"))
    assert len(list((tmp_path / "dampers").glob("*.json"))) == 2
    entries[0].write_text("{not json")
    cache.clear_memory()
    count = compiles(monkeypatch)
    rebuilt = rig.build(load(SCENARIO))
    assert count["n"] > 1 and json.loads(entries[0].read_text())["option"]["timestep"] == rebuilt.model.opt.timestep


def test_off_keeps_nothing_on_disk(monkeypatch, tmp_path):
    fresh(monkeypatch, tmp_path, "off")
    rig.build(load(SCENARIO))
    assert cache.folder() is None and list(tmp_path.iterdir()) == []
