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


class DominantPeakMetric(_Strict):
    """The frequency [Hz] of peak ``index`` (1-based, ascending in frequency) among the ``peaks``
    highest peaks of the Welch PSD of ``series`` over [t0, t1], wherever they lie (seed 004's
    "dominated by the first three modes, 3.3, 19 and 48 Hz", Fig. 8): ``metrics.dominant_peaks``."""

    kind: Literal["dominant_peak"]
    series: str
    peaks: Annotated[int, Field(ge=1)] = 3
    index: Annotated[int, Field(ge=1)] = 1
    t0: float | None = None
    t1: float | None = None
    segment: Annotated[float, Field(gt=0)] | None = None

    @model_validator(mode="after")
    def _index(self):
        if self.index > self.peaks:
            raise ValueError(f"index {self.index}: only the {self.peaks} highest peaks are taken")
        return self

    def label(self) -> str:
        return f"dominant_peak({self.series}, {self.index} of the {self.peaks} highest PSD peaks{_span(self.t0, self.t1)})"

    def evaluate(self, run: RunData, t0=None, t1=None):
        t, y = metrics.window(*run.series(self.series), self.t0 if t0 is None else t0, self.t1 if t1 is None else t1)
        if len(t) < 8:
            return Undefined(f"{len(t)} samples in the window: too few for a spectrum")
        found = metrics.dominant_peaks(*metrics.welch_psd(t, y, self.segment), self.peaks)
        return found if isinstance(found, Undefined) else found[self.index - 1]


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


SingleRun = _metrics(WindowMetric, SpectralMetric, DominantPeakMetric, AttenuationMetric, AmplitudeErrorMetric)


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
    of: _metrics(WindowMetric, SpectralMetric, DominantPeakMetric, AttenuationMetric, AmplitudeErrorMetric,
                 ReductionMetric)
    minus: str

    def label(self, baseline: str | None = None) -> str:
        inner = self.of.label(baseline) if isinstance(self.of, ReductionMetric) else _label(self.of)
        return f"{inner} minus {self.minus}"


class RankingMetric(_Strict):
    """The order of ``runs`` by the metric ``of``, smallest first; the row's ``paper`` is the
    paper's order (run names, smallest first) and the row passes when the two are the same:
    unit-free, for a paper's "least effort", "faster", "best"."""

    kind: Literal["ranking"]
    of: _metrics(WindowMetric, SpectralMetric, DominantPeakMetric, AttenuationMetric, AmplitudeErrorMetric,
                 ReductionMetric)
    runs: Annotated[list[str], Field(min_length=2)]

    def label(self, baseline: str | None = None) -> str:
        inner = self.of.label(baseline) if isinstance(self.of, ReductionMetric) else _label(self.of)
        return f"order of {', '.join(self.runs)} by {inner}"


class TrendMetric(_Strict):
    """The change of the metric ``of`` from run ``runs[0]`` to run ``runs[1]`` (the second's
    value minus the first's); the row's ``paper`` is the sign the paper states, "rises" or
    "falls", and the row passes when the change has that sign."""

    kind: Literal["trend"]
    of: _metrics(WindowMetric, SpectralMetric, DominantPeakMetric, AttenuationMetric, AmplitudeErrorMetric,
                 ReductionMetric)
    runs: Annotated[list[str], Field(min_length=2, max_length=2)]

    def label(self, baseline: str | None = None) -> str:
        inner = self.of.label(baseline) if isinstance(self.of, ReductionMetric) else _label(self.of)
        return f"change of {inner} from {self.runs[0]} to {self.runs[1]}"


RowMetric = _metrics(WindowMetric, SpectralMetric, DominantPeakMetric, AttenuationMetric, AmplitudeErrorMetric,
                     ReductionMetric, DifferenceMetric, RankingMetric, TrendMetric)
ORDERED = (RankingMetric, TrendMetric)  # rows gated on an order or a sign, not a tolerance
TRENDS = {"rises": 1.0, "falls": -1.0}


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


