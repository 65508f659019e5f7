"""What a user waits for before flexlink does anything: wall time of fresh processes.

Each case is run ``--repeat`` times as a new process (the median wall time is reported), cases
interleaved so that load on the machine hits them alike; the ratio to ``python -c "import
mujoco"`` in the same run is the figure to compare across machines (issue 19 goal 2: on a quiet
machine ``--version`` and a one-line bad-input error <= 0.3 s, the 1 s seed-004 PD run <= 1.5 s).

* ``python -c pass`` and ``import mujoco``: the interpreter, and the floor every run pays.
* ``flexlink --version``.
* a missing scenario file, and a scenario with an unknown key (each a one-line error, exit 2).
* ``flexlink run scenarios/seed004_single_link_pd_chain.toml --duration 1 --metrics <tmp>``:
  the seed-004 hub PD experiment, 1 s, everything included (start-up, build, run, metrics).

With ``--against DIR`` (a source tree of another commit holding ``flexlink/`` and ``models/``,
e.g. ``git archive 636fa8f flexlink models | tar -x -C DIR``) every flexlink case also runs
there (its ``flexlink`` imported from DIR, the same interpreter and packages), interleaved, as
``... @DIR``.

    python benchmarks/startup.py [--repeat 5] [--json] [--against DIR]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "seed004_single_link_pd_chain.toml"
# what the console script runs; as a module, so that the working folder picks the source tree
FLEXLINK = [sys.executable, "-m", "flexlink.cli"]


def cases(folder: Path) -> dict[str, tuple[list[str], int]]:
    """Name -> (command, expected exit status)."""
    bad = folder / "bad_key.toml"
    bad.write_text(SCENARIO.read_text().replace("[simulation]\n", "[simulation]\nduraton = 1.0\n", 1))
    return {
        "python -c pass": ([sys.executable, "-c", "pass"], 0),
        "import mujoco": ([sys.executable, "-c", "import mujoco"], 0),
        "flexlink --version": ([*FLEXLINK, "--version"], 0),
        "run: missing file": ([*FLEXLINK, "run", str(folder / "nonexistent.toml")], 2),
        "run: unknown key": ([*FLEXLINK, "run", str(bad)], 2),
        "run seed-004 PD, 1 s": ([*FLEXLINK, "run", str(SCENARIO), "--duration", "1",
                                  "--metrics", str(folder / "m.json")], 0),
    }


def wall(command: list[str], expected: int, cwd: Path = ROOT) -> float:
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, cwd=cwd)
    elapsed = time.perf_counter() - start
    if done.returncode != expected:
        raise SystemExit(f"{' '.join(command)}: exit {done.returncode}, expected {expected}\n{done.stderr}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="Fresh processes per case (median).")
    parser.add_argument("--json", action="store_true", help="Print JSON.")
    parser.add_argument("--against", type=Path, help="Source tree of another commit, timed beside this one.")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        todo = {name: (command, expected, ROOT) for name, (command, expected) in cases(Path(tmp)).items()}
        if args.against is not None:
            todo |= {f"{name} @{args.against.name}": (command, expected, args.against.resolve())
                     for name, (command, expected, _) in list(todo.items()) if command[:2] == FLEXLINK[:2]}
        times: dict[str, list[float]] = {name: [] for name in todo}
        for name, (command, expected, cwd) in todo.items():  # warm the file cache, untimed
            wall(command, expected, cwd)
        for _ in range(args.repeat):
            for name, (command, expected, cwd) in todo.items():
                times[name].append(wall(command, expected, cwd))
    median = {name: statistics.median(t) for name, t in times.items()}
    floor = median["import mujoco"]
    if args.json:
        print(json.dumps({"repeat": args.repeat, "median_s": median,
                          "ratio_to_import_mujoco": {k: v / floor for k, v in median.items()}}))
        return
    width = max(map(len, times))
    print(f"{'case':{width}s} {'median s':>9s} {'min s':>7s} {'/ import mujoco':>16s}   ({args.repeat} fresh processes)")
    for name, t in times.items():
        print(f"{name:{width}s} {median[name]:9.3f} {min(t):7.3f} {median[name] / floor:16.2f}")


if __name__ == "__main__":
    main()
