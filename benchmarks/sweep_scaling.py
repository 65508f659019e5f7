"""Throughput of ``flexlink sweep`` with 1 and 2 workers, and the sweep machinery's cost per run.

The sweep: 1 s runs of scenarios/seed004_single_link_pd_chain.toml (the seed-004 rig under its
1 kHz hub PD, 45 deg step), the PD's K_p over ``--runs`` values (distinct runs, the same work).
For the process pool and a Dask LocalCluster it times the whole sweep (start of the workers
included) into a fresh table with 1 and 2 workers: the ratio of throughputs is the scaling.
The cost per run of the machinery (dispatch, pickling, the table rewritten after each row) is
the marginal wall time per run of a 1-worker sweep, (T(n) - T(n/2)) / (n/2), which cancels the
one-time start of the workers, against ``run_one`` of the same points called in this process.

    python benchmarks/sweep_scaling.py [--runs 8] [--duration 1.0]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from flexlink import sweep
from flexlink.runner import run_one

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "seed004_single_link_pd_chain.toml"


def sweep_file(folder: Path, runs: int, duration: float) -> sweep.Sweep:
    path = folder / f"bench_{runs}.toml"
    path.write_text(f"""
scenario = "{SCENARIO}"
duration = {duration}
metrics = ["step.hub_pd.settling_time", "vibration.tip_accel.y.rms"]
[parameters]
"controllers.hub_pd.kp" = {{ start = 1.9, stop = 2.1, num = {runs} }}
""")
    return sweep.load(path)


def timed(s: sweep.Sweep, backend, out: Path) -> float:
    out.unlink(missing_ok=True)
    start = time.perf_counter()
    outcome = sweep.run_sweep(s, out, backend)
    wall = time.perf_counter() - start
    assert outcome.done == len(s.runs) and outcome.failed == 0, outcome
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--duration", type=float, default=1.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        full, half = sweep_file(folder, args.runs, args.duration), sweep_file(folder, args.runs // 2, args.duration)
        start = time.perf_counter()
        for r in full.runs:
            assert run_one(r.path, r.overrides, r.duration).status == "ok"
        direct = (time.perf_counter() - start) / len(full.runs)
        print(f"run_one in process: {direct:.3f} s per {args.duration:g} s run ({len(full.runs)} runs)")
        for name, make in (("process pool", sweep.local_pool), ("dask LocalCluster", lambda n: sweep.dask_cluster("local", n))):
            t1 = timed(full, make(1), folder / "t.parquet")
            t2 = timed(full, make(2), folder / "t.parquet")
            th = timed(half, make(1), folder / "t.parquet")
            marginal = (t1 - th) / (len(full.runs) - len(half.runs))
            print(f"{name}: {len(full.runs)} runs in {t1:.2f} s (1 worker), {t2:.2f} s (2 workers): "
                  f"throughput x{t1 / t2:.2f}; {len(half.runs)} runs in {th:.2f} s (1 worker): "
                  f"{marginal:.3f} s per run, overhead {100 * (marginal / direct - 1):+.1f} % of run_one")


if __name__ == "__main__":
    main()
