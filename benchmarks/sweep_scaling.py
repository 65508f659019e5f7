"""Throughput of ``flexlink sweep`` with 1 and 2 workers, and the sweep machinery's cost per run.

The sweep: 1 s runs of scenarios/seed004_single_link_pd_chain.toml (Mohamed 2005's rig under its
1 kHz hub PD, 45 deg step), the PD's K_p over ``--runs`` values (distinct runs, the same work),
into a fresh table, on the process pool and on a Dask LocalCluster with 1 and 2 workers.

* Throughput, steady: rows per second between the first row of the last worker to finish its
  first run and the last row, (n - w) / (t_n - t_w) for w workers, so the start of the workers
  and their first (warm-up) runs are left out; and the whole sweep's n / T with them.
* Overhead per run: the steady time per row of one worker against the mean ``wall_s`` of the
  same rows (``run_one`` timed inside the worker): dispatch, pickling, the table rewritten
  after each row and the progress callback; and against ``run_one`` called in this process.
* Rig reuse: the same sweep (it changes only a controller gain) on one worker of the process
  pool with every row building its rig (``local_pool(1, reuse=False)``, as before issue 19)
  and with the worker's rig reused (``sweep.execute``), ``--repeat`` times interleaved, best
  steady rows per second of each; ``--reuse-only`` stops there.

    python benchmarks/sweep_scaling.py [--runs 8] [--duration 1.0] [--repeat 2] [--reuse-only]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from flexlink import sweep
from flexlink.runner import run_one

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "seed004_single_link_pd_chain.toml"


def sweep_file(folder: Path, runs: int, duration: float) -> sweep.Sweep:
    path = folder / "bench.toml"
    path.write_text(f"""
scenario = "{SCENARIO}"
duration = {duration}
metrics = ["step.hub_pd.settling_time", "vibration.tip_accel.y.rms"]
[parameters]
"controllers.hub_pd.kp" = {{ start = 1.9, stop = 2.1, num = {runs} }}
""")
    return sweep.load(path)


def timed(s: sweep.Sweep, backend, out: Path) -> tuple[float, np.ndarray, np.ndarray]:
    """(whole wall time, arrival time of each row from the start, the rows' wall_s)."""
    out.unlink(missing_ok=True)
    arrivals, walls = [], []
    start = time.perf_counter()

    def on_row(row):
        arrivals.append(time.perf_counter() - start)
        walls.append(row["wall_s"])

    outcome = sweep.run_sweep(s, out, backend, on_row=on_row)
    wall = time.perf_counter() - start
    assert outcome.done == len(s.runs) and outcome.failed == 0, outcome
    return wall, np.array(arrivals), np.array(walls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--repeat", type=int, default=2, help="Interleaved repetitions of the rig-reuse comparison.")
    parser.add_argument("--reuse-only", action="store_true", help="Only the rig-reuse comparison.")
    args = parser.parse_args()
    n = args.runs
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        s = sweep_file(folder, n, args.duration)
        best: dict[bool, float] = {False: 0.0, True: 0.0}
        for _ in range(args.repeat):
            for reuse in (False, True):
                _, t, _ = timed(s, sweep.local_pool(1, reuse=reuse), folder / "r.parquet")
                best[reuse] = max(best[reuse], (n - 1) / (t[-1] - t[0]))
        print(f"rig reuse, 1 worker, {n} rows of a controller-gain sweep ({args.duration:g} s runs): steady "
              f"{best[False]:.3f} rows/s building every rig, {best[True]:.3f} rows/s reusing it "
              f"(x{best[True] / best[False]:.2f}; best of {args.repeat} interleaved)")
        if args.reuse_only:
            return
        run_one(s.runs[0].path, s.runs[0].overrides, s.runs[0].duration)  # warm-up
        start = time.perf_counter()
        for r in s.runs:
            assert run_one(r.path, r.overrides, r.duration).ok
        direct = (time.perf_counter() - start) / n
        print(f"run_one in this process: {direct:.3f} s per {args.duration:g} s run (mean of {n})")
        for name, make in (("process pool", sweep.local_pool), ("dask LocalCluster", lambda w: sweep.dask_cluster("local", w))):
            steady, whole = {}, {}
            for w in (1, 2):
                wall, t, walls = timed(s, make(w), folder / "t.parquet")
                steady[w] = (n - w) / (t[-1] - t[w - 1])
                whole[w] = n / wall
                if w == 1:
                    per_row = (t[-1] - t[0]) / (n - 1)
                    inside = float(np.mean(walls[1:]))
            print(f"{name}: {n} runs; steady {steady[1]:.3f} / {steady[2]:.3f} runs/s with 1 / 2 workers "
                  f"(x{steady[2] / steady[1]:.2f}), whole sweep {whole[1]:.3f} / {whole[2]:.3f} runs/s "
                  f"(x{whole[2] / whole[1]:.2f}); 1 worker: {per_row:.3f} s per row against run_one "
                  f"{inside:.3f} s inside the worker ({100 * (per_row / inside - 1):+.1f} %) and "
                  f"{direct:.3f} s here ({100 * (per_row / direct - 1):+.1f} %)")


if __name__ == "__main__":
    main()
