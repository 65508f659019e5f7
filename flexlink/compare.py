"""Reproductions: rerun a paper's experiments and compare the figures it reports.

``compare`` runs the runs of a reproduction file (``flexlink.reproduction``; in parallel
processes), evaluates every row (the metric language of ``flexlink.evaluation``) and returns
the comparison as data; the front ends format it (``flexlink compare``, ``flexlink report``).
A row passes on its tolerance, a ranking on the paper's order, a trend on the paper's sign; a
row without a tolerance is reported beside the paper with its reason and not gated (``"pass":
null``, counted in neither ``passed`` nor ``failed``). A row whose metric is undefined for the
run fails, with the reason in the notes. Pass counts are kept apart by role: ``validation``
(a prediction) and ``calibration`` (an input was chosen on the row). ``--sensitivity`` reruns
each row's assumed inputs at their low and high factors (``sensitivities``). Each run checks
that its scenario holds the values its stated inputs give.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexlink import evaluation, files, metrics
from flexlink.errors import keyed
from flexlink.evaluation import ORDERED, TRENDS, RankingMetric, RunData, TrendMetric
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
    inputs: list[tuple[str, object]] = field(default_factory=list)  # (key, value) the scenario must hold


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


def execute(task: Task) -> RunData:
    """Run one scenario (``runner.run_one``) and keep what the rows need; with ``task.save``,
    its recording is written there (one process per call from ``compare``). The inputs the file
    states are checked against the scenario as run."""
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
    for key, stated in task.inputs:
        try:
            actual = scenario_value(exp.scenario, key)
        except (KeyError, AttributeError, TypeError):
            raise keyed(task.source, f"runs.{task.name}", f"input {key}: no such scenario key") from None
        if not _same(actual, stated):
            raise keyed(task.source, f"runs.{task.name}",
                        f"input {key}: the file says {stated!r}, the scenario as run has {actual!r}")
    modes = {}
    for link in exp.rig.links if task.modes else ():
        m, bending = exp.rig.bending_modes(link)
        modes[link] = m.hz[bending[: max(task.modes, exp.scenario.links[link].modes)]].tolist()
    default = next(iter(exp.rig.links)) if len(exp.rig.links) == 1 else None
    return RunData(task.name, record.result, record.metrics, modes, default, record.wall_s, record.warnings)


def _counts(rows: list[dict], role: str) -> dict:
    return {"passed": sum(r["pass"] is True for r in rows if r["role"] == role),
            "failed": sum(r["pass"] is False for r in rows if r["role"] == role)}


@dataclass
class Comparison:
    """The comparison as data: rows of {id, role, run, metric, simulated, paper, tolerance, pass,
    reason, source}, each run's stated inputs, the paper's own inconsistencies."""

    reproduction: str
    rows: list[dict]
    notes: list[str]
    runs: dict[str, RunData]
    inputs: dict[str, list[dict]] = field(default_factory=dict)
    paper_notes: list[dict] = field(default_factory=list)
    description: str = ""

    @property
    def passed(self) -> int:
        return sum(r["pass"] is True for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r["pass"] is False for r in self.rows)

    def to_json(self) -> dict:
        return {"reproduction": self.reproduction, "description": self.description, "rows": self.rows,
                "passed": self.passed, "failed": self.failed, "validation": _counts(self.rows, "validation"),
                "calibration": _counts(self.rows, "calibration"), "inputs": self.inputs,
                "paper_notes": self.paper_notes, "notes": self.notes}


def _single(run: RunData, spec, source: str, key: str):
    if isinstance(spec, str):
        if spec not in run.named:
            raise keyed(source, key, f"no metric {spec!r} in run {run.name}")
        value = run.named[spec]
        return value if isinstance(value, (int, float, Undefined)) else Undefined(f"{spec} is not a number")
    try:
        return spec.evaluate(run)
    except KeyError as exc:
        raise keyed(source, key, exc.args[0]) from None


def _run_value(rep: Reproduction, m, run: str, runs: dict[str, RunData], source: str, key: str):
    """The metric ``m`` (a single-run metric or a reduction) of one run."""
    if isinstance(m, evaluation.ReductionMetric):
        base = m.baseline or rep.baseline
        return metrics.reduction_pct(*(_single(runs[r], m.of, source, f"{key}.of") for r in (run, base)))
    return _single(runs[run], m, source, key)


def _row_value(rep: Reproduction, row: Row, runs: dict[str, RunData], source: str, key: str):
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


def _spectral_modes(rep: Reproduction) -> int:
    return max([leaf.mode for r in rep.rows for leaf in evaluation.leaves(r.metric)
                if isinstance(leaf, evaluation.SpectralMetric) and leaf.frequencies_hz is None] + [0])


def _task(loaded: Loaded, name: str, extra: list[str] = (), save: Path | None = None) -> Task:
    spec = loaded.reproduction.runs[name]
    stated = [(p.key, p.value) for p in loaded.reproduction.inputs_of(name) if p.value is not None and not extra]
    return Task(name, loaded.scenario_path(name), list(spec.set) + list(extra), spec.duration, spec.seed,
                _spectral_modes(loaded.reproduction), loaded.source, save, stated)


def run_tasks(tasks: list[Task], workers: int = WORKERS) -> list[RunData]:
    """``execute`` every task, in ``workers`` processes."""
    if workers > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(tasks), os.cpu_count() or 1)) as pool:
            futures = [pool.submit(execute, task) for task in tasks]
            try:
                return [f.result() for f in futures]
            except BaseException:  # a bad run (or ^C): the runs not started yet are not started
                for f in futures:
                    f.cancel()
                raise
    return [execute(t) for t in tasks]


def _simulated(value):
    if isinstance(value, Undefined):
        return None
    return list(value) if isinstance(value, dict) else float(value)


def compare(loaded: Loaded, save: Path | None = None, workers: int = WORKERS, sensitivity: bool = False) -> Comparison:
    """Run every run of the reproduction (``workers`` processes) and evaluate its rows; with
    ``sensitivity``, also each row's assumed inputs at their low and high factors."""
    rep = loaded.reproduction
    tasks = [_task(loaded, name, save=save / f"{name}.rrd" if save else None) for name in rep.runs]
    runs = {d.name: d for d in run_tasks(tasks, workers)}
    rows, notes = [], []
    for name in runs:
        notes += [f"{name}: {w}" for w in runs[name].warnings]
    for i, row in enumerate(rep.rows):
        value = _row_value(rep, row, runs, loaded.source, f"rows[{i}].metric")
        label = rep.label(row)
        if isinstance(value, Undefined):
            notes.append(f"rows[{i}] {row.run or ', '.join(row.metric.runs)} {label}: {value.reason}")
        out = {"id": row.id, "role": row.role, "run": row.run, "metric": label, "simulated": _simulated(value),
               "paper": row.paper,
               "tolerance": None if row.tolerance is None else row.tolerance.model_dump(exclude_none=True),
               "pass": _passes(row, value), "reason": row.reason, "source": row.source}
        if isinstance(value, dict):
            out["values"] = {k: float(v) for k, v in value.items()}
        rows.append(out)
    if sensitivity:
        for row, ranges in zip(rows, sensitivities(loaded, runs, workers)):
            if ranges:
                row["sensitivity"] = ranges
    inputs = {name: [p.model_dump(exclude_defaults=True) | {"provenance": p.provenance} for p in rep.inputs_of(name)]
              for name in rep.runs}
    return Comparison(rep.name, rows, notes, runs, inputs, [n.model_dump() for n in rep.paper_notes], rep.description)


