"""Front end: parameter sweeps of a scenario, one Parquet row per run.

A sweep file (TOML, paths relative to it)::

    description = "..."
    scenario = "../scenarios/seed004_single_link_pd_chain.toml"
    duration = 1.0                 # optional: the scenario's
    seed = 0                       # optional: the scenario's simulation.seed
    set = ["controllers.hub_pd.kd=0.06"]          # fixed overrides of every run
    metrics = ["step.hub_pd.settling_time", "vibration.tip_accel.y.residual_rms"]

    [[variants]]                   # optional: named cases, each its own scenario (or run) and overrides
    name = "zvdd"
    set = ["controllers.hub_pd.reference.shaper=\\"zvdd\\""]

    [parameters]                   # the Cartesian product of these
    "controllers.hub_pd.kp" = [1.0, 2.0, 4.0]                  # a list
    "links.beam.tip.mass" = { start = 0.1, stop = 0.4, num = 4 }   # a grid, both ends included
    "simulation.seed" = { start = 0, stop = 9, step = 1 }        # a range, both ends included

    [random]                       # seeded random samples, crossed with the grid
    samples = 20
    seed = 1
    parameters = { "controllers.hub_pd.kd" = { uniform = [0.02, 0.1] } }   # or normal = [mean, std], loguniform

Instead of a scenario, ``reproduction = "../reproductions/seed004.toml"`` with ``run = "zvdd"``
(or a ``run`` per variant) takes a run of a reproduction: its scenario, overrides, duration and
seed. A kept metric is a name of ``flexlink.metrics`` or a single-run metric table of
``flexlink.evaluation`` (``{ kind = "window", series = "sensors/tip_accel.y", stat = "peak", t0 = 3,
t1 = 4 }``), its column named by its label.

Each run is ``flexlink.evaluation.run`` (``runner.run_one(scenario, overrides, duration, seed)``)
on a worker (``evaluation.in_processes``, or Dask; a worker's point that changes only controllers
or the seed from its previous one runs on the rig already built, ``execute``); its row holds the run's index, a ``run_id``,
the variant, the parameters, the kept metrics, status, error text, wall time, git commit and code version. The ``run_id`` is a SHA-256 of the scenario
file's text, the overrides, duration, seed, the kept metrics and the code version (a hash of the
package's sources and the arms' models), so rerunning a sweep into the same table runs only the
rows it lacks. A failed run is a row (status "error" or "invalid", the message in ``error``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import os
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import closing
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Annotated, Any, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError, model_validator

from flexlink import evaluation, files
from flexlink.provenance import code_version, git_commit
from flexlink import scenario as scenario_mod
from flexlink.errors import ScenarioError
from flexlink.reproduction import load as load_reproduction
from flexlink.validation import number_problems, validation_problems

Scalar = Union[bool, int, float, str]
FIXED_COLUMNS = ("index", "run_id", "variant", "scenario")
MAX_POINTS = 1_000_000  # points a sweep file may expand to (each a row held in memory)
TRAILING_COLUMNS = ("status", "error", "wall_s", "git_commit", "code_version", "duration", "seed")


class SweepError(ScenarioError):
    """A sweep file that cannot be used; one line naming file and key."""


# ---- the sweep file ---------------------------------------------------------------------------
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _decimal(value: float) -> float:
    """A grid value without the rounding noise of its arithmetic."""
    return float(f"{value:.12g}")


class Grid(_Strict):
    """``num`` evenly spaced values from ``start`` to ``stop`` (numpy.linspace), to 12
    significant digits (0.1, not 0.09999999999999998)."""

    start: float
    stop: float
    num: Annotated[int, Field(ge=1, le=MAX_POINTS)]

    def values(self) -> list:
        return [_decimal(v) for v in np.linspace(self.start, self.stop, self.num)]


class Range(_Strict):
    """``start``, ``start + step``, ... up to ``stop`` included (within 1e-9 step); integers if
    all three are, else floats to 12 significant digits."""

    start: int | float
    stop: int | float
    step: Annotated[int | float, Field(gt=0)]

    def values(self) -> list:
        n = math.floor((self.stop - self.start) / self.step + 1e-9) + 1
        if n < 1:
            raise ValueError("stop must be >= start")
        if n > MAX_POINTS:
            raise ValueError(f"{n:.3g} values, beyond the {MAX_POINTS:.0e} points a sweep may have")
        if all(isinstance(v, int) for v in (self.start, self.stop, self.step)):
            return [self.start + k * self.step for k in range(n)]
        return [_decimal(self.start + k * self.step) for k in range(n)]


class Distribution(_Strict):
    """One random parameter: exactly one of ``uniform = [low, high]``, ``normal = [mean, std]``,
    ``loguniform = [low, high]`` (low > 0)."""

    uniform: tuple[float, float] | None = None
    normal: tuple[float, float] | None = None
    loguniform: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]] | None = None

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("uniform", "normal", "loguniform") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, normal, loguniform")
        return self

    @model_validator(mode="after")
    def _ordered(self):
        if self.normal is not None and self.normal[1] < 0:
            raise ValueError(f"normal: [mean, std]: the standard deviation must be >= 0, got {self.normal[1]:g}")
        for name in ("uniform", "loguniform"):
            bounds = getattr(self, name)
            if bounds is not None and bounds[0] > bounds[1]:
                raise ValueError(f"{name}: [low, high]: low must be <= high, got {bounds[0]:g} > {bounds[1]:g}")
        return self

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.uniform is not None:
            return rng.uniform(*self.uniform, n)
        if self.normal is not None:
            return rng.normal(*self.normal, n)
        return np.exp(rng.uniform(*np.log(self.loguniform), n))


class RandomSpec(_Strict):
    samples: Annotated[int, Field(ge=1, le=MAX_POINTS)]
    seed: Annotated[int, Field(ge=0)] = 0
    parameters: Annotated[dict[str, Distribution], Field(min_length=1)]


class Variant(_Strict):
    """A named case: its own scenario, or a run of the sweep's reproduction, and overrides."""

    name: Annotated[str, Field(min_length=1)]
    scenario: str | None = None
    run: str | None = None
    set: list[str] = []

    @model_validator(mode="after")
    def _one_source(self):
        if self.scenario is not None and self.run is not None:
            raise ValueError("give a scenario or a run, not both")
        return self


