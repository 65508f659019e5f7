"""Layer 8, on ``runner``: evaluating runs, what ``compare`` (reproductions) and ``sweep`` share.

The metric language of a reproduction's row and a sweep's kept metric (``metric``): a name of
``flexlink.metrics.evaluate`` (a number), or a table by ``kind``:

* ``window``: ``stat`` (rms, peak = max |y|, mean, mean_abs, peak_to_peak) of ``series`` (a key
  of the run's result: ``sensors/<channel>``, ``actuators/<name>``) over [``t0``, ``t1``] s;
* ``spectral_peak``: the frequency [Hz] of the Welch PSD peak of ``series`` nearest target
  ``mode`` (1-based) among ``frequencies_hz`` (default: the model's in-plane bending modes of
  ``link``), over [t0, t1], Welch segments of ``segment`` s (default half the window);
  ``mode_amplitude``: the height of that peak in the amplitude spectrum (a sine of amplitude a
  shows a), the amplitude at a mode;
* ``attenuation``: 100 (1 - m_after / m_before) [%] of a ``window`` / ``mode_amplitude`` metric
  ``of`` between the windows ``before`` and ``after`` ([t0, t1]) of one run;
* ``frf_gain``: the gain [unit of ``series`` per unit of ``input``] of the frequency response
  from ``input`` to ``series`` (H1 = P_xy / P_xx, ``metrics.frf_h1``) at a target mode as for
  ``spectral_peak``, or its resonance peak within +-5 % (``peak``), signed by in phase /
  opposition (``signed``) or in dB (``db``): a sensor's gain, or the ratio of two sensors' modal
  gains when ``input`` is a sensor too;
* ``ratio``: the metric ``of`` over the metric ``over`` of one run (``db``: 20 log10 of it);
* ``amplitude_error``: the LSM paper's maximum amplitude error [%] of an estimate ``series`` against
  a ``reference`` series of the same run (an estimator's output against a true value the rig
  measures independently, e.g. ``modal_coordinate`` sensors), 100 max |series - reference| /
  max |reference| over [t0, t1] at the estimate's instants (``metrics.amplitude_error_pct``);

and, across the runs of a reproduction:

* ``reduction``: 100 (1 - m / m_baseline) [%] of the metric ``of`` of this run against the run
  ``baseline`` (default: the file's);
* ``difference``: the metric ``of`` of this run minus that of the run ``minus``;
* ``ranking``: the order of ``runs`` by the metric ``of``, smallest first (unit-free; a row
  passes on the paper's order);
* ``trend``: the change of the metric ``of`` from ``runs[0]`` to ``runs[1]`` (a row passes on the
  paper's sign, ``rises`` / ``falls``).

``dominant_peak`` (one run): the frequency of peak ``index`` (ascending) among the ``peaks``
highest peaks of the Welch PSD of ``series``, wherever they lie.

Runs are made by one worker (``run``: a ``Task`` in, ``RunData`` out) on one process pool
(``in_processes``), for reproductions and sweeps alike.
"""

from __future__ import annotations

import itertools
import os
import select
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar, Union

import numpy as np
from pydantic import Discriminator, Field, Tag, model_validator

from flexlink import files, metrics
from flexlink.scenario import Strict
from flexlink.metrics import Undefined

if TYPE_CHECKING:
    from flexlink.runner import RunRecord

Item = TypeVar("Item")


Window = tuple[float, float]


# ---- metrics of one run -------------------------------------------------------------------
class WindowMetric(Strict):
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


class _AtMode(Strict):
    """A metric read at target ``mode`` (1-based) among ``frequencies_hz`` (default: the model's
    in-plane bending modes of ``link``), over [t0, t1], spectra of ``segment`` s."""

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

    def _among(self) -> str:
        return f"mode {self.mode} of {'model' if self.frequencies_hz is None else '/'.join(f'{f:g}' for f in self.frequencies_hz)} Hz"

    def targets(self, run: RunData):
        """The target frequencies [Hz], or ``Undefined``."""
        return self.frequencies_hz or run.model_hz(self.link, self.mode)


