"""Front end: the ``flexlink`` command line."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from flexlink import files
from flexlink.errors import ScenarioError
from flexlink.runner import Watcher
from typer._click import ClickException  # typer vendors click
from typer._click.exceptions import NoArgsIsHelpError
from typer.core import TyperGroup

class _OneLineErrors(TyperGroup):
    """Usage errors (an unknown option, a value of the wrong type, a missing argument) as one
    ``flexlink: error:`` line naming the option, like every other error, instead of click's
    usage block."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            code = super().main(args, prog_name, complete_var, False, **extra)
        except NoArgsIsHelpError as exc:  # bare ``flexlink``: the help
            exc.show()
            sys.exit(exc.exit_code)
        except ClickException as exc:
            print(f"flexlink: error: {exc.format_message()}", file=sys.stderr)
            sys.exit(exc.exit_code)
        except typer.Abort:
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, cls=_OneLineErrors,
                  help="flexlink: flexible-link manipulator testbed on MuJoCo.")


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        print(f"flexlink {version('flexlink')}")
        raise typer.Exit()


@app.callback()
def _options(_: Annotated[bool, typer.Option("--version", callback=_print_version, is_eager=True,
                                              help="Print the version and exit.")] = False) -> None:
    """flexlink: flexible-link manipulator testbed on MuJoCo."""


ScenarioArg = Annotated[Path, typer.Argument(help="Scenario TOML file.")]
SetOpt = Annotated[Optional[list[str]], typer.Option("--set", help="Override a scenario key: key.path=value.")]


def fail(message: str, code: int = 2) -> None:
    """Print the error (one line per problem) and exit with ``code`` (2: bad input, 3: the
    simulation diverged)."""
    for line in message.splitlines() or [""]:
        print(f"flexlink: error: {line}", file=sys.stderr)
    raise typer.Exit(code)


def in_option_words(message: str, words: dict[str, str], leading: dict[str, str] | None = None) -> str:
    """A library message in the command's words: each phrase of ``words`` (a key the library
    names, e.g. ``: duration: ``) replaced by the command line's (``: --duration: ``), and a
    leading argument name of ``leading`` (``spawn: ...``) by its option (``--spawn: ...``)."""
    for word, option in (leading or {}).items():
        if message.startswith(f"{word}: "):
            message = option + message[len(word):]
    for word, option in words.items():
        message = message.replace(word, option)
    return message


# what run_one and the recording name, as the options of ``run`` that set them
RUN_WORDS = {": duration: ": ": --duration: ", "lift the wall-time limit": "give --force",
             "save the recording to a file": "save the recording with --save"}
SINKS = {"spawn": "--spawn"}
# what flexlink.remote names, as the options of ``serve`` that set them
SERVE_WORDS = {": replace: ": ": --replace: ", ": replace ": ": --replace ", ": clock ": ": --clock ",
               ": observe ": ": --observe "}


def _checked(path: Path, make, words: dict[str, str] | None = None):
    """``make()``, with a bad scenario turned into a one-line error (in the command's
    ``words``, ``in_option_words``)."""
    try:
        return make()
    except ScenarioError as exc:
        fail(in_option_words(str(exc), words or {}))
    except ValueError as exc:
        fail(f"{path}: {exc}")


def _experiment(path: Path, overrides: list[str] | None):
    from flexlink.loop import Experiment

    return _checked(path, lambda: Experiment.from_file(path, overrides))


@app.command()
def modes(path: ScenarioArg, json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
          n: Annotated[Optional[int], typer.Option("--modes", "-n", min=1, help="Modes per link.")] = None,
          set_: SetOpt = None) -> None:
    """Model vs reference bending frequencies (analytic, or an FE model of the assembly) and
    realised damping of every link."""
    from flexlink.analysis import ModesError, modes_report

    rig = _experiment(path, set_).rig
    try:
        report = modes_report(rig, n)
    except ModesError as exc:
        fail(f"{path}: {str(exc).replace(f'n = {n}: ', f'--modes {n}: ', 1)}")
    if json_out:
        print(report.to_json())
        return
    console = Console()
    console.print(f"[bold]{report.scenario}[/]  dt = {report.timestep:g} s, integrator {report.integrator}")
    for name, row in report.links.items():
        table = Table(title=f"link {name}: {row.discretization}, {row.elements} elements; "
                            f"analytic case: {row.analytic_case}; reference: {row.reference}")
        for col in ("mode", "model Hz", "reference Hz", "error %", "zeta model", "zeta requested"):
            table.add_column(col, justify="right")
        req = row.requested_damping_ratio
        for i, (fm, fr, err, z) in enumerate(zip(row.model_hz, row.reference_hz, row.error_pct, row.damping_ratio)):
            table.add_row(str(i + 1), f"{fm:.4f}", f"{fr:.4f}", f"{err:+.3f}", f"{z:.5f}",
                          f"{req[i]:.5f}" if i < len(req) else "-")
        console.print(table)


@app.command()
def export(path: ScenarioArg,
           output: Annotated[Path, typer.Option("--output", "-o", help="MJCF file to write.")],
           set_: SetOpt = None) -> None:
    """Write the complete MJCF of a scenario; it loads in stock MuJoCo (actuators that act from
    Python are listed in a comment)."""
    from flexlink.export import mjcf

    xml = mjcf(_experiment(path, set_))
    write_atomic(output, xml)
    print(f"wrote {output}")


def distinct_outputs(outputs: dict[str, Path | None] | list[tuple[str, Path | None]]) -> None:
    """A one-line error when two outputs of one command (what writes it, its path; None: not
    given) are the same file: the second write would replace the first."""
    seen: dict[Path, str] = {}
    for what, path in outputs.items() if isinstance(outputs, dict) else outputs:
        if path is not None and path.resolve() in seen:
            fail(f"{seen[path.resolve()]} and {what}: both write {path}; give each its own file")
        if path is not None:
            seen[path.resolve()] = what


def write_atomic(path: Path, text: str) -> None:
    """``files.write_atomic``, a failure turned into a one-line error."""
    try:
        files.write_atomic(path, text)
    except OSError as exc:
        fail(str(exc))


FIGURE = (".png",)
FIGURES = (".png", ".pdf", ".svg")  # what matplotlib writes by the name's suffix


def checked_output(option: str, path: Path | None, suffixes: tuple[str, ...]) -> None:
    """Before any work: the output ``path`` given with ``option`` ends in one of ``suffixes``
    and can be written (``files.check_writable``); a one-line error otherwise."""
    if path is None:
        return
    if path.suffix.lower() not in suffixes:
        fail(f"{option} {path}: give a {' or '.join(suffixes)} file")
    try:
        files.check_writable(path)
    except OSError as exc:
        fail(f"{option} {exc}")