class Input(_Strict):
    """One input of a run and where it comes from (``provenance``): ``printed``, the paper's value
    as printed (``source``: where, and the unit read); ``calibrated``, fitted to measured data
    (``source``: which figure, by which command; ``calibrated_by``: the ids of this file's rows it
    was chosen on, which are then calibration rows); ``assumed``, by a stated rule (``source``:
    the rule, a design method, a datasheet). With a ``value``, ``key`` is a scenario key (a
    ``--set`` path) and the run checks that the scenario holds that value; ``low`` and ``high``
    are the factors ``compare --sensitivity`` reruns an assumed number at."""

    key: str
    value: float | str | list[float] | None = None
    provenance: Literal["printed", "calibrated", "assumed"]
    source: Annotated[str, Field(min_length=1)]
    calibrated_by: list[str] = []
    low: Annotated[float, Field(gt=0)] = 0.5
    high: Annotated[float, Field(gt=0)] = 2.0

    @model_validator(mode="after")
    def _calibrated(self):
        if self.calibrated_by and self.provenance != "calibrated":
            raise ValueError(f"calibrated_by: a {self.provenance} input was not chosen on a row")
        return self


class RunSpec(_Strict):
    scenario: str
    set: list[str] = []
    duration: Annotated[float, Field(gt=0)] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    description: str = ""
    inputs: list[Input] = []


class Row(_Strict):
    """One stated result of the paper. ``role``: ``validation`` (a prediction: nothing in its
    runs was chosen using this number) or ``calibration`` (an input of its runs names the row's
    ``id`` in ``calibrated_by``). ``reason``: why a row has no tolerance (reported, not gated);
    ``sensitivity``: the keys of its runs' assumed inputs that ``--sensitivity`` varies."""

    id: str | None = None
    role: Literal["validation", "calibration"] = "validation"
    run: str | None = None  # every row but a ranking or trend, whose metric names its runs
    metric: RowMetric
    paper: float | str | list[str]  # a number; a ranking: run names, smallest first; a trend: rises / falls
    tolerance: Tolerance | None = None  # None: the row is reported beside the paper, not gated
    reason: str | None = None
    source: str
    label: str | None = None  # shown instead of the metric's own label
    sensitivity: list[str] = []

    def runs(self, baseline: str | None) -> list[str]:
        """The runs the row's value reads."""
        m = self.metric
        names = list(m.runs) if isinstance(m, ORDERED) else [self.run]
        if isinstance(m, DifferenceMetric):
            names.append(m.minus)
        inner = m.of if isinstance(m, (DifferenceMetric, *ORDERED)) else m
        if isinstance(inner, ReductionMetric):
            names.append(inner.baseline or baseline)
        return list(dict.fromkeys(names))

    @model_validator(mode="after")
    def _gate(self):
        m = self.metric
        if isinstance(m, ORDERED):
            if self.tolerance is not None or self.reason is not None:
                raise ValueError(f"a {m.kind} row is gated on its {'order' if isinstance(m, RankingMetric) else 'sign'}: "
                                 "no tolerance, no reason")
            if isinstance(m, RankingMetric) and (not isinstance(self.paper, list) or sorted(self.paper) != sorted(m.runs)):
                raise ValueError(f"paper: a ranking's paper value is the order of {m.runs} (smallest first)")
            if isinstance(m, TrendMetric) and self.paper not in TRENDS:
                raise ValueError(f"paper: a trend's paper value is one of {', '.join(TRENDS)}")
            return self
        if self.run is None:
            raise ValueError("run: Field required")
        if not isinstance(self.paper, (int, float)):
            raise ValueError("paper: a number (a list for a ranking, rises / falls for a trend)")
        if self.tolerance is None and not self.reason:
            raise ValueError("reason: a row without tolerance says why the paper's figure cannot gate it")
        if self.tolerance is not None and self.reason is not None:
            raise ValueError("reason: only for a row without tolerance")
        return self


