"""Private stand-in for the lead's ``flexlink.runner.run_one`` (issue 12) until it lands; same
signature and record. Deleted when ``bus-ready`` is merged."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flexlink.scenario import ScenarioError


@dataclass
class RunRecord:
    metrics: dict[str, Any] = field(default_factory=dict)
    result: Any = None
    status: str = "ok"
    error: str | None = None
    wall_s: float = 0.0


def run_one(path: str | Path, overrides=(), duration: float | None = None, seed: int | None = None) -> RunRecord:
    from flexlink import metrics
    from flexlink.loop import Experiment

    start = time.perf_counter()
    overrides = list(overrides) + ([f"simulation.seed={seed}"] if seed is not None else [])
    try:
        exp = Experiment.from_file(path, overrides)
        result = exp.run(duration)
        values = metrics.evaluate(exp, result)
    except ScenarioError as exc:
        return RunRecord(status="invalid", error=str(exc), wall_s=time.perf_counter() - start)
    except Exception as exc:  # noqa: BLE001  (a failed run is a record)
        return RunRecord(status="error", error=f"{type(exc).__name__}: {exc}", wall_s=time.perf_counter() - start)
    return RunRecord(values, result, "ok", None, time.perf_counter() - start)