@contextmanager
def atomic_output(path: Path):
    """``files.atomic_output``, a failure turned into a one-line error."""
    try:
        with files.atomic_output(path) as tmp:
            yield tmp
    except OSError as exc:
        fail(str(exc))


# ---- experiments --------------------------------------------------------------------------
class _Progress(Watcher):
    """A rich progress bar on a terminal, redrawn at most ten times a second."""

    def __init__(self, bar, task):
        self.bar, self.task, self.shown = bar, task, 0.0

    def on_sample(self, t, data) -> None:
        now = time.monotonic()
        if now - self.shown > 0.1:
            self.shown = now
            self.bar.update(self.task, completed=t)


@contextmanager
def _progress(duration: float):
    """A ``_Progress`` on a terminal (None off a terminal)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    console = Console(stderr=True)
    if not console.is_terminal:
        yield None
        return
    with Progress(TextColumn("sim t = {task.completed:.3f} / {task.total:g} s"), BarColumn(), TimeRemainingColumn(),
                  console=console, transient=True) as bar:
        yield _Progress(bar, bar.add_task("run", total=duration))


@contextmanager
def _failing_on(error: type[Exception], words: dict[str, str] | None = None, leading: dict[str, str] | None = None):
    """Turn ``error`` raised in the block into a one-line error, in the command's words
    (``in_option_words``)."""
    try:
        yield
    except error as exc:
        fail(in_option_words(str(exc), words or {}, leading))


def _table_console(piped_width: int) -> Console:
    """A console for a wide table: ``piped_width`` columns when there is no terminal to fit."""
    console = Console()
    if not console.is_terminal:
        console.width = piped_width
    return console


def _print_metrics(rows) -> None:
    console = _table_console(160)
    table = Table(title="metrics")
    for col in ("metric", "simulated", "paper", "error %"):
        table.add_column(col, justify="left" if col == "metric" else "right", overflow="fold")
    for row in rows:
        table.add_row(*row)
    console.print(table)


# the options of ``run`` that ``serve`` shares
SaveOpt = Annotated[Optional[Path], typer.Option(
    "--save", help="Write the rerun recording to this .rrd file (its folder is created).")]
SpawnOpt = Annotated[bool, typer.Option("--spawn", help="Stream to a new rerun viewer.")]
ConnectOpt = Annotated[Optional[str], typer.Option(
    "--connect", help="Stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy.")]
DurationOpt = Annotated[Optional[float], typer.Option("--duration", help="Seconds (default: the scenario's).")]
MetricsOpt = Annotated[Optional[Path], typer.Option(
    "--metrics", help="Metrics JSON (default: <stem>.metrics.json beside the recording; without --save, none).")]


@dataclass
class _RunOutputs:
    """Where a run's outputs go: ``watch(exp)`` opens its recorder and progress bar, ``json``
    is the metrics' temporary (None: no metrics file), ``lost`` collects viewers that failed
    after the run."""

    watch: object
    json: Path | None
    metrics: Path | None
    save: Path | None
    lost: list[str]
    shown: list[str]  # warnings printed before the run

    def write_metrics(self, report: dict) -> None:
        if self.json is not None:
            self.json.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")


@contextmanager
def _run_outputs(save: Path | None, spawn: bool, connect: str | None, metrics_out: Path | None,
                 duration: float | None):
    """The checked outputs of ``run`` and ``serve`` (one sink; folders created), written
    atomically when the block succeeds (``atomic_output``)."""
    from flexlink.runner import Watchers

    sinks = [flag for flag, given in (("--save", save), ("--spawn", spawn), ("--connect", connect)) if given]
    if len(sinks) > 1:
        fail(f"{' and '.join(sinks)}: give one of --save, --spawn, --connect")
    if save is not None and save.suffix != ".rrd":
        fail(f"--save {save}: a recording is a .rrd file")
    if metrics_out is not None and metrics_out.suffix != ".json":
        fail(f"--metrics {metrics_out}: the metrics are a .json file")
    metrics_out = metrics_out or (save.with_suffix(".metrics.json") if save else None)
    if connect is not None:  # before the run: rerun's client would retry in the background
        from flexlink import recording

        try:
            recording.check_listening(connect)
        except recording.RecordingError as exc:
            fail(f"--connect {in_option_words(str(exc), RUN_WORDS)}")
    lost: list[str] = []  # a viewer that failed after the run
    warned: list[str] = []
    with ExitStack() as stack:
        for out in (save, metrics_out):
            if out is not None and out.is_dir():
                fail(f"{out}: is a folder; give a file name")
            try:
                if out is not None:
                    out.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                fail(f"{out}: cannot create its folder: {exc.strerror}")
        rrd_tmp = stack.enter_context(atomic_output(save)) if save else None
        json_tmp = stack.enter_context(atomic_output(metrics_out)) if metrics_out else None

        @contextmanager
        def watch(exp):
            for warning in exp.rig.warnings:  # before the run: what it will cost
                print(f"flexlink: warning: {exp.scenario.source}: {warning}", file=sys.stderr)
                warned.append(warning)
            with ExitStack() as inner:
                recorder = None
                if sinks:
                    from flexlink import recording  # rerun loads only for a run that records

                    inner.enter_context(_failing_on(recording.RecordingError, RUN_WORDS, SINKS))
                    recorder = inner.enter_context(recording.record(exp, save=rrd_tmp, spawn=spawn, connect=connect,
                                                                    lost=lost))
                shown = exp.scenario.simulation.duration if duration is None else duration
                yield Watchers(recorder, inner.enter_context(_progress(shown)))

        yield _RunOutputs(watch, json_tmp, metrics_out, save, lost, warned)


def _report_run(path: Path, record, outputs: _RunOutputs) -> None:
    """Print a finished run's warnings, its metrics beside the paper's and what was written."""
    from flexlink import metrics, report_text

    for warning in record.warnings:
        if warning not in outputs.shown:
            print(f"flexlink: warning: {path}: {warning}", file=sys.stderr)
    for message in outputs.lost:
        print(f"flexlink: warning: {in_option_words(message, RUN_WORDS, SINKS)}; the metrics are kept", file=sys.stderr)
    rows = report_text.paper_table(metrics.paper_rows(record.metrics, record.paper))
    if rows:
        _print_metrics(rows)
    else:
        print("no metrics: the scenario has no link sensors, actuators, step references or [paper] figures")
    written = [str(outputs.metrics)] if outputs.metrics else []
    if outputs.save:
        written.append(f"{outputs.save} ({outputs.save.stat().st_size / 1e3:.0f} kB)")
    print(f"wrote {' and '.join(written)}" if written else "wrote no file (keep the metrics with --metrics FILE.json)")


def _units(exp) -> dict[str, str]:
    """The unit of each actuator and sensor channel by its bare name (as ``lti`` labels them)."""
    from flexlink import metrics

    return {key.split("/", 1)[1]: unit for key, unit in metrics.units(exp).items() if not key.startswith("controllers/")}


@app.command()
def run(path: ScenarioArg, save: SaveOpt = None, spawn: SpawnOpt = False, connect: ConnectOpt = None,
        duration: DurationOpt = None, metrics_out: MetricsOpt = None,
        force: Annotated[bool, typer.Option(
            "--force", help="Run even if the estimated wall time is beyond the limit (10 min).")] = False,
        set_: SetOpt = None) -> None:
    """Run a scenario headless (or streamed to rerun) and print its metrics; --metrics (or --save)
    writes them as JSON, without either nothing is written.
    Exit status: 0 done, 2 bad input, 3 the simulation diverged, 130/143 interrupted."""
    from flexlink import budget
    from flexlink.runner import run_one

    with _run_outputs(save, spawn, connect, metrics_out, duration) as outputs:
        record = run_one(path, set_ or [], duration, watch=outputs.watch,
                         wall_limit_s=None if force else budget.WALL_LIMIT_S)
        if not record.ok:
            fail(in_option_words(record.error, RUN_WORDS), 3 if record.status == "diverged" else 2)
        outputs.write_metrics(record.report())
    _report_run(path, record, outputs)


def _scenario_folder(folder: Path | None) -> Path:
    """``--dir``, else ./scenarios, else the scenarios/ folder of the repository holding the package."""
    if folder is not None:
        if not folder.is_dir():
            fail(f"--dir {folder}: no such folder")
        return folder
    for candidate in (Path("scenarios"), Path(__file__).resolve().parents[1] / "scenarios"):
        if candidate.is_dir():
            return candidate
    fail("no scenarios folder here (./scenarios); give --dir")


@app.command("list")
def list_(folder: Annotated[Optional[Path], typer.Option("--dir", help="Folder of scenario files.")] = None) -> None:
    """The scenarios in a folder with their one-line descriptions, as paths that run from here."""
    from flexlink import scenario as scenario_mod

    folder = _scenario_folder(folder)
    paths = sorted(folder.glob("*.toml"))
    names = [_runnable(f) for f in paths]
    width = max(map(len, names), default=0)
    for f, name in zip(paths, names):
        try:
            description = scenario_mod.load(f).description
        except ScenarioError as exc:
            first, *more = str(exc).splitlines()
            description = f"(invalid: {first}" + (f" (+{len(more)} more))" if more else ")")
        print(f"{name:<{width}}  {description}")


def _runnable(path: Path) -> str:
    """``path`` as given from the current folder, else absolute."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path.resolve())


