"""Reproductions: rerun a paper's experiments and compare the figures it reports.

``compare`` runs the runs of a reproduction file (``flexlink.reproduction``; in parallel
processes, ``flexlink.evaluation``), evaluates every row and returns the comparison as data; the
front ends format it (``flexlink compare``, ``flexlink report``). A row passes on its
tolerance, a ranking on the paper's order, a trend on the paper's sign; a row without a
tolerance is reported beside the paper with its reason and not gated (``"pass": null``,
counted in neither ``passed`` nor ``failed``). A row whose metric is undefined for the run
fails, with the reason in the notes. Pass counts are kept apart by role: ``validation`` (a
prediction) and ``calibration`` (an input was chosen on the row). Before running, each run's
stated inputs are checked against its scenario; ``sensitivities`` reruns each row's assumed
inputs at their low and high factors (``compare --sensitivity``).
"""

from __future__ import annotations

import os
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexlink import evaluation, metrics
from flexlink.errors import ScenarioError, keyed
from flexlink.evaluation import ORDERED, TRENDS, RankingMetric, TrendMetric
from flexlink.metrics import Undefined
from flexlink.reproduction import Loaded, Reproduction, Row, Tolerance

WORKERS = 2


# ---- running ------------------------------------------------------------------------------
@dataclass
class RowResult:
    """One row of the comparison: the simulated value (None: undefined, the reason in the
    notes; a ranking's: the run names, smallest first, with their ``values``) beside the
    paper's; ``passes`` is None for a row without a tolerance (not gated, ``reason`` says why);
    ``sensitivity``: the row's value with each assumed input it names at its low and high factor."""

    id: str | None
    role: str
    run: str | None
    metric: str  # the row's label
    simulated: float | list[str] | None
    paper: float | str | list[str]
    tolerance: Tolerance | None
    passes: bool | None
    reason: str | None
    source: str
    values: dict[str, float] | None = None
    sensitivity: list[dict] = field(default_factory=list)

    def to_json(self) -> dict:
        out = {"id": self.id, "role": self.role, "run": self.run, "metric": self.metric, "simulated": self.simulated,
               "paper": self.paper,
               "tolerance": None if self.tolerance is None else self.tolerance.model_dump(exclude_none=True),
               "pass": self.passes, "reason": self.reason, "source": self.source}
        if self.values is not None:
            out["values"] = self.values
        if self.sensitivity:
            out["sensitivity"] = self.sensitivity
        return out


def _counts(rows: list[RowResult], role: str) -> dict:
    return {"passed": sum(r.passes is True for r in rows if r.role == role),
            "failed": sum(r.passes is False for r in rows if r.role == role)}


@dataclass
class Comparison:
    """The comparison as data: its rows, the notes (the runs' warnings, undefined rows' reasons),
    the runs, each run's stated inputs and the paper's own inconsistencies."""

    reproduction: str
    rows: list[RowResult]
    notes: list[str]
    runs: dict[str, evaluation.RunData]
    inputs: dict[str, list[dict]] = field(default_factory=dict)
    paper_notes: list[dict] = field(default_factory=list)
    description: str = ""

    @property
    def passed(self) -> int:
        return sum(r.passes is True for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r.passes is False for r in self.rows)

    def to_json(self) -> dict:
        return {"reproduction": self.reproduction, "description": self.description,
                "rows": [r.to_json() for r in self.rows], "passed": self.passed, "failed": self.failed,
                "validation": _counts(self.rows, "validation"), "calibration": _counts(self.rows, "calibration"),
                "inputs": self.inputs, "paper_notes": self.paper_notes, "notes": self.notes}


def _single(run: evaluation.RunData, spec, source: str, key: str):
    if isinstance(spec, str):
        if spec not in run.named:
            raise keyed(source, key, f"no metric {spec!r} in run {run.name}")
        value = run.named[spec]
        return value if isinstance(value, (int, float, Undefined)) else Undefined(f"{spec} is not a number")
    try:
        return spec.evaluate(run)
    except KeyError as exc:
        raise keyed(source, key, exc.args[0]) from None