class PaperNote(_Strict):
    """A paper-internal inconsistency: ``where`` in the paper, the ``note``, and what the file
    does about it (``action``)."""

    where: str
    note: str
    action: str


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
    paper_notes: list[PaperNote] = []
    inputs: list[Input] = []  # the inputs every run shares (before each run's own)

    def inputs_of(self, run: str) -> list[Input]:
        """A run's inputs: the file's shared ones, then its own."""
        return self.inputs + self.runs[run].inputs

    @model_validator(mode="after")
    def _names(self):
        def known(run: str, key: str):
            if run not in self.runs:
                raise ValueError(f"{key}: no run {run!r} (runs: {', '.join(self.runs)})")

        if self.baseline is not None:
            known(self.baseline, "baseline")
        for i, row in enumerate(self.rows):
            m = row.metric
            if isinstance(m, ORDERED):
                for j, run in enumerate(m.runs):
                    known(run, f"rows[{i}].metric.runs[{j}]")
                m = m.of
            else:
                known(row.run, f"rows[{i}].run")
            if isinstance(m, DifferenceMetric):
                known(m.minus, f"rows[{i}].metric.minus")
                m = m.of
            if isinstance(m, ReductionMetric):
                if (m.baseline or self.baseline) is None:
                    raise ValueError(f"rows[{i}].metric.baseline: a reduction needs a baseline run (here or in the file)")
                known(m.baseline or self.baseline, f"rows[{i}].metric.baseline")
        for run in (self.plot.runs or []) if self.plot else []:
            known(run, "plot.runs")
        check_provenance(self)
        return self

    def label(self, row: Row) -> str:
        if row.label:
            return row.label
        m = row.metric
        return m.label(self.baseline) if isinstance(m, (ReductionMetric, DifferenceMetric, *ORDERED)) else _label(m)


def check_provenance(rep: Reproduction) -> None:
    """Calibration kept apart from validation: row ids are unique; an input's ``calibrated_by``
    names rows of the file, each of role calibration (a validation row an input was chosen on
    is an error); a calibration row is named by an input of a run it reads; a row's
    ``sensitivity`` names assumed numeric inputs of its runs."""
    ids = {}
    for i, row in enumerate(rep.rows):
        if row.id is not None:
            if row.id in ids:
                raise ValueError(f"rows[{i}].id: {row.id!r} is also rows[{ids[row.id]}]'s")
            ids[row.id] = i
    chosen_on: dict[str, set[str]] = {}  # row id -> the runs with an input calibrated on it
    for name, run in rep.runs.items():
        for j, put in enumerate(rep.inputs_of(name)):
            for rid in put.calibrated_by:
                shared = j < len(rep.inputs)
                key = f"{'' if shared else f'runs.{name}.'}inputs[{j if shared else j - len(rep.inputs)}].calibrated_by"
                if rid not in ids:
                    raise ValueError(f"{key}: no row with id {rid!r}")
                if rep.rows[ids[rid]].role != "calibration":
                    raise ValueError(f"{key}: row {rid!r} (rows[{ids[rid]}]) is role = \"validation\", but "
                                     f"{put.key} was chosen on it: it is a calibration row")
                chosen_on.setdefault(rid, set()).add(name)
    for i, row in enumerate(rep.rows):
        reads = row.runs(rep.baseline)
        if row.role == "calibration" and not chosen_on.get(row.id or "", set()) & set(reads):
            raise ValueError(f"rows[{i}].role: calibration, but no input of its runs ({', '.join(reads)}) "
                             f"names it{'' if row.id else ' (give the row an id)'} in calibrated_by")
        for j, key in enumerate(row.sensitivity):
            found = [p for r in reads for p in rep.inputs_of(r) if p.key == key]
            if not found or any(p.provenance != "assumed" or not isinstance(p.value, (int, float)) for p in found):
                raise ValueError(f"rows[{i}].sensitivity[{j}]: {key!r} is not an assumed numeric input of "
                                 f"its runs ({', '.join(reads)})")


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
    inputs: list[tuple[str, object]] = field(default_factory=list)  # (key, value) the scenario must hold


def scenario_value(scenario, key: str):
    """The value at a dotted scenario key (``controllers.hub_pd.kp``), as a ``--set`` path names it."""
    value = scenario
    for part in key.split("."):
        value = value[part] if isinstance(value, dict) else getattr(value, part)
    return value


def _same(actual, stated) -> bool:
    if isinstance(stated, str):
        return str(actual) == stated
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
    if isinstance(m, ReductionMetric):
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
    if isinstance(m, DifferenceMetric):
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
    return max([leaf.mode for r in rep.rows for leaf in _leaves(r.metric)
                if isinstance(leaf, SpectralMetric) and leaf.frequencies_hz is None] + [0])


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
    if isinstance(m, (WindowMetric, SpectralMetric, DominantPeakMetric, AmplitudeErrorMetric)):
        yield m
    elif isinstance(m, (AttenuationMetric, ReductionMetric, DifferenceMetric, *ORDERED)):
        yield from _leaves(m.of)


def _keys(leaf) -> list[str]:
    """The series a leaf metric reads."""
    return [leaf.series, leaf.reference] if isinstance(leaf, AmplitudeErrorMetric) else [leaf.series]
