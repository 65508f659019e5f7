"""Layer 8: reproduction files, the runs of a paper's experiments and the figures it reports.

A reproduction file (``reproductions/<name>.toml``) names its **runs** (a scenario, relative to
the file, with ``set`` overrides; one may be the ``baseline``) and its **rows**: for one run, a
metric, the paper's value, a tolerance and the source in the paper. ``flexlink.compare`` runs
the runs and evaluates every row; ``flexlink.sweep`` can take a run as its scenario. Example::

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

Metrics of a row (``metric``): the metric language of ``flexlink.evaluation`` (a name of
``flexlink.metrics.evaluate``, or a ``window``, ``spectral_peak``, ``mode_amplitude``,
``dominant_peak``, ``frf_gain``, ``ratio``, ``attenuation``, ``amplitude_error``, ``reduction``,
``difference``, ``ranking`` or ``trend`` table).

Tolerances (``tolerance``, every bound given must hold): ``rel`` (|sim - paper| <= rel |paper|),
``abs`` (|sim - paper| <= abs), ``min`` (sim >= min), ``max`` (sim <= max). A ``ranking`` row
(``paper``: run names, smallest first) or a ``trend`` row (``paper``: rises / falls) is gated on
the order or the sign and names its runs in the metric, not in ``run``. A row without a
tolerance is reported beside the paper and not gated (``"pass": null``, counted in neither
``passed`` nor ``failed``), only with the ``reason`` the paper's figure cannot gate it. A row
whose metric is undefined for the run fails, with the reason in the notes.

Provenance (issue 17): each row has a ``role``, ``validation`` (default: a prediction) or
``calibration``; each run lists its ``inputs`` (``[[runs.<name>.inputs]]``, and ``[[inputs]]``
shared by every run): a scenario ``key``, its ``value`` (checked against the scenario as run),
``provenance`` = printed / calibrated / assumed, the ``source`` (where and the unit read; the
measured figure and the command; the rule) and, for a calibrated input, ``calibrated_by``: the
``id`` of each row it was chosen on. A validation row named there is an error, as is a
calibration row no input of its runs names. ``sensitivity`` on a row names assumed numeric
inputs of its runs for ``compare --sensitivity`` (at ``low`` x and ``high`` x, default 0.5, 2).
``[[paper_notes]]`` (``where``, ``note``, ``action``): the paper's own inconsistencies.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, ValidationError, model_validator

from flexlink import evaluation
from flexlink.errors import ScenarioError, keyed
from flexlink.scenario import Strict, read_toml
from flexlink.validation import number_problems, validation_problems


class Tolerance(Strict):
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


class Input(Strict):
    """One input of a run and where it comes from (``provenance``): ``printed``, the paper's value
    as printed (``source``: where, and the unit read); ``calibrated``, fitted to measured data
    (``source``: which figure, by which command; ``calibrated_by``: the ids of this file's rows it
    was chosen on, which are then calibration rows); ``assumed``, by a stated rule (``source``:
    the rule, a design method, a datasheet). With a ``value``, ``key`` is a scenario key (a
    ``--set`` path) and the run checks that the scenario holds that value; ``low`` and ``high``
    are the factors ``compare --sensitivity`` reruns an assumed number at."""

    key: str
    value: bool | float | str | list[float] | None = None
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


class RunSpec(Strict):
    scenario: str
    set: list[str] = []
    duration: Annotated[float, Field(gt=0)] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    description: str = ""
    inputs: list[Input] = []


class Row(Strict):
    """One stated result of the paper. ``role``: ``validation`` (a prediction: nothing in its
    runs was chosen using this number) or ``calibration`` (an input of its runs names the row's
    ``id`` in ``calibrated_by``). ``reason``: why a row has no tolerance (reported, not gated);
    ``sensitivity``: the keys of its runs' assumed inputs that ``--sensitivity`` varies."""

    id: str | None = None
    role: Literal["validation", "calibration"] = "validation"
    run: str | None = None  # every row but a ranking or trend, whose metric names its runs
    metric: evaluation.RowMetric
    paper: float | str | list[str]  # a number; a ranking: run names, smallest first; a trend: rises / falls
    tolerance: Tolerance | None = None  # None: the row is reported beside the paper, not gated
    reason: str | None = None
    source: str
    label: str | None = None  # shown instead of the metric's own label
    sensitivity: list[str] = []

    def runs(self, baseline: str | None) -> list[str]:
        """The runs the row's value reads."""
        m = self.metric
        names = list(m.runs) if isinstance(m, evaluation.ORDERED) else [self.run]
        if isinstance(m, evaluation.DifferenceMetric):
            names.append(m.minus)
        inner = m.of if isinstance(m, (evaluation.DifferenceMetric, *evaluation.ORDERED)) else m
        if isinstance(inner, evaluation.ReductionMetric):
            names.append(inner.baseline or baseline)
        return list(dict.fromkeys(names))

    @model_validator(mode="after")
    def _gate(self):
        m = self.metric
        if isinstance(m, evaluation.ORDERED):
            if self.tolerance is not None or self.reason is not None:
                raise ValueError(f"a {m.kind} row is gated on its {'order' if isinstance(m, evaluation.RankingMetric) else 'sign'}: "
                                 "no tolerance, no reason")
            if isinstance(m, evaluation.RankingMetric) and (not isinstance(self.paper, list) or sorted(self.paper) != sorted(m.runs)):
                raise ValueError(f"paper: a ranking's paper value is the order of {m.runs} (smallest first)")
            if isinstance(m, evaluation.TrendMetric) and self.paper not in evaluation.TRENDS:
                raise ValueError(f"paper: a trend's paper value is one of {', '.join(evaluation.TRENDS)}")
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


class PaperNote(Strict):
    """A paper-internal inconsistency: ``where`` in the paper, the ``note``, and what the file
    does about it (``action``)."""

    where: str
    note: str
    action: str


class PlotSpec(Strict):
    series: Annotated[list[str], Field(min_length=1)]
    runs: list[str] | None = None  # default: every run, in file order
    title: str | None = None


class Reproduction(Strict):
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
            if isinstance(m, evaluation.ORDERED):
                for j, run in enumerate(m.runs):
                    known(run, f"rows[{i}].metric.runs[{j}]")
                m = m.of
            else:
                known(row.run, f"rows[{i}].run")
            if isinstance(m, evaluation.DifferenceMetric):
                known(m.minus, f"rows[{i}].metric.minus")
                m = m.of
            if isinstance(m, evaluation.ReductionMetric):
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
        return m.label(self.baseline) if isinstance(m, (evaluation.ReductionMetric, evaluation.DifferenceMetric, *evaluation.ORDERED)) else evaluation.label(m)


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
            if not found or any(p.provenance != "assumed" or isinstance(p.value, bool) or not isinstance(p.value, (int, float))
                             for p in found):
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
    problems = number_problems(source, data)
    try:
        rep = Reproduction.model_validate(data)
    except ValidationError as exc:
        # a cross-reference error names its key itself: "file: (top level): rows[2].run: ..."
        problems += [line.replace(": (top level): ", ": ", 1) for line in validation_problems(source, data, exc)]
    if problems:
        raise ScenarioError("\n".join(problems))
    loaded = Loaded(rep, source, path.parent)
    for name in rep.runs:
        if not loaded.scenario_path(name).is_file():
            raise keyed(source, f"runs.{name}.scenario", f"no such file {str(loaded.scenario_path(name))!r}")
    return loaded