def _run_value(rep: Reproduction, m, run: str, runs: dict[str, evaluation.RunData], source: str, key: str):
    """The metric ``m`` (a single-run metric or a reduction) of one run."""
    if isinstance(m, evaluation.ReductionMetric):
        base = m.baseline or rep.baseline
        return metrics.reduction_pct(*(_single(runs[r], m.of, source, f"{key}.of") for r in (run, base)))
    return _single(runs[run], m, source, key)


def _row_value(rep: Reproduction, row: Row, runs: dict[str, evaluation.RunData], source: str, key: str):
    """A row's value: a number; for a ranking, {run: value} smallest first."""
    m = row.metric
    if isinstance(m, ORDERED):
        values = {r: _run_value(rep, m.of, r, runs, source, f"{key}.of") for r in m.runs}
        bad = next((v for v in values.values() if isinstance(v, Undefined)), None)
        if bad is not None:
            return bad
        if isinstance(m, TrendMetric):
            return values[m.runs[1]] - values[m.runs[0]]
        return dict(sorted(values.items(), key=lambda kv: kv[1]))
    minus = None
    if isinstance(m, evaluation.DifferenceMetric):
        minus, m = m.minus, m.of
    ours = _run_value(rep, m, row.run, runs, source, key)
    if minus is None:
        return ours
    theirs = _run_value(rep, m, minus, runs, source, key)
    for v in (ours, theirs):
        if isinstance(v, Undefined):
            return v
    return ours - theirs


def _passes(row: Row, value) -> bool | None:
    """A ranking: the paper's order; a trend: the paper's sign; else the tolerance (None: none)."""
    if isinstance(row.metric, RankingMetric):
        return isinstance(value, dict) and list(value) == list(row.paper)
    if isinstance(row.metric, TrendMetric):
        return isinstance(value, float) and value * TRENDS[row.paper] > 0
    return None if row.tolerance is None else row.tolerance.passes(value, row.paper)


def scenario_value(scenario, key: str):
    """The value at a dotted scenario key (``controllers.hub_pd.kp``), as a ``--set`` path names it."""
    value = scenario
    for part in key.split("."):
        value = value[part] if isinstance(value, dict) else getattr(value, part)
    return value


def _same(actual, stated) -> bool:
    if isinstance(stated, (str, bool)):
        return actual == stated
    try:
        return bool(np.allclose(np.asarray(actual, float), np.asarray(stated, float), rtol=1e-9, atol=0.0))
    except (TypeError, ValueError):
        return False


def check_inputs(loaded: Loaded) -> None:
    """Every stated input value (``inputs`` with a ``value``) is what the run's scenario, with its
    overrides, holds at the input's key: an error naming the run otherwise."""
    from flexlink import scenario

    rep = loaded.reproduction
    for name, spec in rep.runs.items():
        stated = [p for p in rep.inputs_of(name) if p.value is not None]
        if not stated:
            continue
        try:
            built = scenario.load(loaded.scenario_path(name), list(spec.set))
        except ScenarioError as exc:
            raise keyed(loaded.source, f"runs.{name}", str(exc)) from None
        for p in stated:
            try:
                actual = scenario_value(built, p.key)
            except (KeyError, AttributeError, TypeError):
                raise keyed(loaded.source, f"runs.{name}", f"input {p.key}: no such scenario key") from None
            if not _same(actual, p.value):
                raise keyed(loaded.source, f"runs.{name}",
                            f"input {p.key}: the file says {p.value!r}, the scenario as run has {actual!r}")


