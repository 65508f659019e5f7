"""Reproductions: rerun a paper's experiments and compare the figures it reports.

``compare`` runs the runs of a reproduction file (``flexlink.reproduction``; in parallel
processes, ``flexlink.evaluation``), evaluates every row and returns the comparison as data; the
front ends format it (``flexlink compare``). A row without a tolerance is reported beside the
paper and not gated (``"pass": null``, counted in neither ``passed`` nor ``failed``). A row whose
metric is undefined for the run fails, with the reason in the notes.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from flexlink import evaluation, files, metrics
from flexlink.errors import keyed
from flexlink.metrics import Undefined
from flexlink.reproduction import Loaded, Reproduction, Row, Tolerance

WORKERS = 2


# ---- running ------------------------------------------------------------------------------
@dataclass
class Task:
    name: str
    scenario: Path
    overrides: list[str]
    duration: float | None
    seed: int | None
    modes: int  # how many model modes of each link the rows ask for (0: none, skip the modal analysis)
    source: str  # the reproduction file, for errors
    save: Path | None = None


def execute(task: Task) -> evaluation.RunData:
    """Run one scenario (``runner.run_one``) and keep what the rows need; with ``task.save``,
    its recording is written there (one process per call from ``compare``)."""
    from flexlink.runner import run_one

    built = {}

    @contextmanager
    def watch(exp):
        built["exp"] = exp
        if task.save is None:
            yield None
            return
        from flexlink import recording

        with files.atomic_output(task.save) as tmp, recording.record(exp, save=tmp) as recorder:
            yield recorder

    record = run_one(task.scenario, task.overrides, task.duration, task.seed, watch=watch)
    if not record.ok:
        raise keyed(task.source, f"runs.{task.name}", record.error)
    exp = built["exp"]
    modes = {}
    for link in exp.rig.links if task.modes else ():
        m, bending = exp.rig.bending_modes(link)
        modes[link] = m.hz[bending[: max(task.modes, exp.scenario.links[link].modes)]].tolist()
    default = next(iter(exp.rig.links)) if len(exp.rig.links) == 1 else None
    return evaluation.RunData(task.name, record.result, record.metrics, modes, default, record.wall_s, record.warnings)


@dataclass
class Comparison:
    """The comparison as data: rows of {run, metric, simulated, paper, tolerance, pass, source}."""

    reproduction: str
    rows: list[dict]
    notes: list[str]
    runs: dict[str, evaluation.RunData]

    @property
    def passed(self) -> int:
        return sum(r["pass"] is True for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r["pass"] is False for r in self.rows)

    def to_json(self) -> dict:
        return {"reproduction": self.reproduction, "rows": self.rows, "passed": self.passed,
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
    """Run every run of the reproduction (``workers`` processes) and evaluate its rows."""
    rep = loaded.reproduction
    modes = max([leaf.mode for r in rep.rows for leaf in evaluation.leaves(r.metric)
                 if isinstance(leaf, evaluation.SpectralMetric) and leaf.frequencies_hz is None] + [0])
    tasks = [Task(name, loaded.scenario_path(name), list(spec.set), spec.duration, spec.seed, modes, loaded.source,
                  save / f"{name}.rrd" if save else None) for name, spec in rep.runs.items()]
    if workers > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(tasks), os.cpu_count() or 1)) as pool:
            futures = [pool.submit(execute, task) for task in tasks]
            try:
                done = [f.result() for f in futures]
            except BaseException:  # a bad run (or ^C): the runs not started yet are not started
                for f in futures:
                    f.cancel()
                raise
    else:
        done = [execute(t) for t in tasks]
    runs = {d.name: d for d in done}
    rows, notes = [], []
    for name in runs:
        notes += [f"{name}: {w}" for w in runs[name].warnings]
    for i, row in enumerate(rep.rows):
        value = _row_value(rep, row, runs, loaded.source, f"rows[{i}].metric")
        label = rep.label(row)
        if isinstance(value, Undefined):
            notes.append(f"rows[{i}] {row.run} {label}: {value.reason}")
        simulated = None if isinstance(value, Undefined) else float(value)
        rows.append({"run": row.run, "metric": label, "simulated": simulated, "paper": row.paper,
                     "tolerance": None if row.tolerance is None else row.tolerance.model_dump(exclude_none=True),
                     "pass": None if row.tolerance is None else row.tolerance.passes(simulated, row.paper),
                     "source": row.source})
    return Comparison(rep.name, rows, notes, runs)


def tolerance_text(tolerance: dict | None) -> str:
    """A row's tolerance as a table shows it (``±30 %``, ``>= 90``; ``reported``: not gated)."""
    return "reported" if tolerance is None else Tolerance.model_validate(tolerance).text()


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