class SpectralMetric(_AtMode):
    kind: Literal["spectral_peak", "mode_amplitude"]

    def label(self) -> str:
        return f"{self.kind}({self.series}, {self._among()}{_span(self.t0, self.t1)})"

    def evaluate(self, run: RunData, t0=None, t1=None):
        windowed = _spectrum_window(run, self.series, self.t0 if t0 is None else t0, self.t1 if t1 is None else t1)
        if isinstance(windowed, Undefined):
            return windowed
        t, y = windowed
        targets = self.targets(run)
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


class DominantPeakMetric(Strict):
    """The frequency [Hz] of peak ``index`` (1-based, ascending in frequency) among the ``peaks``
    highest peaks of the Welch PSD of ``series`` over [t0, t1], wherever they lie (Mohamed 2005's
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
        windowed = _spectrum_window(run, self.series, self.t0 if t0 is None else t0, self.t1 if t1 is None else t1)
        if isinstance(windowed, Undefined):
            return windowed
        t, y = windowed
        found = metrics.dominant_peaks(*metrics.welch_psd(t, y, self.segment), self.peaks)
        return found if isinstance(found, Undefined) else found[self.index - 1]


class FrfGainMetric(_AtMode):
    """The gain |H(f)| [unit of ``series`` per unit of ``input``] of the frequency response from
    ``input`` to ``series`` (``metrics.frf_h1``: one segment of the whole window unless
    ``segment`` is given) at target ``mode`` (``_AtMode``), or with ``peak`` at the largest gain
    within +-5 % of it (a resonance read off a measured transfer function: the LSM paper's
    Figs. 6-7). ``signed``: times the sign of Re H, + in phase, - in opposition (the sign of the
    paper's Table 4, "in phase or in opposition of phase with the hub sensor"), undefined when
    the phase is within 30 deg of quadrature, which is neither; ``db``:
    20 log10 |H| [dB]. Between two sensors at a mode that dominates both, H = C_k,i / C_l,i, the
    ratio of their modal gains (the LSM paper's eq. 12)."""

    kind: Literal["frf_gain"]
    input: str
    peak: bool = False
    signed: bool = False
    db: bool = False

    @model_validator(mode="after")
    def _units(self):
        if self.signed and self.db:
            raise ValueError("signed: a gain in dB has no sign")
        return self

    def label(self) -> str:
        how = "peak " if self.peak else ""
        unit = " [dB]" if self.db else ""
        return f"{how}|H|({self.input} -> {self.series}, {self._among()}{_span(self.t0, self.t1)}){unit}"

    def evaluate(self, run: RunData):
        windows = [_spectrum_window(run, k, self.t0, self.t1) for k in (self.input, self.series)]
        for windowed in windows:
            if isinstance(windowed, Undefined):
                return windowed
        (tx, x), (ty, y) = windows
        if len(tx) != len(ty) or not np.allclose(tx, ty, atol=1e-9):
            return Undefined(f"{self.input} and {self.series} are not sampled at the same instants")
        targets = self.targets(run)
        if isinstance(targets, Undefined):
            return targets
        h = metrics.frf_at(*metrics.frf_h1(tx, x, y, self.segment), targets[self.mode - 1], self.peak)
        if isinstance(h, Undefined):
            return h
        if self.db:
            return 20.0 * float(np.log10(abs(h))) if abs(h) > 0 else Undefined("the gain is 0")
        if self.signed and abs(h.real) < 0.5 * abs(h):
            return Undefined(f"the phase is {np.degrees(np.angle(h)):.0f} deg: neither in phase nor in opposition "
                             f"(|H| = {abs(h):.4g})")
        return abs(h) * (float(np.sign(h.real)) if self.signed else 1.0)


class AttenuationMetric(Strict):
    kind: Literal["attenuation"]
    of: Annotated[Union[WindowMetric, SpectralMetric], Field(discriminator="kind")]
    before: Window
    after: Window

    def label(self) -> str:
        return f"attenuation({self.of.label()}, {_window(self.before)} -> {_window(self.after)} s)"

    def evaluate(self, run: RunData):
        return metrics.reduction_pct(self.of.evaluate(run, *self.after), self.of.evaluate(run, *self.before))


class AmplitudeErrorMetric(Strict):
    kind: Literal["amplitude_error"]
    series: str  # the estimate
    reference: str  # the true value, an independent series of the same run
    t0: float | None = None
    t1: float | None = None

    def label(self) -> str:
        return f"amplitude_error({self.series} vs {self.reference}{_span(self.t0, self.t1)})"

    def evaluate(self, run: RunData):
        return metrics.amplitude_error_pct(*run.series(self.series), *run.series(self.reference), self.t0, self.t1)


_Term = Annotated[Union[WindowMetric, SpectralMetric, DominantPeakMetric, FrfGainMetric, AttenuationMetric,
                        AmplitudeErrorMetric], Field(discriminator="kind")]


class RatioMetric(Strict):
    """The metric ``of`` over the metric ``over``, both of one run; ``db``: 20 log10 |of / over|
    [dB], for amplitudes (a gain "30 dB lower at mode 2 than at mode 1")."""

    kind: Literal["ratio"]
    of: _Term
    over: _Term
    db: bool = False

    def label(self) -> str:
        return f"{'dB of ' if self.db else ''}{self.of.label()} / {self.over.label()}"

    def evaluate(self, run: RunData):
        a, b = self.of.evaluate(run), self.over.evaluate(run)
        for v in (a, b):
            if isinstance(v, Undefined):
                return v
        if b == 0.0 or (self.db and a == 0.0):
            return Undefined("a ratio with a zero term")
        return 20.0 * float(np.log10(abs(a / b))) if self.db else float(a / b)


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


#: the metric tables on one run (with ``RatioMetric``, which combines two of them)
ONE_RUN = (WindowMetric, SpectralMetric, DominantPeakMetric, FrfGainMetric, AttenuationMetric, AmplitudeErrorMetric,
           RatioMetric)
SingleRun = _metrics(*ONE_RUN)


def label(spec) -> str:
    return spec if isinstance(spec, str) else spec.label()


def _spectrum_window(run: RunData, series: str, t0, t1):
    """(t, y) of ``series`` over [t0, t1] (``metrics.window``), or ``Undefined`` when the window
    holds too few samples for a spectrum."""
    t, y = metrics.window(*run.series(series), t0, t1)
    if len(t) < 8:
        return Undefined(f"{len(t)} samples in the window: too few for a spectrum")
    return t, y


def _span(t0, t1) -> str:
    return "" if t0 is None and t1 is None else f", {_window((t0, t1))} s"


def _window(w) -> str:
    return f"{'' if w[0] is None else f'{w[0]:g}'}-{'' if w[1] is None else f'{w[1]:g}'}"


# ---- metrics across runs ------------------------------------------------------------------
class ReductionMetric(Strict):
    kind: Literal["reduction"]
    of: SingleRun
    baseline: str | None = None

    def label(self, baseline: str | None = None) -> str:
        return f"reduction({label(self.of)} vs {self.baseline or baseline})"


class DifferenceMetric(Strict):
    kind: Literal["difference"]
    of: _metrics(*ONE_RUN, ReductionMetric)
    minus: str

    def label(self, baseline: str | None = None) -> str:
        inner = self.of.label(baseline) if isinstance(self.of, ReductionMetric) else label(self.of)
        return f"{inner} minus {self.minus}"


class RankingMetric(Strict):
    """The order of ``runs`` by the metric ``of``, smallest first; the row's ``paper`` is the
    paper's order (run names, smallest first) and the row passes when the two are the same:
    unit-free, for a paper's "least effort", "faster", "best"."""

    kind: Literal["ranking"]
    of: _metrics(*ONE_RUN, ReductionMetric)
    runs: Annotated[list[str], Field(min_length=2)]

    def label(self, baseline: str | None = None) -> str:
        inner = self.of.label(baseline) if isinstance(self.of, ReductionMetric) else label(self.of)
        return f"order of {', '.join(self.runs)} by {inner}"


class TrendMetric(Strict):
    """The change of the metric ``of`` from run ``runs[0]`` to run ``runs[1]`` (the second's
    value minus the first's); the row's ``paper`` is the sign the paper states, "rises" or
    "falls", and the row passes when the change has that sign."""

    kind: Literal["trend"]
    of: _metrics(*ONE_RUN, ReductionMetric)
    runs: Annotated[list[str], Field(min_length=2, max_length=2)]

    def label(self, baseline: str | None = None) -> str:
        inner = self.of.label(baseline) if isinstance(self.of, ReductionMetric) else label(self.of)
        return f"change of {inner} from {self.runs[0]} to {self.runs[1]}"


RowMetric = _metrics(*ONE_RUN, ReductionMetric, DifferenceMetric, RankingMetric, TrendMetric)
ORDERED = (RankingMetric, TrendMetric)  # rows gated on an order or a sign, not a tolerance
TRENDS = {"rises": 1.0, "falls": -1.0}


# ---- the runs metrics are evaluated on ----------------------------------------------------
@dataclass
class RunData:
    """One run a metric is evaluated on: its name and its record (``runner.RunRecord``: the
    result, the named metrics, the links' modes when asked for)."""

    name: str
    record: RunRecord

    @property
    def named(self) -> dict:
        return self.record.metrics

    def series(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        result = self.record.result
        if key not in result.series:
            raise KeyError(f"no series {key!r} in run {self.name} (has: {', '.join(sorted(result.keys()))})")
        return result.t(key), result[key]

    def model_hz(self, link: str | None, mode: int):
        """The model's bending frequencies of ``link`` (default: the rig's one link), at least
        ``mode`` of them."""
        modes = self.record.modes
        name = link or (next(iter(modes)) if len(modes) == 1 else None)
        if name is None:
            return Undefined(f"the rig has links {', '.join(modes)}: name one with link = ...")
        if name not in modes:
            return Undefined(f"no link {name!r}")
        hz = modes[name].model_hz
        return hz if len(hz) >= mode else Undefined(f"link {name} reports {len(hz)} modes, not {mode}")


def leaves(m):
    """The metric tables on series (window, spectral, amplitude error) inside a row's metric."""
    if isinstance(m, (WindowMetric, SpectralMetric, DominantPeakMetric, AmplitudeErrorMetric, FrfGainMetric)):
        yield m
    elif isinstance(m, RatioMetric):
        yield from leaves(m.of)
        yield from leaves(m.over)
    elif isinstance(m, (AttenuationMetric, ReductionMetric, DifferenceMetric, *ORDERED)):
        yield from leaves(m.of)


def keys(leaf) -> list[str]:
    """The series a leaf metric reads."""
    if isinstance(leaf, AmplitudeErrorMetric):
        return [leaf.series, leaf.reference]
    return [leaf.input, leaf.series] if isinstance(leaf, FrfGainMetric) else [leaf.series]


def modes_needed(specs) -> int:
    """How many model modes of each link the metrics ``specs`` read (the highest ``mode`` of a
    spectral metric without ``frequencies_hz``; 0: none, no modal analysis)."""
    return max([leaf.mode for spec in specs for leaf in leaves(spec)
                if isinstance(leaf, _AtMode) and leaf.frequencies_hz is None] + [0])


def parts(m):
    """The metric names and series tables a metric reads, through its ``of``."""
    if isinstance(m, str | WindowMetric | SpectralMetric | DominantPeakMetric | AmplitudeErrorMetric):
        yield m
    elif hasattr(m, "of"):
        yield from parts(m.of)


def problems(m, exp, where: str = "the run") -> list[str]:
    """What the metric ``m`` reads that a run of the built experiment ``exp`` (``where``) will
    not have (a metric name, a series, a link), one message each; checked before running."""
    import difflib

    known, series = metrics.names(exp), metrics.series_keys(exp)
    out = []
    for part in parts(m):
        if isinstance(part, str):
            if part not in known:
                out.append(metrics.unknown_name(part, known, where))
            continue
        for key in keys(part):
            if key not in series:
                near = difflib.get_close_matches(key, series, n=1, cutoff=0.6)
                out.append(f"no series {key!r} in {where} (" + (f"did you mean {near[0]!r}?)" if near else
                                                                f"has: {', '.join(series)})"))
        if isinstance(part, SpectralMetric) and part.link is not None and part.link not in exp.rig.links:
            out.append(f"link: no link {part.link!r} (links: {', '.join(exp.rig.links)})")
    return out


# ---- running ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Task:
    """One run to make: the scenario at ``path`` with ``--set`` style ``overrides``, ``duration``
    and ``seed`` (None: the scenario's), the model modes its metrics read (``modes_needed``) and
    the recording to write (None: none)."""

    name: str
    path: str
    overrides: tuple[str, ...] = ()
    duration: float | None = None
    seed: int | None = None
    modes: int = 0
    save: Path | None = None


def run(task: Task, rigs: dict | None = None) -> RunData:
    """Run one task (``runner.run_one``, never raising for a bad scenario: the record says):
    the worker of ``compare`` and ``sweep``; ``rigs``: the worker's built rigs, to reuse
    (``run_one``)."""
    from flexlink.runner import run_one

    watch = None
    if task.save is not None:
        @contextmanager
        def watch(exp):
            from flexlink import recording

            with files.atomic_output(task.save) as tmp, recording.record(exp, save=tmp) as recorder:
                yield recorder

    return RunData(task.name, run_one(task.path, task.overrides, task.duration, task.seed, watch=watch,
                                      modes=task.modes, rigs=rigs))


@dataclass(frozen=True)
class WorkerDied:
    """What ``in_processes`` hands back for an item whose worker process died."""

    reason: str


class Stopped(BaseException):
    """A worker's SIGTERM (``in_processes`` stopping its pool): the run unwinds, removing its
    temporaries, and the worker exits instead of taking the next item."""


def _stop(signum, frame) -> None:
    raise Stopped


def warm(parent: int | None = None) -> None:
    """Worker start: import the loop once, not in the first run; with ``parent``, end with that
    process (``ends_with``), leave SIGINT to it (a ^C reaches the whole process group; the
    parent decides) and unwind on SIGTERM (``Stopped``)."""
    import signal

    import flexlink.loop  # noqa: F401

    if parent is not None:
        ends_with(parent)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, _stop)


def ends_with(parent: int) -> None:
    """End this process (SIGKILL) as soon as the process ``parent`` ends, however it ends: a
    pool's workers are the forkserver's children, so a parent-death signal would not reach
    them, and a worker blocked on its task queue never sees the parent go (the forkserver, in
    turn, ends when its last worker has). A daemon thread waits on a pidfd (Linux), else polls."""
    import signal
    import threading

    def watch():
        try:
            fd = os.pidfd_open(parent)
        except ProcessLookupError:  # already gone
            fd = None
        except (AttributeError, OSError):  # no pidfd here: poll
            while files.running(parent):
                time.sleep(1.0)
            fd = None
        if fd is not None:
            select.select([fd], [], [])
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="flexlink-parent-watch", daemon=True).start()


def _stoppable(work: Callable[[Item], Any], item: Item) -> Any:
    """``work(item)`` on a worker; a ``Stopped`` worker exits once the run has unwound."""
    try:
        return work(item)
    except Stopped:
        os._exit(143)


STOP_WAIT_S = 10.0  # how long a stopped worker may take to unwind before it is killed


def in_processes(work: Callable[[Item], Any], items: Iterable[Item], workers: int) -> Iterator[tuple[Item, Any]]:
    """(item, ``work(item)``) for each item as it finishes, on a pool of ``workers`` processes
    (forkserver, the loop and ``work``'s module imported once per worker); an item whose process
    died comes with ``WorkerDied``. Items are taken from ``items`` as workers free up (a few
    ahead), never all at once. Leaving early (an error, ^C, SIGTERM, ``close()``) starts no
    further item and stops the runs under way (SIGTERM: each unwinds, removing its temporaries,
    then SIGKILL after STOP_WAIT_S); a worker also ends when this process does (``ends_with``)."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["flexlink.loop", work.__module__])
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=warm, initargs=(os.getpid(),))
    pending = iter(items)
    running: dict = {}
    finished = False
    try:
        while True:
            for item in itertools.islice(pending, max(0, 2 * workers - len(running))):
                try:
                    running[pool.submit(_stoppable, work, item)] = item
                except BrokenProcessPool as exc:  # a worker died under an earlier item: so do the rest
                    for lost in itertools.chain([item], pending):
                        yield lost, WorkerDied(f"worker process died: {exc}")
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                item = running.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool as exc:
                    result = WorkerDied(f"worker process died: {exc}")
                yield item, result
        finished = True
    finally:
        processes = list((pool._processes or {}).values())  # noqa: SLF001  (3.11 cannot terminate a pool's workers)
        pool.shutdown(wait=False, cancel_futures=True)
        if not finished:
            _stop_workers(processes)


def _stop_workers(processes) -> None:
    """SIGTERM each live worker (it unwinds: ``Stopped``), SIGKILL those still there after STOP_WAIT_S."""
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + STOP_WAIT_S
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join(1.0)