@app.command()
def view(path: Annotated[Path, typer.Argument(help="Recording (.rrd) to open.")]) -> None:
    """Open a recording in the rerun viewer."""
    from flexlink.recording import RecordingError, check_display, viewer_executable

    if not path.is_file():
        fail(f"{path}: no such recording")
    if path.suffix != ".rrd":
        fail(f"{path}: not a recording: view opens the .rrd files of flexlink run --save")
    exe = viewer_executable()
    if exe is None:
        fail("no rerun viewer found (install rerun-sdk)")
    try:
        check_display(str(path))
    except RecordingError as exc:
        fail(str(exc))
    raise typer.Exit(subprocess.call([exe, str(path)]))


# ---- design-time tools: robust synthesis (the hub-angle paper) and ARX identification (the tube paper) --------
def _as_options(words: dict[str, str], make):
    """``make()``, with a library error that starts with one of its argument words
    (``actuator: ...``) given the command's option for it (``--input: ...``)."""
    try:
        return make()
    except ValueError as exc:
        word, sep, rest = str(exc).partition(": ")
        if sep and word in words:
            raise ValueError(f"{words[word]}: {rest}") from None
        raise


def _given(**options):
    """The options given on the command line (the library's defaults stand for the others)."""
    return {k: v for k, v in options.items() if v is not None}


@app.command()
def synthesize(path: ScenarioArg,
               method: Annotated[str, typer.Option("--method", help="hinf | lsdp | mu.")],
               output: Annotated[Path, typer.Option("--output", "-o", help="Controller .npz to write.")],
               input_: Annotated[Optional[str], typer.Option(
                   "--input", help="Actuator the controller drives (default: pzt).")] = None,
               sensor: Annotated[Optional[str], typer.Option(
                   "--output-channel", help="Sensor channel it reads (default: tip).")] = None,
               perturb: Annotated[Optional[list[str]], typer.Option(
                   "--perturb", help="key.path=value of the perturbed model the uncertainty box spans "
                                     "(default: links.beam.tip.mass=0.4).")] = None,
               rate: Annotated[float, typer.Option("--rate", help="Controller rate [Hz].")] = 10000.0,
               scale: Annotated[Optional[float], typer.Option(
                   "--scale", help="Design units per sensor unit (default: 1e3, the hub-angle paper's mm/m).")] = None,
               json_out: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
               set_: SetOpt = None) -> None:
    """The hub-angle paper: an H-inf, loop-shaping or mu controller from the 2-mode uncertain model (eq. 8-21)
    of the scenario and of its --perturb variant, for the statespace kind."""
    import warnings

    from flexlink import synthesis
    from flexlink.controllers import statespace

    if method not in synthesis.METHODS:
        fail(f"--method {method}: must be one of {', '.join(synthesis.METHODS)}")
    checked_output("-o", output, (".npz",))
    for option, value in (("--rate", rate), ("--scale", scale)):
        if value is not None and not (math.isfinite(value) and value > 0):
            fail(f"{option} {value:g}: must be a finite number > 0")
    for item in perturb or []:
        if "=" not in item:
            fail(f"--perturb {item}: expected key.path=value")
    nominal = _experiment(path, set_)
    given = _given(actuator=input_, sensor=sensor, scale=scale, perturb=perturb)
    words = {"method": "--method", "rate": "--rate", "actuator": "--input", "sensor": "--output-channel"}
    perturbing = {"perturb = ": "--perturb " if perturb else "the default --perturb "}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        made = _checked(path, lambda: _as_options(words, lambda: synthesis.synthesize(nominal, method, rate, **given)),
                        perturbing)
    with _failing_on(OSError), files.atomic_output(output) as tmp:
        statespace.save(made.controller, tmp)
    report = _synthesis_report(made, str(output))
    if json_out:
        print(json.dumps(report, indent=2))
        return
    figures = {k: report[k] for k in ("gamma", "epsilon_max", "epsilon", "mu") if k in report}
    print(f"{method}: order {report['order']}, " + ", ".join(f"{k} = {v:.4g}" for k, v in figures.items()))
    for step in report["iterations"]:
        print(f"  D-K iteration {step['iteration']}: gamma = {step['gamma']:.4g}, mu = {step['mu_peak']:.4g} "
              f"at {step['mu_peak_hz']:.3g} Hz" + ("" if step["stabilises_full_models"] else
                                                    " (destabilises a full model: not kept)"))
    checks = report["checks"]
    print(f"  closed loop: {checks['vertices'] - checks['unstable_vertices']}/{checks['vertices']} vertices stable; "
          f"full models {checks['stable_full_models']} (continuous), {checks['stable_full_models_discrete']} "
          f"(discrete at {rate:g} Hz)")
    print(f"wrote {output}")