def check_metrics(loaded: Loaded) -> None:
    """Before any run: each run built (not run), its scenario's ``[paper]`` keys, every row's
    metric against each run it reads and the ``[plot]`` series: every problem at once, one
    line each."""
    from flexlink import scenario
    from flexlink.loop import Experiment

    rep, source = loaded.reproduction, loaded.source
    built, problems = {}, []
    for name, spec in rep.runs.items():
        try:
            built[name] = Experiment(scenario.load(loaded.scenario_path(name), list(spec.set)), design=False)
        except ScenarioError as exc:
            problems += [str(keyed(source, f"runs.{name}", line)) for line in str(exc).splitlines()]
        except (ValueError, ArithmeticError):  # a model MuJoCo cannot compile: the run names it
            pass
    for exp in built.values():
        problems += [line for line in metrics.paper_problems(exp) if line not in problems]
    for i, row in enumerate(rep.rows):
        for run in row.runs(rep.baseline):
            if run in built:
                problems += [str(keyed(source, f"rows[{i}].metric", message))
                             for message in evaluation.problems(row.metric, built[run], f"run {run}")]
    if rep.plot is not None:
        names = [n for n in (rep.plot.runs or rep.runs) if n in built]
        for i, key in enumerate(rep.plot.series):
            if names and not any(key in metrics.series_keys(built[n]) for n in names):
                problems.append(str(keyed(source, f"plot.series[{i}]", f"no run of {', '.join(names)} has a series {key!r}")))
    if problems:
        raise ScenarioError("\n".join(problems))


def check(loaded: Loaded) -> None:
    """Everything about a reproduction that can be checked before running it: the stated
    inputs (``check_inputs``) and the metrics (``check_metrics``)."""
    check_inputs(loaded)
    check_metrics(loaded)


def _task(loaded: Loaded, name: str, extra: list[str] = (), save: Path | None = None) -> evaluation.Task:
    spec = loaded.reproduction.runs[name]
    return evaluation.Task(name, str(loaded.scenario_path(name)), tuple(spec.set) + tuple(extra), spec.duration,
                           spec.seed, evaluation.modes_needed(r.metric for r in loaded.reproduction.rows), save)


def run_tasks(loaded: Loaded, tasks: list[evaluation.Task], workers: int = WORKERS) -> list[evaluation.RunData]:
    """Each task's run (``workers`` processes), in the order given; a run that fails is an error
    naming it (``runs.<name>``)."""
    if workers > 1 and len(tasks) > 1:
        done = {}
        with closing(evaluation.in_processes(evaluation.run, tasks, min(workers, len(tasks), os.cpu_count() or 1))) as finished:
            for task, data in finished:  # a bad run (or ^C): the runs not started yet are not started
                done[task] = _succeeded(loaded, task, data)
        return [done[task] for task in tasks]
    return [_succeeded(loaded, task, evaluation.run(task)) for task in tasks]


def _simulated(value):
    if isinstance(value, Undefined):
        return None
    return list(value) if isinstance(value, dict) else float(value)


def compare(loaded: Loaded, save: Path | None = None, workers: int = WORKERS, sensitivity: bool = False,
            checked: bool = False) -> Comparison:
    """Run every run of the reproduction (``workers`` processes) and evaluate its rows; with
    ``sensitivity``, also each row's assumed inputs at their low and high factors. A run that
    fails, or states an input its scenario does not hold, is an error naming it (``runs.<name>``);
    the file is ``check``-ed first unless ``checked``."""
    rep = loaded.reproduction
    if not checked:
        check(loaded)
    tasks = [_task(loaded, name, save=save / f"{name}.rrd" if save else None) for name in rep.runs]
    runs = {d.name: d for d in run_tasks(loaded, tasks, workers)}
    rows, notes = [], []
    for name in runs:
        notes += [f"{name}: {w}" for w in runs[name].record.warnings]
    for i, row in enumerate(rep.rows):
        value = _row_value(rep, row, runs, loaded.source, f"rows[{i}].metric")
        label = rep.label(row)
        if isinstance(value, Undefined):
            notes.append(f"rows[{i}] {row.run or ', '.join(row.metric.runs)} {label}: {value.reason}")
        rows.append(RowResult(row.id, row.role, row.run, label, _simulated(value), row.paper, row.tolerance,
                              _passes(row, value), row.reason, row.source,
                              {k: float(v) for k, v in value.items()} if isinstance(value, dict) else None))
    if sensitivity:
        for result, ranges in zip(rows, sensitivities(loaded, runs, workers)):
            result.sensitivity = ranges
    inputs = {name: [p.model_dump(exclude_defaults=True) | {"provenance": p.provenance} for p in rep.inputs_of(name)]
              for name in rep.runs}
    return Comparison(rep.name, rows, notes, runs, inputs, [n.model_dump() for n in rep.paper_notes], rep.description)