def sensitivities(loaded: Loaded, nominal: dict[str, RunData], workers: int = WORKERS) -> list[list[dict]]:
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
    done = iter(run_tasks(tasks, workers))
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


def tolerance_text(tolerance: dict | None) -> str:
    """A row's tolerance as a table shows it (``±30 %``, ``>= 90``; ``reported``: not gated)."""
    return "reported" if tolerance is None else Tolerance.model_validate(tolerance).text()


def gate_text(row: dict) -> str:
    """What gates a row of ``Comparison.rows``: its tolerance, ``same order``, ``same sign``, or
    ``reported: <reason>``."""
    if row["tolerance"] is not None:
        return tolerance_text(row["tolerance"])
    if row["reason"] is None:
        return "same order" if isinstance(row["paper"], list) else "same sign"
    return f"reported: {row['reason']}"


def value_text(value) -> str:
    """A row's simulated or paper value: a number, an order (``a < b < c``) or a sign."""
    if isinstance(value, list):
        return " < ".join(value)
    return value if isinstance(value, str) else metrics.text(value)


def counts_text(report: dict) -> str:
    """``validation 10 passed, 4 failed; calibration 3 passed, 0 failed; 2 reported``."""
    v, c = report["validation"], report["calibration"]
    reported = sum(r["pass"] is None for r in report["rows"])
    return (f"validation {v['passed']} passed, {v['failed']} failed; calibration {c['passed']} passed, "
            f"{c['failed']} failed; {reported} reported")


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