def _parameter_tag(value) -> str | None:
    """Which form a parameter takes: a list, a grid (``num``) or a range (anything else)."""
    if isinstance(value, list | Grid | Range):
        return type(value).__name__.lower()
    return ("grid" if "num" in value else "range") if isinstance(value, dict) else None


ParameterSpec = Annotated[Union[Annotated[Annotated[list[Any], Field(min_length=1)], Tag("list")],
                                Annotated[Grid, Tag("grid")], Annotated[Range, Tag("range")]],
                          Discriminator(_parameter_tag, custom_error_type="parameter",
                                        custom_error_message="a list of values, { start, stop, num } or { start, stop, step }")]


class SweepSpec(_Strict):
    description: str = ""
    scenario: str | None = None
    reproduction: str | None = None  # a reproductions/*.toml whose runs ``run`` and variants name
    run: str | None = None
    duration: Annotated[float, Field(gt=0)] | None = None
    seed: Annotated[int, Field(ge=0)] | None = None
    set: list[str] = []
    metrics: Annotated[list[evaluation.SingleRun], Field(min_length=1)]
    variants: list[Variant] = []
    parameters: dict[str, ParameterSpec] = {}
    random: RandomSpec | None = None

    @model_validator(mode="after")
    def _scenarios(self):
        if self.scenario is not None and self.run is not None:
            raise ValueError("give a scenario or a run (of the reproduction), not both")
        if (self.run is not None or any(v.run for v in self.variants)) and self.reproduction is None:
            raise ValueError("a run names a run of the reproduction: give reproduction = ...")
        default = self.scenario or self.run
        if default is None and (not self.variants or any(v.scenario is None and v.run is None for v in self.variants)):
            raise ValueError("give a scenario or a run (top level, or one in every variant)")
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise ValueError("variant names must differ")
        return self

    @property
    def metric_names(self) -> list[str]:
        """The column of each kept metric: its name, or a table's label."""
        return [m if isinstance(m, str) else m.label() for m in self.metrics]