def _synthesis_report(made, file: str) -> dict:
    """``flexlink synthesize --json``: the design's figures, D-K iterations, checks and models."""
    import dataclasses
    import math

    d = made.design
    steps = [{"iteration": i + 1, "gamma": h.gamma, "mu_peak": h.mu_peak, "mu_peak_hz": h.mu_frequency / (2 * math.pi),
              "stabilises_full_models": h.admissible} for i, h in enumerate(d.history)]
    return {
        "method": d.method, "input": made.actuator, "output": made.sensor, "rate": made.rate, "order": d.K.nstates,
        **d.figures, "iterations": steps, "checks": dataclasses.asdict(made.checks),
        "modes": [{"hz": m.hz, "phi12": m.phi12, "two_xi": m.two_xi, "r": m.r} for m in made.nominal.modes],
        "feedthrough": made.nominal.feedthrough,
        "models_hz": [[m.hz for m in mm.modes] for mm in made.models],
        "ranges": dict(zip(made.ranges.labels, made.ranges.values)),
        "range_rule": next(iter(made.ranges.rules.values())),
        "file": file,
    }


@app.command()
def identify(path: ScenarioArg,
             input_: Annotated[str, typer.Option("--input", help="Actuator whose command is the input.")],
             output: Annotated[str, typer.Option("--output", help="Sensor channel that is the output.")],
             na: Annotated[int, typer.Option("--na", min=1, help="Order of A.")],
             nb: Annotated[int, typer.Option("--nb", min=1, help="Order of B.")],
             nk: Annotated[int, typer.Option("--nk", min=0, help="Input delay [samples].")] = 1,
             band: Annotated[float, typer.Option("--band", help="Report resonances up to this frequency [Hz].")] = 1000.0,
             duration: Annotated[Optional[float], typer.Option("--duration", help="Seconds (default: the scenario's).")] = None,
             json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
             plot: Annotated[Optional[Path], typer.Option("--plot", help="Write measured vs ARX spectra to PNG.")] = None,
             tune_pid: Annotated[Optional[str], typer.Option(
                 "--tune-pid", help="Tune the discrete PD of eq. 2 on the ARX model for these modes [Hz], e.g. 245.9,691.")] = None,
             design: Annotated[Optional[str], typer.Option(
                 "--design", help="Design a controller on the ARX model: lqg (needs -o).")] = None,
             controller: Annotated[Optional[Path], typer.Option(
                 "-o", "--controller", help="Write the designed controller (.npz for the statespace kind).")] = None,
             set_: SetOpt = None) -> None:
    """The tube paper: run the scenario, fit an ARX model (eq. 1) from --input to --output, report the
    held-out fit, resonances and damping; with --tune-pid, PD gains for the pid kind tuned on
    the identified model; with --design lqg -o FILE, an LQG controller designed on the
    identified resonances up to --band (``identification.design_lqg``) for the statespace kind."""
    import dataclasses

    from flexlink import identification
    from flexlink.controllers import statespace

    if duration is not None and not (math.isfinite(duration) and duration > 0):
        fail(f"--duration {duration:g}: must be a finite number > 0")
    try:
        targets = [float(f) for f in tune_pid.split(",")] if tune_pid else None
    except ValueError:
        fail(f"--tune-pid {tune_pid}: frequencies in Hz, comma-separated")
    if design not in (None, "lqg"):
        fail(f"--design {design}: the one design is lqg")
    if (design is None) != (controller is None):
        fail("--design and -o go together")
    checked_output("-o", controller, (".npz",))
    checked_output("--plot", plot, FIGURE)
    exp = _experiment(path, set_)
    words = {"actuator": "--input", "channel": "--output", "na": "--na",
             "duration": "simulation.duration" if duration is None else "--duration"}
    period = _checked(path, lambda: _as_options(words, lambda: identification.sample_period(exp, input_, output)))
    span = exp.scenario.simulation.duration if duration is None else duration
    _checked(path, lambda: _as_options(words, lambda: identification.check_data(int(span / period + 1e-9) + 1, period,
                                                                               na, nb, nk)))
    result = exp.run(duration)
    u, y, dt = _checked(path, lambda: _as_options(words, lambda: identification.from_result(result, input_, output)))
    found = _checked(path, lambda: _as_options(words, lambda: identification.identify(u, y, dt, na, nb, nk, band_hz=band)))
    wrong, doubts = identification.plausibility(found)
    if wrong:
        fail(f"{path}: --na {na} --nb {nb}: {wrong}; lower --na / --nb")
    for doubt in doubts:
        print(f"flexlink: warning: {path}: --na {na} --nb {nb}: {doubt}; lower --na / --nb", file=sys.stderr)
    model = found.model
    hz, zeta = model.poles()
    report = {"scenario": exp.scenario.name, "input": input_, "output": output,
              "na": len(model.a) - 1, "nb": len(model.b), "nk": model.nk, "dt": model.dt,
              "fit_pct": found.fit_pct, "resonances_hz": found.resonances_hz, "damping": found.damping,
              "poles_hz": hz.tolist(), "poles_damping": zeta.tolist(), "a": model.a.tolist(), "b": model.b.tolist()}
    if targets:
        report["pid"] = dataclasses.asdict(_checked(path, lambda: identification.tune_pid(model, targets)))
    if design:
        made = _checked(path, lambda: identification.design_lqg(model, band))
        with _failing_on(OSError), files.atomic_output(controller) as tmp:
            statespace.save(made.controller, tmp)
        report["design"] = {"method": design, "file": str(controller), "rho": made.rho, "min_damping": made.min_damping,
                            "arx": dataclasses.asdict(made.arx), "design_model": dataclasses.asdict(made.design_model),
                            "open_loop": {"modes_hz": made.open_loop_hz, "damping": made.open_loop_damping},
                            "attenuation_pct": made.attenuation_pct}
    if plot is not None:
        with _failing_on(OSError), files.atomic_output(plot) as tmp:
            identification.plot(found, u, y, tmp, output, _units(exp).get(output, ""))
    if json_out:
        print(json.dumps(report, indent=2))
        return
    print(f"ARX({na}, {nb}, nk={nk}) {input_} -> {output} at {1 / dt:g} S/s: fit {found.fit_pct:.2f} % on the held-out half")
    for f, z in zip(found.resonances_hz, found.damping):
        print(f"  resonance {f:9.3f} Hz  damping {z:.5f}")
    if targets:
        pid = report["pid"]
        print(f"  PD on the model (eq. 2): kp = {pid['kp']:g}, kd = {pid['kd']:g}: least damping of the "
              f"target modes {pid['min_damping']:.4f}")
    if design:
        made = report["design"]
        print(f"  LQG (rho = {made['rho']:.4g}) -> {controller}: on the ARX model gain margin "
              f"{made['arx']['gain_margin_db']:.1f} dB, phase margin {made['arx']['phase_margin_deg']:.1f} deg")
        for f, z in zip(made["arx"]["modes_hz"], made["arx"]["damping"]):
            print(f"  closed loop {f:9.3f} Hz  damping {z:.5f}")

