"""Front end: the ``flexlink`` command line."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from flexlink import scenario as scenario_mod
from flexlink.scenario import ScenarioError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="flexlink: flexible-link manipulator testbed on MuJoCo.")

ScenarioArg = Annotated[Path, typer.Argument(help="Scenario TOML file.")]
SetOpt = Annotated[Optional[list[str]], typer.Option("--set", help="Override a scenario key: key.path=value.")]


def fail(message: str) -> None:
    """Print a one-line error and exit non-zero."""
    print(f"flexlink: error: {message}", file=sys.stderr)
    raise typer.Exit(2)


def _build(path: Path, overrides: list[str] | None):
    from flexlink import rig

    try:
        scenario = scenario_mod.load(path, overrides)
        return rig.build(scenario)
    except ScenarioError as exc:
        fail(str(exc))
    except ValueError as exc:
        fail(f"{path}: {exc}")


@app.command()
def modes(path: ScenarioArg, json_out: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
          n: Annotated[Optional[int], typer.Option("--modes", "-n", min=1, help="Modes per link.")] = None,
          set_: SetOpt = None) -> None:
    """Model vs analytic bending frequencies and realised damping of every link."""
    from flexlink.analysis import modes_report

    report = modes_report(_build(path, set_), n)
    if json_out:
        print(json.dumps(report, indent=2))
        return
    console = Console()
    console.print(f"[bold]{report['scenario']}[/]  dt = {report['timestep']:g} s, integrator {report['integrator']}")
    for name, row in report["links"].items():
        table = Table(title=f"link {name}: {row['discretization']}, {row['elements']} elements")
        for col in ("mode", "model Hz", "analytic Hz", "error %", "zeta model", "zeta requested"):
            table.add_column(col, justify="right")
        req = row["requested_damping_ratio"]
        for i, (fm, fa, err, z) in enumerate(zip(row["model_hz"], row["analytic_hz"], row["error_pct"], row["damping_ratio"])):
            table.add_row(str(i + 1), f"{fm:.4f}", f"{fa:.4f}", f"{err:+.3f}", f"{z:.5f}",
                          f"{req[i]:.5f}" if i < len(req) else "-")
        console.print(table)


@app.command()
def export(path: ScenarioArg,
           output: Annotated[Path, typer.Option("--output", "-o", help="MJCF file to write.")],
           set_: SetOpt = None) -> None:
    """Write the complete MJCF of a scenario; it loads in stock MuJoCo."""
    xml = _build(path, set_).to_xml()
    write_atomic(output, xml)
    print(f"wrote {output}")


def write_atomic(path: Path, text: str) -> None:
    """Write through a temporary file in the same folder so a failure leaves no partial file."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        fail(f"{path}: output folder does not exist")
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        fail(f"{path}: cannot write: {exc.strerror}")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        fail(f"{path}: cannot write: {exc.strerror}")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