def sensitivities(loaded: Loaded, nominal: dict[str, evaluation.RunData], workers: int = WORKERS) -> list[list[dict]]:
    """For each row, each assumed input it names (``sensitivity``) at ``low`` and ``high`` times its
    value: the runs that state the input rerun with it scaled, the others as run (``nominal``),
    and the row's value at each end: [{input, value, low, high, at_low, at_high}] (a ranking's
    value is its order)."""
    rep = loaded.reproduction
    knobs = {}  # (key, factor) -> {run: override}: the runs that state the input, rerun with it scaled
    for row in rep.rows:
        for key in row.sensitivity:
            for r in row.runs(rep.baseline):
                for p in rep.inputs_of(r):
                    if p.key == key:
                        for factor in (p.low, p.high):
                            knobs.setdefault((key, factor), {})[r] = f"{key}={p.value * factor!r}"
    tasks = [_task(loaded, r, [override]) for which in knobs.values() for r, override in which.items()]
    done = iter(run_tasks(loaded, tasks, workers))
    reruns = {knob: {r: next(done) for r in which} for knob, which in knobs.items()}
    out = []
    for i, row in enumerate(rep.rows):
        ranges = []
        for key in row.sensitivity:
            p = next(p for r in row.runs(rep.baseline) for p in rep.inputs_of(r) if p.key == key)
            ends = [_simulated(_row_value(rep, row, nominal | reruns[(key, factor)], loaded.source, f"rows[{i}].metric"))
                    for factor in (p.low, p.high)]
            ranges.append({"input": key, "value": p.value, "low": p.low, "high": p.high,
                           "at_low": ends[0], "at_high": ends[1]})
        out.append(ranges)
    return out


def _succeeded(loaded: Loaded, task: evaluation.Task, data) -> evaluation.RunData:
    """The run's data; its failure (a bad scenario, a diverged run, a worker that died) as an
    error naming the run."""
    if isinstance(data, evaluation.WorkerDied):
        raise keyed(loaded.source, f"runs.{task.name}", data.reason)
    if not data.record.ok:
        raise keyed(loaded.source, f"runs.{task.name}", data.record.error)
    return data


# ---- the paper's figures, side by side ----------------------------------------------------
def plot(loaded: Loaded, comparison: Comparison, path: Path) -> None:
    """One column per run, one row per series of ``[plot]`` (default: the series every run
    has that a row names), as Mohamed 2005 Figs 7-13 show hub angle and end-point acceleration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rep = loaded.reproduction
    spec = rep.plot
    names = (spec.runs if spec and spec.runs else list(rep.runs))
    series = spec.series if spec else sorted({key for r in rep.rows for leaf in evaluation.leaves(r.metric) for key in evaluation.keys(leaf)})
    if not series:
        raise keyed(loaded.source, "plot.series", "nothing to plot (give [plot] series = [...])")
    for i, key in enumerate(series):  # a series no run has is a typo; one some runs lack, a blank panel
        if not any(key in comparison.runs[name].record.result.series for name in names):
            raise keyed(loaded.source, f"plot.series[{i}]", f"no run of {', '.join(names)} has a series {key!r}")
    fig, axes = plt.subplots(len(series), len(names), figsize=(3.2 * len(names), 2.4 * len(series)),
                             sharex=True, sharey="row", squeeze=False)
    for j, name in enumerate(names):
        run = comparison.runs[name]
        for i, key in enumerate(series):
            ax = axes[i, j]
            if key in run.record.result.series:
                ax.plot(*run.series(key), lw=0.6)
            else:
                ax.text(0.5, 0.5, f"no {key.split('/', 1)[-1]} in this run", ha="center", va="center",
                        transform=ax.transAxes, fontsize=8, color="0.4")
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(name)
            if j == 0:
                unit = next((comparison.runs[n].record.units[key] for n in names if key in comparison.runs[n].record.units), "")
                ax.set_ylabel(metrics.labelled(key.split("/", 1)[-1], unit))
            if i == len(series) - 1:
                ax.set_xlabel("t [s]")
    fig.suptitle(spec.title if spec and spec.title else f"{rep.name}: {rep.description}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)