# ---- LTI models -------------------------------------------------------------------------
def _names(option: str, value: str) -> list[str]:
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        fail(f"{option}: give comma-separated names")
    return names


@app.command()
def lti(path: ScenarioArg,
        inputs: Annotated[str, typer.Option("--inputs", help="Actuators, comma-separated.")],
        outputs: Annotated[str, typer.Option("--outputs", help="Sensor channels, comma-separated.")],
        order: Annotated[Optional[int], typer.Option("--order", min=1, help="Balanced truncation to N states.")] = None,
        rate: Annotated[Optional[float], typer.Option("--rate", help="Discretise (ZOH) at this rate [Hz].")] = None,
        state: Annotated[Optional[list[str]], typer.Option(
            "--state", help="Operating point: JOINT=displacement from qpos0 [rad or m].")] = None,
        json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
        plot: Annotated[Optional[Path], typer.Option("--plot", help="Write a Bode plot (PNG).")] = None,
        set_: SetOpt = None) -> None:
    """The rig linearised between actuators and sensor channels: poles, damping, DC gain."""
    from flexlink import lti as lti_mod

    point = {}
    for item in state or []:
        joint, _, value = item.partition("=")
        try:
            point[joint.strip()] = float(value)
        except ValueError:
            fail(f"--state {item}: expected JOINT=value")
    checked_output("--plot", plot, FIGURE)
    names = _names("--inputs", inputs), _names("--outputs", outputs)
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        fail(f"--rate {rate:g}: must be a finite number > 0 [Hz]")
    exp = _experiment(path, set_)
    try:
        plant = lti_mod.model(exp, *names, point or None, order, rate)
    except lti_mod.LinearizationError as exc:
        fail(f"{path}: {exc}")
    report = {"scenario": exp.scenario.name, **lti_mod.summary(plant)}
    if plot is not None:
        with atomic_output(plot) as tmp:
            lti_mod.bode_figure(plant, units=_units(exp)).savefig(tmp, format="png", dpi=120)
    if json_out:
        print(json.dumps(report, indent=2))
    else:
        console = Console()
        console.print(f"[bold]{report['scenario']}[/]: {', '.join(report['inputs'])} -> "
                      f"{', '.join(report['outputs'])}, {report['states']} states"
                      + (f", discrete at {report['rate']:g} Hz" if "rate" in report else ""))
        table = Table(title="poles")
        for col in ("Hz", "damping"):
            table.add_column(col, justify="right")
        for f, z in zip(report["poles_hz"], report["damping"]):
            table.add_row(f"{f:.5g}", f"{z:.4g}")
        console.print(table)
        gains = Table(title="DC gain (output <- input)")
        gains.add_column("output")
        for name in report["inputs"]:
            gains.add_column(name, justify="right")
        for name, row in zip(report["outputs"], report["dc_gain"]):
            gains.add_row(name, *[v if isinstance(v, str) else f"{v:.5g}" for v in row])
        console.print(gains)
    if plot is not None:
        print(f"wrote {plot}", file=sys.stderr if json_out else sys.stdout)


@app.command("env")
def env_(path: ScenarioArg,
         describe: Annotated[bool, typer.Option("--describe", help="Print the specs, bounds, rate and reward.")] = False,
         json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
         actions: Annotated[Optional[str], typer.Option("--actions", help="Actuators, comma-separated.")] = None,
         observations: Annotated[Optional[str], typer.Option("--observations", help="Channels, comma-separated.")] = None,
         rate: Annotated[Optional[float], typer.Option("--rate", help="Steps per second [Hz].")] = None,
         duration: Annotated[Optional[float], typer.Option("--duration", help="Episode length [s].")] = None,
         set_: SetOpt = None) -> None:
    """The scenario as a learning environment (flexlink.env.make): with --describe what it is;
    without, one episode under zero actions (the scenario's own controllers alone), its return
    and speed."""
    from flexlink import env as env_mod

    words = {": actions[": ": --actions[", ": observations[": ": --observations[", ": rate: ": ": --rate: ",
             ": duration: ": ": --duration: "}
    e = _checked(path, lambda: env_mod.make(
        path, actions and _names("--actions", actions), observations and _names("--observations", observations),
        rate=rate, duration=duration, overrides=set_ or []), words)
    if not describe:
        e.reset()
        wall, total = time.perf_counter(), 0.0
        while not e.done:
            total += e.act([0.0] * len(e.actions))
        wall = time.perf_counter() - wall
        report = {"scenario": str(path), "steps": e.steps, "return": total, "steps_per_s": e.steps / wall}
        print(json.dumps(report, indent=2) if json_out else
              f"{path}: {e.steps} steps under zero actions, return {total:.6g}, {e.steps / wall:.0f} steps/s")
        return
    report = e.describe()
    if json_out:
        print(json.dumps(report, indent=2))
        return
    console = Console()
    console.print(f"[bold]{report['scenario']}[/]: {report['rate']:g} Hz ({report['ticks']} steps of "
                  f"dt = {report['dt']:g} s), episodes of {report['duration']:g} s = {report['steps']} steps, "
                  f"seed {report['seed']}; defaults: {', '.join(report['defaults']) or 'none'}")
    for title in ("actions", "observations"):
        table = Table(title=title)
        for col in ("name", "instrument", "min", "max"):
            table.add_column(col, justify="left" if col in ("name", "instrument") else "right")
        for row in report[title]:
            table.add_row(row["name"], row["kind"], *("unbounded" if v is None else f"{v:g}" for v in (row["min"], row["max"])))
        console.print(table)
    terms = [f"{t['weight']:g} x {t['term']}" + (f"({t['channel']})" if t["channel"] else "") for t in report["reward"]]
    console.print(f"reward per step, at its end: -({' + '.join(terms)})" if terms else "reward: 0")


