"""Reproductions: rerun a paper's experiments and compare the figures it reports.

``compare`` runs the runs of a reproduction file (``flexlink.reproduction``; in parallel
processes, ``flexlink.evaluation``), evaluates every row and returns the comparison as data; the
front ends format it (``flexlink compare``). A row without a tolerance is reported beside the
paper and not gated (``"pass": null``, counted in neither ``passed`` nor ``failed``). A row whose
metric is undefined for the run fails, with the reason in the notes.
"""

from __future__ import annotations

import os
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

from flexlink import evaluation, metrics
from flexlink.errors import keyed
from flexlink.metrics import Undefined
from flexlink.reproduction import Loaded, Reproduction, Row, Tolerance

WORKERS = 2


# ---- running ------------------------------------------------------------------------------
@dataclass
class RowResult:
    """One row of the comparison: the simulated value (None: undefined, the reason in the
    notes) beside the paper's; ``passes`` is None for a row without a tolerance (not gated)."""

    run: str
    metric: str  # the row's label
    simulated: float | None
    paper: float
    tolerance: Tolerance | None
    passes: bool | None
    source: str

    def to_json(self) -> dict:
        return {"run": self.run, "metric": self.metric, "simulated": self.simulated, "paper": self.paper,
                "tolerance": None if self.tolerance is None else self.tolerance.model_dump(exclude_none=True),
                "pass": self.passes, "source": self.source}


@dataclass
class Comparison:
    """The comparison as data: its rows, the notes (the runs' warnings, undefined rows' reasons)
    and the runs."""

    reproduction: str
    rows: list[RowResult]
    notes: list[str]
    runs: dict[str, evaluation.RunData]

    @property
    def passed(self) -> int:
        return sum(r.passes is True for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r.passes is False for r in self.rows)

    def to_json(self) -> dict:
        return {"reproduction": self.reproduction, "rows": [r.to_json() for r in self.rows], "passed": self.passed,
                "failed": self.failed, "notes": self.notes}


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


def _row_value(rep: Reproduction, row: Row, runs: dict[str, evaluation.RunData], source: str, key: str):
    m = row.metric
    minus = None
    if isinstance(m, evaluation.DifferenceMetric):
        minus, m = m.minus, m.of

    def value(run: str):
        if isinstance(m, evaluation.ReductionMetric):
            base = m.baseline or rep.baseline
            return metrics.reduction_pct(*(_single(runs[r], m.of, source, f"{key}.of") for r in (run, base)))
        return _single(runs[run], m, source, key)

    ours = value(row.run)
    if minus is None:
        return ours
    theirs = value(minus)
    for v in (ours, theirs):
        if isinstance(v, Undefined):
            return v
    return ours - theirs


def compare(loaded: Loaded, save: Path | None = None, workers: int = WORKERS) -> Comparison:
    """Run every run of the reproduction (``workers`` processes) and evaluate its rows; a run
    that fails is an error naming it (``runs.<name>``)."""
    rep = loaded.reproduction
    modes = evaluation.modes_needed(r.metric for r in rep.rows)
    tasks = [evaluation.Task(name, str(loaded.scenario_path(name)), tuple(spec.set), spec.duration, spec.seed, modes,
                             save / f"{name}.rrd" if save else None) for name, spec in rep.runs.items()]
    done = {}
    if workers > 1 and len(tasks) > 1:
        with closing(evaluation.in_processes(evaluation.run, tasks, min(workers, len(tasks), os.cpu_count() or 1))) as finished:
            for task, data in finished:  # a bad run (or ^C): the runs not started yet are not started
                done[task.name] = _succeeded(loaded, task, data)
    else:
        done = {task.name: _succeeded(loaded, task, evaluation.run(task)) for task in tasks}
    runs = {name: done[name] for name in rep.runs}
    rows, notes = [], []
    for name in runs:
        notes += [f"{name}: {w}" for w in runs[name].record.warnings]
    for i, row in enumerate(rep.rows):
        value = _row_value(rep, row, runs, loaded.source, f"rows[{i}].metric")
        label = rep.label(row)
        if isinstance(value, Undefined):
            notes.append(f"rows[{i}] {row.run} {label}: {value.reason}")
        simulated = None if isinstance(value, Undefined) else float(value)
        rows.append(RowResult(row.run, label, simulated, row.paper, row.tolerance,
                              None if row.tolerance is None else row.tolerance.passes(simulated, row.paper), row.source))
    return Comparison(rep.name, rows, notes, runs)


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
    has that a row names), as seed 004 Figs 7-13 show hub angle and end-point acceleration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rep = loaded.reproduction
    spec = rep.plot
    names = (spec.runs if spec and spec.runs else list(rep.runs))
    series = spec.series if spec else sorted({key for r in rep.rows for leaf in evaluation.leaves(r.metric) for key in evaluation.keys(leaf)})
    if not series:
        raise keyed(loaded.source, "plot.series", "nothing to plot (give [plot] series = [...])")
    fig, axes = plt.subplots(len(series), len(names), figsize=(3.2 * len(names), 2.4 * len(series)),
                             sharex=True, sharey="row", squeeze=False)
    for j, name in enumerate(names):
        run = comparison.runs[name]
        for i, key in enumerate(series):
            ax = axes[i, j]
            try:
                t, y = run.series(key)
            except KeyError as exc:
                raise keyed(loaded.source, f"plot.series[{i}]", exc.args[0]) from None
            ax.plot(t, y, lw=0.6)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(name)
            if j == 0:
                ax.set_ylabel(key.split("/", 1)[-1])
            if i == len(series) - 1:
                ax.set_xlabel("t [s]")
    fig.suptitle(spec.title if spec and spec.title else f"{rep.name}: {rep.description}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)
