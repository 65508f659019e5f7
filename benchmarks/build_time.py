"""Build time of an experiment (issue 19 goal 3): ``flexlink.assembly.assemble`` of the
seed-004 PD scenario (rig, instruments, controllers) in a fresh process with an empty derived-
numerics cache (cold), in a fresh process with the cache filled (warm), and built again in the
same process; scenario loading (plugin imports) is timed apart. Each in its own subprocess,
``--repeat`` times, median and best printed. Run from a checkout:

    .venv/bin/python benchmarks/build_time.py [--scenario FILE] [--repeat 5]

Another checkout is measured by running this file with that checkout first on PYTHONPATH (a
checkout without ``flexlink.cache`` ignores the cache folder: its cold and warm are the same).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = """
import json, sys, time
t0 = time.perf_counter()
from flexlink import scenario
from flexlink.assembly import assemble
t1 = time.perf_counter()
sc = scenario.load(sys.argv[1])
t2 = time.perf_counter()
assemble(sc)
t3 = time.perf_counter()
assemble(sc)
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "load": t2 - t1, "build": t3 - t2, "again": t4 - t3}))
"""


def one(scenario: str, cache: str) -> dict:
    env = dict(os.environ, FLEXLINK_CACHE=cache)
    out = subprocess.run([sys.executable, "-c", CHILD, scenario], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "scenarios" / "seed004_single_link_pd_chain.toml"))
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rows: dict[str, list[dict]] = {"cold": [], "warm": []}
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as folder:
            rows["cold"].append(one(args.scenario, folder))
            rows["warm"].append(one(args.scenario, folder))
    print(f"{Path(args.scenario).name}, {args.repeat} fresh processes each; ms, median (best)")
    for name, runs in rows.items():
        cells = []
        for key in ("import", "load", "build", "again"):
            values = [1e3 * r[key] for r in runs]
            cells.append(f"{key} {statistics.median(values):.0f} ({min(values):.0f})")
        print(f"  {name:5s}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