# ---- sweeps -------------------------------------------------------------------------------
@app.command()
def sweep(path: Annotated[Path, typer.Argument(help="Sweep TOML file (or, with --plot, a results .parquet).")],
          output: Annotated[Optional[Path], typer.Option(
              "--output", "-o", help="Results table (default: SWEEP.parquet here); with --plot the figure.")] = None,
          workers: Annotated[Optional[int], typer.Option("--workers", min=1, help="Worker processes (default: the CPUs).")] = None,
          dask: Annotated[Optional[str], typer.Option(
              "--dask", help="Run on dask.distributed: 'local' (a LocalCluster) or a scheduler address.")] = None,
          retry_failed: Annotated[bool, typer.Option("--retry-failed", help="Rerun the rows that failed.")] = False,
          plot: Annotated[Optional[str], typer.Option("--plot", help="Plot METRIC:PARAM from the results table.")] = None,
          by: Annotated[Optional[str], typer.Option("--by", help="With --plot: one line per value of this column.")] = None,
          force: Annotated[bool, typer.Option(
              "--force", help="Run even if the estimated wall time is beyond the limit (1 h).")] = False) -> None:
    """Run a parameter sweep of a scenario into a Parquet table (resumable), or plot one. The
    number of runs and the estimated wall time are printed first; rows are written as they finish.
    Exit status: 0 done, 2 bad input, 130/143 interrupted (the finished rows are kept)."""
    from flexlink import budget
    from flexlink import sweep as sweep_mod

    with _failing_on(ScenarioError), _failing_on(OSError):
        if plot is not None:
            _plot_sweep(sweep_mod, path, plot, by, output)
            return
        if by is not None:
            fail("--by: goes with --plot")
        spec = sweep_mod.load(path)
        out = output or Path(f"{path.stem}.parquet")
        checked_output("-o", out, (".parquet",))
        sweep_mod.check(spec)
        n = workers or os.cpu_count() or 1
        wall = spec.estimate_s(n)
        shape = f" ({spec.shape()})" if " x " in spec.shape() else ""
        size = f"{spec.size} runs{shape}, about {budget.wall_text(wall)} on {n} workers here"
        if wall > sweep_mod.WALL_LIMIT_S and not force:
            fail(f"{path}: {size}: beyond the limit of {budget.wall_text(sweep_mod.WALL_LIMIT_S)}; give --force to run it")
        print(f"{size}{' (rows already in the table are kept)' if out.exists() else ''}", flush=True)
        done = 0
        try:
            with _sweep_progress() as (on_start, on_row):
                def counted(row):
                    nonlocal done
                    done += 1
                    if on_row is not None:
                        on_row(row)

                outcome = sweep_mod.run_sweep(spec, out, sweep_mod.backend_for(workers, dask), retry_failed,
                                              on_start, counted)
        except Interrupted as stop:
            if out.exists():
                import pyarrow.parquet as pq

                held = pq.ParquetFile(out).metadata.num_rows
                stop.kept = f"{out} holds {held} finished runs ({done} of them run now); run again to complete it"
            raise
    print(f"{outcome.done} runs done, {outcome.reused} already in the table, {outcome.failed} failed"
          + (f", {outcome.dropped} rows of other points or code versions dropped" if outcome.dropped else "")
          + f"; wrote {out}")
    for metric in outcome.empty:
        print(f"flexlink: warning: {path}: metrics: no successful run has a value for {metric!r}", file=sys.stderr)


def _plot_sweep(sweep_mod, path: Path, plot: str, by: str | None, output: Path | None) -> None:
    if output is None:
        fail("--plot: give the figure with -o FIG.png")
    checked_output("-o", output, FIGURES)
    metric, sep, param = plot.rpartition(":")
    if not sep or not metric or not param:
        fail(f"--plot {plot}: expected METRIC:PARAM")
    table = path if path.suffix == ".parquet" else Path(f"{path.stem}.parquet")
    if not table.is_file():
        fail(f"{table}: no results table (run the sweep first)")
    try:
        sweep_mod.plot(sweep_mod.read_table(table), metric, param, by, output, title=table.stem,
                       units=sweep_mod.table_units(table))
    except sweep_mod.SweepError as exc:  # plot's arguments as the options that give them
        fail(in_option_words(str(exc), {}, {"metric": "--plot", "param": "--plot", "by": "--by"}))
    print(f"wrote {output}")


