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
``attenuation``, ``amplitude_error``, ``reduction`` or ``difference`` table).

Tolerances (``tolerance``, every bound given must hold): ``rel`` (|sim - paper| <= rel |paper|),
``abs`` (|sim - paper| <= abs), ``min`` (sim >= min), ``max`` (sim <= max). A row without a
tolerance is reported beside the paper and not gated (``"pass": null``, counted in neither
``passed`` nor ``failed``), for figures that follow from values the paper does not give. A row
whose metric is undefined for the run fails, with the reason in the notes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from flexlink import evaluation
from flexlink.errors import ScenarioError, keyed
from flexlink.scenario import read_toml
from flexlink.validation import validation_problems


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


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


class RunSpec(_Strict):
    scenario: str
    set: list[str] = []
    duration: Annotated[float, Field(gt=0)] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    description: str = ""


class Row(_Strict):
    run: str
    metric: evaluation.RowMetric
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
            if isinstance(m, evaluation.DifferenceMetric):
                known(m.minus, f"rows[{i}].metric.minus")
                m = m.of
            if isinstance(m, evaluation.ReductionMetric):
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
        return m.label(self.baseline) if isinstance(m, (evaluation.ReductionMetric, evaluation.DifferenceMetric)) else evaluation.label(m)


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
