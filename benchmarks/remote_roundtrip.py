"""``flexlink serve`` on loopback: the round trip per served instant, the largest lockstep rate
that keeps up with the wall clock, and deadline misses and jitter paced to the wall clock.

Mohamed 2005's PD experiment with ``hub_pd`` replaced by the example clients
(``examples/remote/pd_client.py`` and ``pd_client.c``, each in its own process), the server in
this one. Per client:

* **lockstep** at served clocks of 0.25, 0.5, 1, 2, 4 and 8 kHz (``--duration`` simulated seconds each):
  the round trip per instant (server side, from sending the observation to the command's
  arrival: two loopback transfers and the client's law; median and 99th percentile), the wall
  time per instant (round trip plus the physics and the loop) and the real-time factor
  (simulated / wall seconds). A clock keeps up when the factor is >= 1; the largest such is
  reported. Beside them, ``flexlink run``'s wall time per instant of the same experiment in
  process (the PD in Python, no round trip).
* **realtime** at 1 kHz for ``--realtime-duration`` simulated seconds: missed deadlines and the
  lateness of the served instants against the wall clock (median, 99th percentile, max).

    python benchmarks/remote_roundtrip.py [--duration 1] [--realtime-duration 10] [--json out.json]

Wall-clock figures: they depend on the machine's load (say what else ran).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from flexlink import remote
from flexlink import scenario as scenario_mod
from flexlink.loop import Experiment

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios/seed004_single_link_pd_chain.toml"
LIMITED = ["controllers.hub_pd.output_limit=0.156"]
CLOCKS = (250.0, 500.0, 1000.0, 2000.0, 4000.0, 8000.0)


def clients(folder: Path) -> dict[str, list[str]]:
    """The example clients as commands to which the port is appended (C where cc exists)."""
    out = {"python": [sys.executable, str(ROOT / "examples/remote/pd_client.py")]}
    if shutil.which("cc"):
        exe = folder / "pd_client"
        subprocess.run(["cc", "-O2", "-std=c99", "-ffp-contract=off", "-o", str(exe),
                        str(ROOT / "examples/remote/pd_client.c"), "-lm"], check=True, timeout=120)
        out["c"] = [str(exe)]
    return out


def serve(command: list[str], clock: float, duration: float, realtime: bool) -> dict:
    exp, standing = remote.experiment(scenario_mod.load(SCENARIO, LIMITED), ["hub_pd"], f"{clock:g}")
    server = remote.Server(exp, standing, realtime=realtime, timeout=60.0)
    client = subprocess.Popen([*command, str(server.port)], stdout=subprocess.DEVNULL)
    try:
        outcome = server.serve(duration, accept_timeout=60.0)
    finally:
        client.wait(timeout=60)
    assert outcome.complete, outcome.message
    wait = np.asarray(outcome.wait_s) * 1e6
    row = {"clock_hz": clock, "instants": outcome.instants, "wall_s": outcome.run_s,
           "round_trip_us": {"median": float(np.median(wait)), "p99": float(np.quantile(wait, 0.99))},
           "wall_per_instant_us": outcome.run_s / outcome.instants * 1e6, "realtime_factor": duration / outcome.run_s}
    if realtime:
        late = np.asarray(outcome.lateness_s) * 1e6
        row.update(missed=outcome.missed, lateness_us={"median": float(np.median(late)),
                                                       "p99": float(np.quantile(late, 0.99)), "max": float(late.max())})
    return row


def in_process(duration: float) -> float:
    """``flexlink run``'s wall time per instant of the PD experiment [us] (1 kHz, in process)."""
    exp = Experiment.from_file(SCENARIO, LIMITED)
    start = time.perf_counter()
    exp.run(duration)
    return (time.perf_counter() - start) / (round(duration * 1000) + 1) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds per lockstep run")
    parser.add_argument("--realtime-duration", type=float, default=10.0, help="simulated seconds paced at 1 kHz")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    report = {"in_process_us_per_instant": in_process(args.duration)}
    print(f"flexlink run in process: {report['in_process_us_per_instant']:.1f} us per 1 kHz instant (PD in Python)")
    with tempfile.TemporaryDirectory() as folder:
        for name, command in clients(Path(folder)).items():
            rows = [serve(command, clock, args.duration, False) for clock in CLOCKS]
            keeps_up = [r["clock_hz"] for r in rows if r["realtime_factor"] >= 1.0]
            for r in rows:
                print(f"{name:6s} lockstep {r['clock_hz']:6.0f} Hz: round trip median {r['round_trip_us']['median']:6.1f} us, "
                      f"p99 {r['round_trip_us']['p99']:6.1f} us; {r['wall_per_instant_us']:6.1f} us per instant, "
                      f"real-time factor {r['realtime_factor']:.2f}")
            largest = max(keeps_up) if keeps_up else None
            print(f"{name:6s} largest lockstep clock that keeps up: {largest and f'{largest:g} Hz'} (of {', '.join(f'{c:g}' for c in CLOCKS)})")
            paced = serve(command, 1000.0, args.realtime_duration, True)
            late = paced["lateness_us"]
            print(f"{name:6s} realtime 1 kHz, {args.realtime_duration:g} s: {paced['missed']} missed deadlines of "
                  f"{paced['instants']}; lateness median {late['median']:.1f} us, p99 {late['p99']:.1f} us, max {late['max']:.1f} us")
            report[name] = {"lockstep": rows, "largest_keeping_up_hz": largest, "realtime": paced}
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