@contextmanager
def _sweep_progress():
    """(on_start, on_row) callbacks driving a rich progress bar of the runs on a terminal."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    console = Console(stderr=True)
    if not console.is_terminal:
        yield None, None
        return
    with Progress(TextColumn("runs"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[failed]} failed"),
                  TimeRemainingColumn(), console=console, transient=True) as bar:
        task = bar.add_task("sweep", total=None, failed=0)
        failed = 0

        def on_row(row):
            nonlocal failed
            failed += row["status"] != "ok"
            bar.update(task, advance=1, failed=failed)

        yield (lambda n: bar.update(task, total=n)), on_row


# ---- reproductions ----------------------------------------------------------------------------
@app.command("compare")
def compare_(paths: Annotated[list[Path], typer.Argument(help="Reproduction TOML files (reproductions/*.toml).")],
             json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
             save: Annotated[Optional[Path], typer.Option(
                 "--save", help="Folder for each run's recording (<run>.rrd) and the comparison (<name>.json).")] = None,
             plot: Annotated[Optional[Path], typer.Option(
                 "--plot", help="Draw the runs side by side into FILE.png (one file).")] = None,
             sensitivity: Annotated[bool, typer.Option(
                 "--sensitivity", help="Rerun each row's assumed inputs at their low and high factors (x0.5, x2).")] = False,
             strict: Annotated[bool, typer.Option("--strict", help="Exit 1 if a row fails.")] = False) -> None:
    """Rerun a paper's experiments and print simulated vs paper, with tolerances, roles and sources."""
    from flexlink import compare, reproduction

    if plot is not None and len(paths) > 1:
        fail("--plot: one reproduction file at a time")
    checked_output("--plot", plot, FIGURE)
    loaded = [_checked(path, lambda path=path: reproduction.load(path)) for path in paths]
    if save is not None:  # each run's recording and each comparison go into --save
        distinct_outputs([
            (f"--save (the {what} of {path})", save / name) for path, one in zip(paths, loaded)
            for what, name in [("comparison", f"{one.reproduction.name}.json"),
                               *((f"run {run}", f"{run}.rrd") for run in one.reproduction.runs)]])
        if save.exists() and not save.is_dir():
            fail(f"--save {save}: not a folder")
        with _failing_on(OSError):
            save.mkdir(parents=True, exist_ok=True)
            files.check_writable(save / "comparison.json")
    for path, one in zip(paths, loaded):  # every file checked before the first run
        _checked(path, lambda: compare.check(one))
    reports, failed = [], 0
    started = time.time()
    for path, one in zip(paths, loaded):
        try:
            result = _checked(path, lambda: compare.compare(one, save, sensitivity=sensitivity, checked=True))
        except Interrupted as stop:  # the runs under way were stopped, none started after the signal
            stop.kept = _kept_recordings(save, loaded, started)
            raise
        report = result.to_json()
        if plot is not None:
            with atomic_output(plot) as tmp:
                _checked(path, lambda: compare.plot(one, result, tmp))
        if save is not None:
            write_atomic(save / f"{result.reproduction}.json", json.dumps(report, indent=2, allow_nan=False) + "\n")
        if not json_out:
            _print_comparison(report)
        reports.append(report)
        failed += result.failed
    if json_out:
        print(json.dumps(reports[0] if len(reports) == 1 else {"reproductions": reports}, indent=2, allow_nan=False))
    if strict and failed:
        raise typer.Exit(1)


def _kept_recordings(save: Path | None, loaded, since: float) -> str | None:
    """What an interrupted ``compare --save`` leaves: the recordings its runs finished."""
    if save is None:
        return None
    names = [f"{name}.rrd" for one in loaded for name in one.reproduction.runs]
    kept = [n for n in names if (save / n).is_file() and (save / n).stat().st_mtime >= since]
    return (f"kept the recordings of the finished runs in {save}: {', '.join(kept)}; no comparison written"
            if kept else None)


def _print_comparison(report: dict) -> None:
    from flexlink import report_text

    console = _table_console(200)
    table = Table(title=f"{report['reproduction']}: {report_text.counts(report)}")
    for col in ("id", "role", "run", "metric", "simulated", "paper", "tolerance", "pass", "source"):
        table.add_column(col, justify="right" if col in ("simulated", "paper") else "left", overflow="fold")
    for row in report["rows"]:
        table.add_row(row["id"] or "", row["role"], row["run"] or "", row["metric"],
                      report_text.order_or_value(row["simulated"]), report_text.order_or_value(row["paper"]),
                      report_text.gate(row),
                      {True: "pass", False: "FAIL", None: "-"}[row["pass"]], row["source"])
    console.print(table)
    for row in report["rows"]:
        for s in row.get("sensitivity", []):
            print(f"sensitivity: {row['id'] or row['metric']}: {s['input']} x{s['low']:g} -> "
                  f"{report_text.order_or_value(s['at_low'])}, x{s['high']:g} -> {report_text.order_or_value(s['at_high'])} "
                  f"(nominal {report_text.order_or_value(row['simulated'])})")
    for note in report["paper_notes"]:
        print(f"paper note: {note['where']}: {note['note']} -> {note['action']}")
    for note in report["notes"]:
        print(f"note: {note}")


@app.command("report")
def report_(paths: Annotated[list[Path], typer.Argument(
                help="Reproduction TOML files (run here), comparisons saved as JSON (compare --save), or folders of TOML files.")],
            out: Annotated[Path, typer.Option("-o", "--out", help="Folder for index.html and its PNGs.")],
            sensitivity: Annotated[bool, typer.Option(
                "--sensitivity", help="Also the sensitivity ranges of the rows' assumed inputs (reruns).")] = False) -> None:
    """One static HTML page of reproductions: tables with roles and pass counts, the runs side by
    side, the papers' own inconsistencies, sensitivity ranges. Opens from disk; no server."""
    from flexlink import report, reproduction

    files_ = [p for path in paths for p in (sorted(path.glob("*.toml")) if path.is_dir() else [path])]
    if not files_:
        fail(f"{', '.join(map(str, paths))}: no reproduction files")
    items = [p if p.suffix == ".json" else _checked(p, lambda p=p: reproduction.load(p)) for p in files_]
    if out.exists() and not out.is_dir():
        fail(f"-o {out}: not a folder")
    page = _checked(out, lambda: report.write(items, out, sensitivity=sensitivity))
    print(page)


