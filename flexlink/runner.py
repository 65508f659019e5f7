"""One run of a scenario as a record: what ``flexlink run``, ``compare`` and ``sweep`` share.

``run_one`` builds the experiment, runs it and evaluates its metrics; it never prints, writes
or exits. A bad scenario is a record with ``status = "invalid"`` and its one-line error, not an
exception, so a sweep keeps going; the front ends format and write the record.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexlink.errors import ScenarioError

if TYPE_CHECKING:
    from flexlink.loop import Experiment, Result


@dataclass
class LinkModes:
    """A link's in-plane bending frequencies [Hz]: the model's (``Rig.bending_modes``, pinned
    tips held exactly) and the analytic Euler-Bernoulli ones of its ``modes``, the basis of its
    modal coordinates (``link_modes.analytic_modes``)."""

    model_hz: list[float]
    analytic_hz: list[float]


@dataclass
class RunRecord:
    """The outcome of one run: ``status`` is "ok", "invalid" or "diverged" (``error`` then
    holds the one-line message), or "incomplete" (``flexlink serve``: a client ended it);
    ``wall_s`` covers building and running."""

    source: str
    overrides: list[str]
    status: str
    error: str | None = None
    scenario: str | None = None
    duration: float | None = None
    seed: int | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    paper: dict[str, Any] = field(default_factory=dict)
    result: Result | None = None
    wall_s: float = 0.0
    warnings: list[str] = field(default_factory=list)  # e.g. too short to resolve the modes
    modes: dict[str, LinkModes] = field(default_factory=dict)  # by link, when ``run_one`` is asked for them
    units: dict[str, str] = field(default_factory=dict)  # of the result's series (``metrics.units``), for figures

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def report(self) -> dict:
        """The content of ``metrics.json``: strict JSON, undefined metrics ``null`` with their
        reasons under ``undefined`` (``metrics.jsonable``)."""
        from flexlink.metrics import jsonable

        defined, undefined = jsonable(self.metrics)
        return {"scenario": self.scenario, "source": self.source, "duration": self.duration,
                "metrics": defined, "undefined": undefined, "warnings": self.warnings, "paper": self.paper,
                "provenance": self.provenance()}

    def provenance(self) -> dict:
        """What traces the result back to its run: the scenario file and the SHA-256 of its bytes,
        the ``--set`` overrides, the seed, the package's version, the hash of its sources
        (``provenance.code_version``) and the git commit (None outside a git checkout)."""
        from importlib.metadata import version

        from flexlink import provenance

        return {"scenario_path": self.source, "scenario_sha256": provenance.file_sha256(self.source),
                "overrides": self.overrides, "seed": self.seed, "flexlink_version": version("flexlink"),
                "code_version": provenance.code_version(), "git_commit": provenance.git_commit()}


class Watcher:
    """What a front end attaches to a run: called at every sample instant, with each chunk of
    streamed series, and once with the result and its metrics (e.g. ``recording.Recorder``).
    Each hook does nothing unless overridden."""

    def on_sample(self, t, data) -> None:
        pass

    def on_series(self, chunk: dict) -> None:
        pass

    def finish(self, result: Result, values: dict) -> None:
        pass

    def note(self, text: str) -> None:
        """A remark on the run as a whole, e.g. that it ended early (``flexlink serve``)."""


class Watchers(Watcher):
    """Several watchers as one, called in order (None entries skipped)."""

    def __init__(self, *watchers: Watcher | None):
        self.watchers = [w for w in watchers if w is not None]

    def on_sample(self, t, data) -> None:
        for w in self.watchers:
            w.on_sample(t, data)

    def on_series(self, chunk: dict) -> None:
        for w in self.watchers:
            w.on_series(chunk)

    def finish(self, result: Result, values: dict) -> None:
        for w in self.watchers:
            w.finish(result, values)

    def note(self, text: str) -> None:
        for w in self.watchers:
            w.note(text)


def run_one(path: str | Path, overrides: Sequence[str] = (), duration: float | None = None,
            seed: int | None = None, *,
            watch: Callable[[Experiment], AbstractContextManager[Watcher | None]] | None = None,
            wall_limit_s: float | None = None, modes: int = 0, rigs: dict | None = None) -> RunRecord:
    """Build and run the scenario at ``path`` with ``--set`` style ``overrides`` for
    ``duration`` [s] (default: the scenario's) with ``seed`` (default: ``simulation.seed``).
    ``watch(experiment)`` may open a context that yields a ``Watcher`` for the run. A duration
    that takes no step, or an estimated wall time beyond ``wall_limit_s`` (``flexlink.budget``;
    None: no limit), is "invalid"; a run that diverges is "diverged" (``flexlink.divergence``).
    With ``modes`` > 0 the record holds each link's bending frequencies (``LinkModes``: the first
    ``modes`` of the model, at least the link's own ``modes``; 0: no modal analysis).
    ``rigs`` (a sweep worker's, by scenario file): the experiment last built from ``path`` is
    taken over where this run differs from it only in controllers and seed (``Experiment``'s
    ``reuse``: bit for bit a fresh build's run), and this run's experiment kept there."""
    from flexlink import scenario as scenario_mod

    start = time.perf_counter()
    record = RunRecord(source=str(path), overrides=list(overrides), status="ok")
    try:
        scenario = scenario_mod.load(path, list(overrides))
        # the run's layers load once the scenario is valid: a bad file fails fast
        from flexlink.loop import Experiment

        exp = Experiment(scenario, reuse=None if rigs is None else rigs.pop(str(path), None))
        if rigs is not None:
            rigs[str(path)] = exp
    except ScenarioError as exc:
        return _ended(record, str(exc), start)
    except (ValueError, ArithmeticError) as exc:
        return _ended(record, _model_error(path, exc), start)
    from flexlink import budget, metrics
    from flexlink.divergence import DivergenceError

    misspelt = metrics.paper_problems(exp)
    if misspelt:
        return _ended(record, "\n".join(misspelt), start)
    sim = exp.scenario.simulation
    record.scenario, record.paper = exp.scenario.name, exp.scenario.paper
    record.duration = sim.duration if duration is None else duration
    record.seed = sim.seed if seed is None else seed
    try:
        problem = budget.check(exp, record.duration, "simulation.duration" if duration is None else "duration",
                               wall_limit_s)
        if problem:
            return _ended(record, problem, start)
        with (watch(exp) if watch is not None else nullcontext()) as watcher:
            hooks = {} if watcher is None else {"on_sample": watcher.on_sample, "on_series": watcher.on_series}
            record.result = exp.run(record.duration, seed=record.seed, **hooks)
            record.metrics = metrics.evaluate(exp, record.result)
            record.units = metrics.units(exp)
            record.warnings = exp.rig.warnings + metrics.resolution_warnings(exp, record.duration)
            if watcher is not None:
                watcher.finish(record.result, record.metrics)
        if modes:
            record.modes = {name: _link_modes(exp, name, modes) for name in exp.rig.links}
    except DivergenceError as exc:
        return _ended(record, str(exc), start, "diverged")
    record.wall_s = time.perf_counter() - start
    return record


def _link_modes(exp: Experiment, name: str, n: int) -> LinkModes:
    """The first max(n, the link's ``modes``) model bending frequencies of a link, and its
    analytic ones."""
    from flexlink.link_modes import analytic_modes

    n = max(n, exp.scenario.links[name].modes)
    model, bending = exp.rig.bending_modes(name)
    return LinkModes(model.hz[bending[:n]].tolist(), analytic_modes(exp.rig, name).hz.tolist())


def _model_error(path, exc: Exception) -> str:
    """One line naming the key of an error from building the model: ``link 'X': ...`` (modes,
    dampers) names ``links.X``; MuJoCo's compiler (a body too light, a degenerate inertia)
    names ``links``, whose numbers make the bodies."""
    text = " ".join(str(exc).split())
    link = re.match(r"link '([^']+)': (.*)", text)
    if link:
        return f"{path}: links.{link.group(1)}: {link.group(2)}"
    return f"{path}: links: MuJoCo cannot compile the model: {text}"


def _ended(record: RunRecord, message: str, start: float, status: str = "invalid") -> RunRecord:
    """The record of a run that ended early with ``status`` and its one-line ``message``."""
    record.status, record.error = status, message
    record.wall_s = time.perf_counter() - start
    return record
