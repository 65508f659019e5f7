"""Reproductions: rerun a paper's experiments and compare the figures it reports.

A reproduction file (``reproductions/<name>.toml``) names its **runs** (a scenario, relative to
the file, with ``set`` overrides; one may be the ``baseline``) and its **rows**: for one run, a
metric, the paper's value, a tolerance and the source in the paper. ``compare`` runs the runs
(in parallel processes), evaluates every row and returns the comparison as data; the front
ends format it (``flexlink compare``). Example::

    name = "seed004"
    description = "Mohamed et al. 2005: PD, input shaping, low-pass filter, strain feedback"
    baseline = "pd"                        # the run that ``reduction`` rows compare against

    [runs.pd]
    scenario = "../scenarios/seed004_single_link_pd_chain.toml"
    set = ["simulation.duration=4.0"]      # --set overrides, optional
    # duration = 4.0, seed = 0             # optional

    [[rows]]
    run = "pd"
    metric = "step.hub_pd.rise_time"       # a metric of `flexlink run`, by name
    paper = 0.098
    tolerance = { rel = 0.3 }              # |sim - paper| <= 0.3 |paper|
    source = "section 4.1"

    [[rows]]
    run = "zvdd"
    metric = { kind = "reduction", of = { kind = "window", series = "sensors/tip_accel.y",
               stat = "peak", t0 = 3.0, t1 = 4.0 } }
    paper = 100.0
    tolerance = { min = 90 }               # sim >= 90
    source = "Fig. 14"

    [plot]                                 # optional: what --plot draws, one column per run
    series = ["sensors/hub_angle", "sensors/tip_accel.y"]

Metrics of a row (``metric``): a name of ``flexlink.metrics.evaluate`` (a number), or a table
by ``kind``:

* ``window``: ``stat`` (rms, peak = max |y|, mean, mean_abs, peak_to_peak) of ``series`` (a key
  of the run's result: ``sensors/<channel>``, ``actuators/<name>``) over [``t0``, ``t1``] s;
* ``spectral_peak``: the frequency [Hz] of the Welch PSD peak of ``series`` nearest target
  ``mode`` (1-based) among ``frequencies_hz`` (default: the model's in-plane bending modes of
  ``link``), over [t0, t1], Welch segments of ``segment`` s (default half the window);
  ``mode_amplitude``: the height of that peak in the amplitude spectrum (a sine of amplitude a
  shows a), the amplitude at a mode;
* ``attenuation``: 100 (1 - m_after / m_before) [%] of a ``window`` / ``mode_amplitude`` metric
  ``of`` between the windows ``before`` and ``after`` ([t0, t1]) of one run;
* ``reduction``: 100 (1 - m / m_baseline) [%] of the metric ``of`` of this run against the run
  ``baseline`` (default: the file's);
* ``amplitude_error``: seed 002's maximum amplitude error [%] of an estimate ``series`` against
  a ``reference`` series of the same run (an estimator's output against a true value the rig
  measures independently, e.g. ``modal_coordinate`` sensors), 100 max |series - reference| /
  max |reference| over [t0, t1] at the estimate's instants (``metrics.amplitude_error_pct``);
* ``difference``: the metric ``of`` of this run minus that of the run ``minus``.

Tolerances (``tolerance``, every bound given must hold): ``rel`` (|sim - paper| <= rel |paper|),
``abs`` (|sim - paper| <= abs), ``min`` (sim >= min), ``max`` (sim <= max). A row without a
tolerance is reported beside the paper and not gated (``"pass": null``, counted in neither
``passed`` nor ``failed``), for figures that follow from values the paper does not give. A row
whose metric is undefined for the run fails, with the reason in the notes.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError, model_validator

from flexlink import files, metrics
from flexlink.errors import ScenarioError, keyed
from flexlink.metrics import Undefined
from flexlink.scenario import read_toml
from flexlink.validation import validation_problems

WORKERS = 2


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Window = tuple[float, float]


# ---- metrics of one run -------------------------------------------------------------------
class WindowMetric(_Strict):
    kind: Literal["window"]
    series: str
    stat: Literal[metrics.WINDOW_STATS] = "peak"
    t0: float | None = None
    t1: float | None = None

    def label(self) -> str:
        return f"{self.stat}({self.series}{_span(self.t0, self.t1)})"

    def evaluate(self, run: RunData, t0=None, t1=None):
        t, y = run.series(self.series)
        return metrics.window_stat(t, y, self.stat, self.t0 if t0 is None else t0, self.t1 if t1 is None else t1)


class SpectralMetric(_Strict):
    kind: Literal["spectral_peak", "mode_amplitude"]
    series: str
    mode: Annotated[int, Field(ge=1)] = 1
    frequencies_hz: Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=1)] | None = None
    link: str | None = None
    t0: float | None = None
    t1: float | None = None
    segment: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _mode(self):
        if self.frequencies_hz is not None and self.mode > len(self.frequencies_hz):
            raise ValueError(f"mode {self.mode}: frequencies_hz has {len(self.frequencies_hz)} entries")
        return self

    def label(self) -> str:
        among = "model" if self.frequencies_hz is None else "/".join(f"{f:g}" for f in self.frequencies_hz)
        return f"{self.kind}({self.series}, mode {self.mode} of {among} Hz{_span(self.t0, self.t1)})"

    def evaluate(self, run: RunData, t0=None, t1=None):
        t, y = metrics.window(*run.series(self.series), self.t0 if t0 is None else t0, self.t1 if t1 is None else t1)
        if len(t) < 8:
            return Undefined(f"{len(t)} samples in the window: too few for a spectrum")
        targets = self.frequencies_hz or run.model_hz(self.link, self.mode)
        if isinstance(targets, Undefined):
            return targets
        if self.kind == "spectral_peak":
            f, p = metrics.welch_psd(t, y, self.segment)
        else:
            f, p = metrics.amplitude_spectrum(t, y)
        found = metrics.nearest_peaks(f, p, targets)[self.mode - 1]
        if isinstance(found, Undefined):
            return found
        return found[0] if self.kind == "spectral_peak" else found[1]


class AttenuationMetric(_Strict):
    kind: Literal["attenuation"]
    of: Annotated[Union[WindowMetric, SpectralMetric], Field(discriminator="kind")]
    before: Window
    after: Window

    def label(self) -> str:
        return f"attenuation({self.of.label()}, {_window(self.before)} -> {_window(self.after)} s)"

    def evaluate(self, run: RunData):
        return metrics.reduction_pct(self.of.evaluate(run, *self.after), self.of.evaluate(run, *self.before))


class AmplitudeErrorMetric(_Strict):
    kind: Literal["amplitude_error"]
    series: str  # the estimate
    reference: str  # the true value, an independent series of the same run
    t0: float | None = None
    t1: float | None = None

    def label(self) -> str:
        return f"amplitude_error({self.series} vs {self.reference}{_span(self.t0, self.t1)})"

    def evaluate(self, run: RunData):
        return metrics.amplitude_error_pct(*run.series(self.series), *run.series(self.reference), self.t0, self.t1)


def _tag(value) -> str | None:
    """The union member a metric table validates as: its ``kind``; a string names a metric."""
    if isinstance(value, str):
        return "name"
    return value.get("kind") if isinstance(value, dict) else getattr(value, "kind", None)


def _metrics(*classes) -> object:
    """A union of a metric name and the metric tables ``classes``, told apart by ``_tag``, so a
    bad table is reported against its own keys."""
    members = [Annotated[str, Tag("name")]]
    for cls in classes:
        members += [Annotated[cls, Tag(kind)] for kind in cls.model_fields["kind"].annotation.__args__]
    return Annotated[Union[tuple(members)], Discriminator(_tag)]


SingleRun = _metrics(WindowMetric, SpectralMetric, AttenuationMetric, AmplitudeErrorMetric)


def _label(spec) -> str:
    return spec if isinstance(spec, str) else spec.label()


def _span(t0, t1) -> str:
    return "" if t0 is None and t1 is None else f", {_window((t0, t1))} s"


def _window(w) -> str:
    return f"{'' if w[0] is None else f'{w[0]:g}'}-{'' if w[1] is None else f'{w[1]:g}'}"


# ---- metrics across runs ------------------------------------------------------------------
class ReductionMetric(_Strict):
    kind: Literal["reduction"]
    of: SingleRun
    baseline: str | None = None

    def label(self, baseline: str | None = None) -> str:
        return f"reduction({_label(self.of)} vs {self.baseline or baseline})"


class DifferenceMetric(_Strict):
    kind: Literal["difference"]
    of: _metrics(WindowMetric, SpectralMetric, AttenuationMetric, AmplitudeErrorMetric, ReductionMetric)
    minus: str

    def label(self, baseline: str | None = None) -> str:
        inner = self.of.label(baseline) if isinstance(self.of, ReductionMetric) else _label(self.of)
        return f"{inner} minus {self.minus}"


RowMetric = _metrics(WindowMetric, SpectralMetric, AttenuationMetric, AmplitudeErrorMetric, ReductionMetric,
                     DifferenceMetric)


# ---- the file -----------------------------------------------------------------------------
class Tolerance(_Strict):
    rel: Annotated[float, Field(ge=0)] | None = None
    abs: Annotated[float, Field(ge=0)] | None = None
    min: float | None = None
    max: float | None = None

    @model_validator(mode="after")
    def _some(self):
        if all(v is None for v in (self.rel, self.abs, self.min, self.max)):
            raise ValueError("give at least one of rel, abs, min, max")
        return self

    def passes(self, simulated, paper: float) -> bool:
        if not isinstance(simulated, (int, float)) or isinstance(simulated, bool):
            return False
        checks = [self.rel is None or abs(simulated - paper) <= self.rel * abs(paper),
                  self.abs is None or abs(simulated - paper) <= self.abs,
                  self.min is None or simulated >= self.min,
                  self.max is None or simulated <= self.max]
        return all(checks)

    def text(self) -> str:
        parts = []
        if self.rel is not None:
            parts.append(f"±{100 * self.rel:g} %")
        if self.abs is not None:
            parts.append(f"±{self.abs:g}")
        if self.min is not None:
            parts.append(f">= {self.min:g}")
        if self.max is not None:
            parts.append(f"<= {self.max:g}")
        return ", ".join(parts)


class RunSpec(_Strict):
    scenario: str
    set: list[str] = []
    duration: Annotated[float, Field(gt=0)] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    description: str = ""


class Row(_Strict):
    run: str
    metric: RowMetric
    paper: float
    tolerance: Tolerance | None = None  # None: the row is reported beside the paper, not gated
    source: str
    label: str | None = None  # shown instead of the metric's own label


class PlotSpec(_Strict):
    series: Annotated[list[str], Field(min_length=1)]
    runs: list[str] | None = None  # default: every run, in file order
    title: str | None = None


class Reproduction(_Strict):
    name: str
    description: str = ""
    baseline: str | None = None
    runs: Annotated[dict[str, RunSpec], Field(min_length=1)]
    rows: Annotated[list[Row], Field(min_length=1)]
    plot: PlotSpec | None = None

    @model_validator(mode="after")
    def _names(self):
        def known(run: str, key: str):
            if run not in self.runs:
                raise ValueError(f"{key}: no run {run!r} (runs: {', '.join(self.runs)})")

        if self.baseline is not None:
            known(self.baseline, "baseline")
        for i, row in enumerate(self.rows):
            known(row.run, f"rows[{i}].run")
            m = row.metric
            if isinstance(m, DifferenceMetric):
                known(m.minus, f"rows[{i}].metric.minus")
                m = m.of
            if isinstance(m, ReductionMetric):
                if (m.baseline or self.baseline) is None:
                    raise ValueError(f"rows[{i}].metric.baseline: a reduction needs a baseline run (here or in the file)")
                known(m.baseline or self.baseline, f"rows[{i}].metric.baseline")
        for run in (self.plot.runs or []) if self.plot else []:
            known(run, "plot.runs")
        return self

    def label(self, row: Row) -> str:
        if row.label:
            return row.label
        m = row.metric
        return m.label(self.baseline) if isinstance(m, (ReductionMetric, DifferenceMetric)) else _label(m)


@dataclass
class Loaded:
    reproduction: Reproduction
    source: str
    folder: Path

    def scenario_path(self, run: str) -> Path:
        return self.folder / self.reproduction.runs[run].scenario


def load(path: str | Path) -> Loaded:
    """Read and validate a reproduction file; errors are one line naming the file and key."""
    path = Path(path)
    source = str(path)
    data = read_toml(path, "reproduction")
    data.setdefault("name", path.stem)
    try:
        rep = Reproduction.model_validate(data)
    except ValidationError as exc:
        # a cross-reference error names its key itself: "file: (top level): rows[2].run: ..."
        problems = [line.replace(": (top level): ", ": ", 1) for line in validation_problems(source, data, exc)]
        raise ScenarioError("\n".join(problems)) from None
    loaded = Loaded(rep, source, path.parent)
    for name in rep.runs:
        if not loaded.scenario_path(name).is_file():
            raise keyed(source, f"runs.{name}.scenario", f"no such file {str(loaded.scenario_path(name))!r}")
    return loaded


# ---- running ------------------------------------------------------------------------------
@dataclass
class RunData:
    """What a worker hands back of one run: its result, and the model modes its rig has."""

    name: str
    result: object
    named: dict
    modes_hz: dict[str, list[float]]
    default_link: str | None
    wall_s: float = 0.0
    warnings: list[str] = field(default_factory=list)

    def series(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        if key not in self.result.series:
            raise KeyError(f"no series {key!r} in run {self.name} (has: {', '.join(sorted(self.result.keys()))})")
        return self.result.t(key), self.result[key]

    def model_hz(self, link: str | None, mode: int):
        name = link or self.default_link
        if name is None:
            return Undefined(f"the rig has links {', '.join(self.modes_hz)}: name one with link = ...")
        if name not in self.modes_hz:
            return Undefined(f"no link {name!r}")
        hz = self.modes_hz[name]
        return hz if len(hz) >= mode else Undefined(f"link {name} reports {len(hz)} modes, not {mode}")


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


def execute(task: Task) -> RunData:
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
    return RunData(task.name, record.result, record.metrics, modes, default, record.wall_s, record.warnings)


@dataclass
class Comparison:
    """The comparison as data: rows of {run, metric, simulated, paper, tolerance, pass, source}."""

    reproduction: str
    rows: list[dict]
    notes: list[str]
    runs: dict[str, RunData]

    @property
    def passed(self) -> int:
        return sum(r["pass"] is True for r in self.rows)

    @property
    def failed(self) -> int:
        return sum(r["pass"] is False for r in self.rows)

    def to_json(self) -> dict:
        return {"reproduction": self.reproduction, "rows": self.rows, "passed": self.passed,
                "failed": self.failed, "notes": self.notes}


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


def _row_value(rep: Reproduction, row: Row, runs: dict[str, RunData], source: str, key: str):
    m = row.metric
    minus = None
    if isinstance(m, DifferenceMetric):
        minus, m = m.minus, m.of

    def value(run: str):
        if isinstance(m, ReductionMetric):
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
    modes = max([leaf.mode for r in rep.rows for leaf in _leaves(r.metric)
                 if isinstance(leaf, SpectralMetric) and leaf.frequencies_hz is None] + [0])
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
    series = spec.series if spec else sorted({key for r in rep.rows for leaf in _leaves(r.metric) for key in _keys(leaf)})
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


def _leaves(m):
    """The metric tables on series (window, spectral, amplitude error) inside a row's metric."""
    if isinstance(m, (WindowMetric, SpectralMetric, AmplitudeErrorMetric)):
        yield m
    elif isinstance(m, (AttenuationMetric, ReductionMetric, DifferenceMetric)):
        yield from _leaves(m.of)


def _keys(leaf) -> list[str]:
    """The series a leaf metric reads."""
    return [leaf.series, leaf.reference] if isinstance(leaf, AmplitudeErrorMetric) else [leaf.series]