@dataclass(frozen=True)
class Run:
    """One point of a sweep: what a worker needs to run it and what its row records."""

    index: int
    run_id: str
    variant: str
    scenario: str          # as written in the sweep file (resolved against it)
    path: str              # absolute, for the worker
    overrides: tuple[str, ...]
    params: dict
    duration: float | None
    seed: int | None
    metrics: tuple  # names and metric tables (``flexlink.evaluation``)
    metric_names: tuple[str, ...]


@dataclass(frozen=True)
class Case:
    """One variant's scenario: as written, its absolute path, the overrides of all its points
    (the run's, the sweep's, the variant's), duration, seed and the SHA-256 of its text (part of
    each ``run_id``)."""

    variant: str
    written: str
    path: Path
    overrides: tuple[str, ...]
    duration: float | None
    seed: int | None
    digest: str


@dataclass
class Sweep:
    """A loaded sweep: its cases (variants), the grid's axes and the random samples; the points
    are made one at a time (``points``), so a large grid costs no memory before it runs."""

    source: Path
    spec: SweepSpec
    cases: list[Case]
    axes: list[tuple[str, list]]
    samples: list[dict]

    @property
    def parameter_names(self) -> list[str]:
        names = list(self.spec.parameters)
        return names + (list(self.spec.random.parameters) if self.spec.random else [])

    @property
    def size(self) -> int:
        """How many points: variants x the grid's axes x random samples."""
        return len(self.cases) * math.prod(len(values) for _, values in self.axes) * len(self.samples)

    def shape(self) -> str:
        """The size as its factors, e.g. "2 variants x 7 x 20 samples"."""
        parts = [f"{len(self.cases)} variants"] if len(self.cases) > 1 else []
        parts += [str(len(values)) for _, values in self.axes]
        parts += [f"{len(self.samples)} samples"] if self.spec.random else []
        return " x ".join(parts) or "1"

    def points(self) -> Iterator[Run]:
        """Every point, in index order: each case across the grid and the samples."""
        for k in range(len(self.cases)):
            yield from self._points(k)

    def _points(self, k: int) -> Iterator[Run]:
        spec, case = self.spec, self.cases[k]
        metrics, names = tuple(spec.metrics), tuple(spec.metric_names)
        tables = json.dumps([m if isinstance(m, str) else m.model_dump(mode="json") for m in metrics], sort_keys=True)
        index = k * (self.size // len(self.cases))
        for grid in itertools.product(*(values for _, values in self.axes)):
            for sample in self.samples:
                params = dict(zip((k for k, _ in self.axes), grid)) | sample
                overrides = (*case.overrides, *(f"{k}={toml_value(v)}" for k, v in params.items()))
                identity = {"scenario": case.digest, "overrides": overrides, "duration": case.duration,
                            "seed": case.seed, "metrics": tables, "code": code_version()}
                run_id = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:20]
                yield Run(index, run_id, case.variant, case.written, str(case.path), overrides,
                          {k: _column_value(v) for k, v in params.items()}, case.duration, case.seed, metrics, names)
                index += 1

    def estimate_s(self, workers: int) -> float:
        """The sweep's estimated wall time [s] on ``workers`` processes: per case, building its
        first point's rig and timing its loop (``budget.estimate``), times the case's points,
        shared among the workers (metrics and process start not counted)."""
        from flexlink import budget
        from flexlink.loop import Experiment

        total = 0.0
        for k in range(len(self.cases)):
            first = next(self._points(k))
            start = time.perf_counter()
            try:
                exp = Experiment.from_file(first.path, list(first.overrides))
            except (ScenarioError, ValueError):  # an invalid point is a row of its own, quickly
                continue
            built = time.perf_counter() - start
            duration = exp.scenario.simulation.duration if first.duration is None else first.duration
            total += (built + budget.estimate(exp, duration).wall_s) * (self.size // len(self.cases))
        return total / workers

    @property
    def runs(self) -> list[Run]:
        """Every point as a list (``points``): for a sweep small enough to hold."""
        return list(self.points())


def toml_value(value: Any) -> str:
    """``value`` as TOML value text (what ``--set key=...`` parses back to the same value)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"{value!r} has no TOML form")


def _column_value(value: Any) -> Scalar:
    """A parameter value as it appears in the table: scalars as they are, others as TOML text."""
    return value if isinstance(value, bool | int | float | str) else toml_value(value)


def load(path: str | Path) -> Sweep:
    """Read and expand a sweep file; errors name the file and the key."""
    source = Path(path)
    try:
        data = scenario_mod.read_toml(source, "sweep")
    except ScenarioError as exc:
        raise SweepError(str(exc)) from None
    problems = number_problems(str(source), data)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        problems += validation_problems(str(source), data, exc)
    if problems:
        raise SweepError("\n".join(problems))
    sweep = Sweep(source, spec, _cases(source, spec), _axes(source, spec), _random_points(spec))
    if sweep.size > MAX_POINTS:
        raise SweepError(f"{source}: parameters: {sweep.size:.3g} points, beyond the {MAX_POINTS:.0e} a sweep may have")
    return sweep


def _axes(source: Path, spec: SweepSpec) -> list[tuple[str, list]]:
    axes = []
    for key, p in spec.parameters.items():
        try:
            values = p if isinstance(p, list) else p.values()
        except ValueError as exc:
            raise SweepError(f"{source}: parameters.{key}: {exc}") from None
        kinds = {"boolean" if isinstance(v, bool) else "number" if isinstance(v, int | float) else "string"
                 for v in map(_column_value, values)}
        if len(kinds) > 1:
            raise SweepError(f"{source}: parameters.{key}: values must all be numbers, all booleans or all strings/tables")
        axes.append((key, values))
    return axes


def _random_points(spec: SweepSpec) -> list[dict]:
    if spec.random is None:
        return [{}]
    rng = np.random.default_rng(spec.random.seed)
    columns = {k: d.sample(rng, spec.random.samples) for k, d in spec.random.parameters.items()}
    return [{k: float(v[i]) for k, v in columns.items()} for i in range(spec.random.samples)]


def check(sweep: Sweep) -> None:
    """Before any run: the points as scenarios (none valid: an error of the sweep file; an
    invalid point becomes a row) and, on the first valid point of each variant, built (no
    run), the kept metrics and the scenario's ``[paper]`` keys: every problem at once."""
    from flexlink import metrics
    from flexlink.loop import Experiment

    first, built = None, {}
    for run in sweep.points():
        if len(built) == len(sweep.cases):
            break
        if run.variant in built:
            continue
        try:
            built[run.variant] = Experiment(scenario_mod.load(run.path, list(run.overrides)), design=False)
        except ScenarioError as exc:
            first = first or exc
        except (ValueError, ArithmeticError):  # a model MuJoCo cannot compile: its row says
            pass
    if not built and first is not None:
        raise SweepError(f"{sweep.source}: no point is a valid scenario; the first: {first}") from None
    problems = []
    for variant, exp in built.items():
        where = f"variant {variant}" if sweep.spec.variants else "the run"
        problems += [f"{sweep.source}: metrics[{j}]: {message}"
                     for j, m in enumerate(sweep.spec.metrics) for message in evaluation.problems(m, exp, where)]
        problems += [line for line in metrics.paper_problems(exp) if line not in problems]
    if problems:
        raise SweepError("\n".join(problems))


def _cases(source: Path, spec: SweepSpec) -> list[Case]:
    """The sweep's cases, checked: columns that clash, scenario files that are missing."""
    clash = set(spec.parameters) & set(spec.random.parameters if spec.random else ())
    if clash:
        raise SweepError(f"{source}: random.parameters.{sorted(clash)[0]}: already a grid parameter")
    columns = set(spec.metric_names) | set(spec.parameters) | set(spec.random.parameters if spec.random else ())
    reserved = columns & set(FIXED_COLUMNS + TRAILING_COLUMNS)
    if reserved:
        raise SweepError(f"{source}: {sorted(reserved)[0]}: the name of one of the table's own columns")
    reproduction = _reproduction(source, spec)
    cases = []
    digests: dict[Path, str] = {}
    for k, variant in enumerate(spec.variants or [Variant(name="default")]):
        key = f"variants[{k}]" if spec.variants else ""
        written, path, base, duration, seed = _case(source, spec, reproduction, variant, key)
        if path not in digests:
            if not path.is_file():
                where = f"{key}.scenario" if variant.scenario else "scenario" if spec.scenario else f"{key}.run" if variant.run else "run"
                raise SweepError(f"{source}: {where.lstrip('.')}: no such scenario file {written!r}")
            digests[path] = hashlib.sha256(path.read_text().encode()).hexdigest()
        cases.append(Case(variant.name, written, path, (*base, *spec.set, *variant.set), duration, seed, digests[path]))
    return cases


def _reproduction(source: Path, spec: SweepSpec):
    if spec.reproduction is None:
        return None
    path = source.parent / spec.reproduction
    try:
        return load_reproduction(path)
    except ScenarioError as exc:
        raise SweepError(f"{source}: reproduction: {exc}") from None


def _case(source: Path, spec: SweepSpec, reproduction, variant: Variant, key: str):
    """(scenario as written, its absolute path, the run's own overrides, duration, seed) of a
    variant: its scenario, its run of the reproduction, or the sweep's."""
    run = variant.run or (spec.run if variant.scenario is None else None)
    if run is None:
        written = variant.scenario or spec.scenario
        return written, (source.parent / written).resolve(), (), spec.duration, spec.seed
    runs = reproduction.reproduction.runs
    if run not in runs:
        raise SweepError(f"{source}: {key + '.' if key and variant.run else ''}run: no run {run!r} in "
                         f"{spec.reproduction} (runs: {', '.join(runs)})")
    r = runs[run]
    written = os.path.normpath(Path(spec.reproduction).parent / r.scenario)
    return (written, reproduction.scenario_path(run).resolve(), tuple(r.set),
            spec.duration if spec.duration is not None else r.duration, spec.seed if spec.seed is not None else r.seed)


# ---- running one point (on a worker) -----------------------------------------------------------
_RIGS: dict = {}  # a worker's last built experiment by scenario file (``runner.run_one``'s rigs)


def execute(run: Run, reuse: bool = True) -> dict:
    """Run one point (``evaluation.run``) and return its row; never raises (a failure is a row).
    With ``reuse``, a point that differs from the worker's previous one of its scenario file
    only in controllers and seed runs on the rig already built (bit for bit a fresh build's row)."""
    metrics: dict[str, Any] = dict.fromkeys(run.metric_names)
    try:
        data = evaluation.run(evaluation.Task(run.variant, run.path, run.overrides, run.duration, run.seed,
                                              evaluation.modes_needed(run.metrics)), _RIGS if reuse else None)
        record = data.record
        status, error, wall = record.status, record.error, record.wall_s
        if status == "ok":  # a metric the run has no value for (or does not compute) is null
            metrics = {name: _metric_value(record.metrics.get(m) if isinstance(m, str) else m.evaluate(data))
                       for m, name in zip(run.metrics, run.metric_names)}
    except Exception as exc:  # noqa: BLE001  (the worker must hand back a row)
        status, error, wall = "error", f"{type(exc).__name__}: {exc}", float("nan")
    return row(run, metrics, status, error, wall)


def _metric_value(value: Any) -> Any:
    """Numbers as floats, lists as lists of floats, a metric without a value as null."""
    if isinstance(value, list | tuple):
        return [float(v) for v in value]
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def row(run: Run, metrics: dict, status: str, error: str | None, wall_s: float) -> dict:
    return {"index": run.index, "run_id": run.run_id, "variant": run.variant, "scenario": run.scenario,
            **run.params, **metrics, "status": status, "error": error, "wall_s": wall_s,
            "git_commit": git_commit() or "", "code_version": code_version(), "duration": run.duration, "seed": run.seed}


# ---- backends: run points, yield rows as they finish ----------------------------------------------
def local_pool(workers: int, reuse: bool = True) -> Callable[[Iterable[Run]], Iterator[dict]]:
    """A process pool of ``workers`` processes (``evaluation.in_processes``); a point whose
    worker died is an error row. ``reuse``: rigs reused across a worker's points (``execute``)."""

    def backend(runs: Iterable[Run]) -> Iterator[dict]:
        with closing(evaluation.in_processes(partial(execute, reuse=reuse), runs, workers)) as finished:
            for run, done in finished:
                if isinstance(done, evaluation.WorkerDied):
                    done = row(run, dict.fromkeys(run.metric_names), "error", done.reason, float("nan"))
                yield done
    return backend


def dask_cluster(address: str, workers: int, reuse: bool = True) -> Callable[[Iterable[Run]], Iterator[dict]]:
    """dask.distributed: a ``LocalCluster`` of ``workers`` single-threaded processes for
    ``address == "local"``, else the scheduler at ``address`` (its workers need flexlink
    installed and the scenario files at the same absolute paths); ``reuse`` as ``local_pool``'s."""

    def backend(runs: Iterable[Run]) -> Iterator[dict]:
        from dask.distributed import Client, LocalCluster, as_completed

        if address == "local":
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
        else:
            cluster = address
        try:
            with Client(cluster) as client:
                client.run(evaluation.warm)  # a LocalCluster's workers end with this process (distributed's own watch)
                pending = iter(runs)  # a few runs ahead of the workers, never all at once
                futures = as_completed(client.map(execute, list(itertools.islice(pending, 2 * workers)), pure=False,
                                                  reuse=reuse))
                for future in futures:
                    for run in itertools.islice(pending, 1):
                        futures.add(client.submit(execute, run, pure=False, reuse=reuse))
                    yield future.result()
        finally:
            if address == "local":
                cluster.close()
    return backend


# ---- the results table ------------------------------------------------------------------------
def read_table(path: Path) -> list[dict]:
    """The rows of a results table, [] if there is none yet."""
    import pyarrow.parquet as pq

    if not path.exists():
        return []
    try:
        return pq.read_table(path).to_pylist()
    except Exception as exc:  # noqa: BLE001  (pyarrow raises several kinds for a bad file)
        raise SweepError(f"{path}: not a results table: {exc}") from None


UNITS_KEY = b"flexlink.units"  # the table's metadata: {metric column: unit} (``column_units``)


def column_units(sweep: Sweep) -> dict[str, str]:
    """The unit of each kept metric (``metrics.metric_unit``) on the sweep's first point's rig;
    none where that scenario does not build (its rows say why)."""
    from flexlink.loop import Experiment
    from flexlink.metrics import metric_unit, units

    first = next(sweep.points())
    try:
        series = units(Experiment.from_file(first.path, list(first.overrides)))
    except (ScenarioError, ValueError):
        return {}
    found = {m: metric_unit(m, series) for m in sweep.spec.metric_names}
    return {m: u for m, u in found.items() if u}


def table_units(path: Path) -> dict[str, str]:
    """The metric columns' units a results table carries ({} for one written without them)."""
    import pyarrow.parquet as pq

    metadata = pq.read_schema(path).metadata or {}
    return json.loads(metadata[UNITS_KEY]) if UNITS_KEY in metadata else {}


TYPES = {"index": "int64", "run_id": "string", "variant": "string", "scenario": "string", "status": "string",
         "error": "string", "wall_s": "float64", "git_commit": "string", "code_version": "string",
         "duration": "float64", "seed": "int64"}
WRITE_SPACING = 10.0  # the table is rewritten at most once per this many times its last write's duration


def rows_table(rows: list[dict], columns: list[str]):
    import pyarrow as pa

    return pa.table({c: pa.array([r.get(c) for r in rows], type=TYPES.get(c)) for c in columns})


def _write_arrow(path: Path, table, units: dict[str, str]) -> None:
    import pyarrow.parquet as pq

    if units:
        table = table.replace_schema_metadata({UNITS_KEY: json.dumps(units, sort_keys=True)})
    with files.atomic_output(path) as tmp:  # OSError naming the path on failure
        pq.write_table(table, tmp)


class Table:
    """The results table at ``path`` as a sweep fills it: the rows so far, columnar (pyarrow,
    sorted by ``index``), and the finished rows not yet written. ``add`` writes the table (a
    temporary renamed over ``path``, so a sweep stopped in any way keeps what was written) when
    WRITE_SPACING times the last write's duration has passed: every row while runs are slow, at
    most a tenth of the time on writing when the table is large; ``close`` writes the rest. The
    metric columns' ``units`` go in its metadata."""

    def __init__(self, path: Path, table, units: dict[str, str]):
        self.path, self.table, self.units, self.pending, self.next_write = path, table, units, [], 0.0

    def add(self, row: dict) -> None:
        self.pending.append(row)
        if time.monotonic() >= self.next_write:
            self.write()

    def write(self) -> None:
        import pyarrow as pa

        start = time.monotonic()
        if self.pending:
            new = rows_table(self.pending, self.table.column_names)
            self.table = pa.concat_tables([self.table, new], promote_options="permissive").sort_by("index")
            self.pending = []
        _write_arrow(self.path, self.table, self.units)
        self.next_write = time.monotonic() + WRITE_SPACING * (time.monotonic() - start)


@dataclass
class Outcome:
    done: int        # rows run now
    reused: int      # rows found in the table
    failed: int      # rows (of either) with a status other than "ok"
    dropped: int     # rows of the table that are not this sweep's (another code version, other points)
    empty: list[str]  # kept metrics that no successful row has a value for (misspelt?)


def _kept(sweep: Sweep, out: Path, retry_failed: bool, columns: list[str]):
    """The rows of ``out`` this sweep keeps (its points', re-indexed; failed ones unless
    ``retry_failed``) as a pyarrow table, and how many rows ``out`` had."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    empty = rows_table([], columns)
    if not out.exists():
        return empty, 0
    try:
        old = pq.read_table(out)
        ids, status = old.column("run_id").to_pylist(), old.column("status").to_pylist()
    except Exception as exc:  # noqa: BLE001  (pyarrow raises several kinds for a bad file)
        raise SweepError(f"{out}: not a results table: {exc}") from None
    usable = {i for i, st in zip(ids, status) if st == "ok" or not retry_failed}
    index = {r.run_id: r.index for r in sweep.points() if r.run_id in usable}  # one pass, no list of points
    rows = [k for k, i in enumerate(ids) if i in index]
    kept = old.take(rows).select([c for c in columns if c in old.column_names])
    kept = kept.set_column(kept.column_names.index("index"), "index", pa.array([index[ids[k]] for k in rows], pa.int64()))
    missing = [c for c in columns if c not in kept.column_names]
    for c in missing:
        kept = kept.append_column(c, pa.nulls(len(kept), TYPES.get(c)))
    table = pa.concat_tables([empty, kept.select(columns)], promote_options="permissive").sort_by("index")
    return table, len(old)


def run_sweep(sweep: Sweep, out: Path, backend: Callable[[Iterable[Run]], Iterator[dict]],
              retry_failed: bool = False, on_start: Callable[[int], None] | None = None,
              on_row: Callable[[dict], None] | None = None) -> Outcome:
    """Run the sweep's points that ``out`` lacks on ``backend``, the points made as the backend
    takes them and each finished row written to ``out`` (``Table``; so an interrupted sweep
    keeps what it finished). ``on_start(n)`` is told how many runs are to go, ``on_row(row)``
    gets each finished row."""
    import pyarrow.compute as pc

    if not out.parent.is_dir():
        raise SweepError(f"{out}: output folder does not exist")
    columns = list(FIXED_COLUMNS) + sweep.parameter_names + sweep.spec.metric_names + list(TRAILING_COLUMNS)
    kept, had = _kept(sweep, out, retry_failed, columns)
    done_ids = set(kept.column("run_id").to_pylist())
    table = Table(out, kept, column_units(sweep))
    if len(kept) != had or not out.exists():
        table.write()
    if on_start is not None:
        on_start(sweep.size - len(kept))
    done = 0
    try:  # leaving early closes the backend first: it starts no further run and stops those under way
        with closing(backend(r for r in sweep.points() if r.run_id not in done_ids)) as finished_rows:
            for finished in finished_rows:
                table.add(finished)
                done += 1
                if on_row is not None:
                    on_row(finished)
    finally:
        if table.pending:
            table.write()
    rows = table.table
    ok = rows.filter(pc.equal(rows.column("status"), "ok"))
    empty = [m for m in sweep.spec.metric_names if len(ok) and ok.column(m).null_count == len(ok)]
    return Outcome(done, len(kept), len(rows) - len(ok), had - len(kept), empty)


# ---- plots ------------------------------------------------------------------------------------
PARAMETER_UNITS = {"_hz": "Hz", "_deg": "deg", "_pct": "%", "_s": "s", "duration": "s", "frequency_error": "fraction"}


def parameter_label(key: str) -> str:
    """A scenario key as an axis label: the unit its name says (``*_hz``, ``*_deg``, ...), else
    SI, the scenario files' rule."""
    unit = next((u for end, u in PARAMETER_UNITS.items() if key.endswith(end)), None)
    return f"{key} [{unit}]" if unit else f"{key} (SI units)"


def plot(rows: list[dict], metric: str, param: str, by: str | None, out: Path, title: str = "",
         units: dict[str, str] | None = None) -> None:
    """``metric`` against ``param`` (one line per value of ``by``), through the mean of the rows
    at each ``param`` value, every row a dot; failed runs and null metrics are left out. The
    metric's unit from ``units`` (the table's, ``table_units``), the parameter's from its name."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not rows:
        raise SweepError(f"{out}: no rows to plot")
    for argument, name in (("metric", metric), ("param", param), ("by", by)):
        if name is not None and name not in rows[0]:
            raise SweepError(f"{argument}: no column {name!r} (columns: {', '.join(rows[0])})")
    good = [r for r in rows if r["status"] == "ok" and r[metric] is not None]
    if any(isinstance(r[metric], list) for r in good):
        raise SweepError(f"metric: {metric} is not a scalar metric")
    if not good:
        raise SweepError(f"metric: no successful run has {metric}")
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    groups: dict[Any, list[dict]] = {}
    for r in good:
        groups.setdefault(r[by] if by else None, []).append(r)
    numeric = all(isinstance(r[param], int | float) and not isinstance(r[param], bool) for r in good)
    order = sorted({r[param] for r in good}, key=lambda v: v if numeric else str(v))
    position = (lambda v: v) if numeric else {v: i for i, v in enumerate(order)}.__getitem__
    for label, members in groups.items():
        xs = [x for x in order if any(r[param] == x for r in members)]
        means = [np.mean([r[metric] for r in members if r[param] == x]) for x in xs]
        line, = ax.plot([position(x) for x in xs], means, marker="o", label=None if by is None else f"{by} = {label}")
        ax.scatter([position(r[param]) for r in members], [r[metric] for r in members], s=10, color=line.get_color(), alpha=0.5)
    if not numeric:
        ax.set_xticks(range(len(order)), [str(v) for v in order])
    from flexlink.metrics import labelled

    ax.set_xlabel(parameter_label(param))
    ax.set_ylabel(labelled(metric, (units or {}).get(metric, "")))
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    if by is not None:
        ax.legend()
    try:
        with files.atomic_output(out) as tmp:
            fig.savefig(tmp, dpi=120, format=out.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)


WALL_LIMIT_S = 3600.0  # a sweep estimated beyond this is refused unless forced (``flexlink sweep --force``)


def backend_for(workers: int | None, dask: str | None) -> Callable[[Iterable[Run]], Iterator[dict]]:
    """The process pool, or Dask for ``dask`` ("local" or a scheduler address); ``workers``
    defaults to the number of CPUs."""
    workers = workers or os.cpu_count() or 1
    return local_pool(workers) if dask is None else dask_cluster(dask, workers)