# ---- a controller outside the process ---------------------------------------------------------
@app.command()
def serve(path: ScenarioArg,
          port: Annotated[int, typer.Option("--port", min=0, max=65535, help="TCP port (0: one the OS picks).")] = 0,
          host: Annotated[str, typer.Option("--host", help="Address to listen on (another than 127.0.0.1 opens it "
                                                           "to the network).")] = "127.0.0.1",
          replace: Annotated[Optional[list[str]], typer.Option(
              "--replace", help="A scenario controller the client stands in for (repeatable).")] = None,
          clock: Annotated[Optional[str], typer.Option(
              "--clock", help="Served clock: a controller or a rate in Hz (default: the replaced controller's rate, "
                              "else simulation.record_rate).")] = None,
          realtime: Annotated[bool, typer.Option(
              "--realtime", help="Pace simulated time to the wall clock; a late command is held and counted.")] = False,
          observe: Annotated[Optional[list[str]], typer.Option(
              "--observe", help="Also send this controller bus port, <controller>.<port> (repeatable).")] = None,
          timeout: Annotated[float, typer.Option(
              "--timeout", min=0.001, help="Seconds to wait for the client: to connect, and for each command in lockstep.")] = 30.0,
          save: SaveOpt = None, spawn: SpawnOpt = False, connect: ConnectOpt = None,
          duration: DurationOpt = None, metrics_out: MetricsOpt = None, set_: SetOpt = None) -> None:
    """Serve a scenario to one controller outside the process over TCP (docs/protocol.md): at
    every served instant the observation goes out and the client's command comes back (lockstep:
    simulated time waits for it). Outputs as ``flexlink run``'s; a run the client ends early is
    written up to then and marked incomplete. Exit status: 0 done, 2 bad input, 3 the simulation
    diverged, 4 the client failed (a bad frame, a value out of range, silence, a disconnect)."""
    from flexlink import metrics, remote
    from flexlink import scenario as scenario_mod
    from flexlink.divergence import DivergenceError
    from flexlink.runner import RunRecord

    for option, value in (("--duration", duration), ("--timeout", timeout)):
        if value is not None and not (math.isfinite(value) and value > 0):
            fail(f"{option} {value:g}: must be a finite number > 0")
    for option, out, suffix in (("--save", save, ".rrd"), ("--metrics", metrics_out, ".json")):
        if out is not None and out.suffix != suffix:
            fail(f"{option} {out}: give a {suffix} file")
    scenario = _checked(path, lambda: scenario_mod.load(path, set_))
    exp, standing = _checked(path, lambda: remote.experiment(scenario, replace or [], clock), SERVE_WORDS)
    misspelt = metrics.paper_problems(exp)
    if misspelt:
        fail("\n".join(misspelt))
    duration = scenario.simulation.duration if duration is None else duration
    try:
        server = _checked(path, lambda: remote.Server(exp, standing, observe=observe or [], host=host, port=port,
                                                      realtime=realtime, timeout=timeout), SERVE_WORDS)
    except OSError as exc:
        fail(f"--host {host} --port {port}: cannot listen: {exc.strerror or exc}")
    print(f"serving {path} on {server.host}:{server.port} at {server.rate:g} Hz"
          f"{' paced to the wall clock' if realtime else ' in lockstep'}: waiting for a client", flush=True)
    with _run_outputs(save, spawn, connect, metrics_out, duration) as outputs:
        with outputs.watch(exp) as watcher:
            try:
                outcome = server.serve(duration, accept_timeout=timeout, on_sample=watcher.on_sample,
                                       on_series=watcher.on_series)
            except DivergenceError as exc:
                fail(str(exc), 3)
            except remote.ClientError as exc:
                fail(f"{path}: {exc}", 4)
            result = exp.result()
            values = metrics.evaluate(exp, result)
            values["serve.instants"] = float(outcome.instants)
            values["serve.missed_deadlines"] = float(outcome.missed)
            if not outcome.complete:
                watcher.note(f"incomplete: {outcome.message}")
            watcher.finish(result, values)
        record = RunRecord(str(path), list(set_ or []), "ok" if outcome.complete else "incomplete",
                           scenario=scenario.name, duration=duration if outcome.complete else exp.time, seed=scenario.simulation.seed,
                           metrics=values, paper=scenario.paper, result=result,
                           warnings=metrics.resolution_warnings(exp, duration))
        report = {**record.report(), "serve": remote.summary(server, outcome, duration)}
        outputs.write_metrics(report)
    _report_run(path, record, outputs)
    late = report["serve"]["lateness_s"]
    print(f"served {outcome.instants} instants, {outcome.missed} missed deadlines"
          + (f"; lateness against the wall clock median {late['median'] * 1e3:.3g} ms, p99 {late['p99'] * 1e3:.3g} ms"
             if late else ""))
    if not outcome.complete:
        fail(f"{path}: {outcome.message}; the outputs hold the run up to then, marked incomplete", 4)


@app.command()
def calibrate(path: ScenarioArg,
              target: Annotated[Path, typer.Argument(help="Target TOML file: the measured data and the free parameters.")],
              output: Annotated[Path, typer.Option("--output", "-o", help="Calibrated scenario (an overlay of SCENARIO) to write.")],
              json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
              plot: Annotated[Optional[Path], typer.Option("--plot", help="Draw data and model into FIT.png.")] = None) -> None:
    """Fit physical parameters of a scenario to measured modes (bounded least squares on the
    model's modes) and write the calibrated rig with the fit's record in its comments."""
    from flexlink import calibration

    distinct_outputs({"-o": output, "--plot": plot})
    fit = _checked(target, lambda: calibration.calibrate(path, target))
    text = calibration.overlay(fit, path, target, output, output.stem)
    if plot is not None:
        with atomic_output(plot) as tmp:
            calibration.plot(fit, tmp)
    write_atomic(output, text)
    if json_out:
        print(json.dumps(fit.summary(), indent=2, allow_nan=False))
        return
    print("\n".join(line.removeprefix("# ").removeprefix("#") for line in text.splitlines() if line.startswith("#")))
    print(f"wrote {output}")


class Interrupted(SystemExit):
    """SIGTERM or SIGINT (``_interrupted``), unwinding the command: the outputs' temporaries are
    removed and runs under way stopped on the way; a command that keeps something written says
    what in ``kept``."""

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum, self.kept = signum, None


def _interrupted(signum, frame) -> None:
    """The first SIGTERM or SIGINT: unwind (``Interrupted``); later ones are ignored so that the
    unwinding (stopping workers, removing temporaries) finishes."""
    for other in (signal.SIGTERM, signal.SIGINT):
        signal.signal(other, signal.SIG_IGN)
    raise Interrupted(signum)


def main() -> None:
    """The command line, with SIGTERM and SIGINT unwinding it: exit 128 + the signal's number
    and one line saying what was kept."""
    # the command line never renders through MuJoCo's OpenGL (rerun draws): skip loading GLFW
    # when mujoco is imported (0.1 s of every start-up); a user's MUJOCO_GL is kept
    os.environ.setdefault("MUJOCO_GL", "disable")
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, _interrupted)
    try:
        app()
    except BaseException as exc:
        stop = _interruption(exc)
        if stop is None:
            raise
        print(f"flexlink: interrupted by {signal.Signals(stop.signum).name}: "
              f"{stop.kept or 'nothing written under the requested names'}", file=sys.stderr)
        sys.exit(stop.code)


def _interruption(exc: BaseException | None) -> Interrupted | None:
    """The ``Interrupted`` that ``exc`` is or comes from: a library may turn the signal's
    exception into one of its own (an extension module checking for signals)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, Interrupted):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


if __name__ == "__main__":
    main()
