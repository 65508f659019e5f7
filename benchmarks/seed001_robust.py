"""The hub-angle paper in the MuJoCo loop: hub PID alone against hub PID + each robust controller at the
PZT (H-inf, loop shaping, mu; ``scenarios/controllers/seed001_*.npz`` from ``flexlink
synthesize``), at the nominal 0.1 kg and perturbed 0.4 kg tip loads.

For each run: the settling time of the tip deflection (the last instant |w_tip| exceeds 2 % of
its peak, from the step at t = 0), its ratio PID / design, and the control effort as the RMS of
the PZT command (amplifier input, V) with its ranking beside the hub-angle paper's Table 1.

    python benchmarks/seed001_robust.py [--duration 10] [--step-deg 2]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from flexlink.loop import Experiment

ROOT = Path(__file__).resolve().parents[1]
PID = ROOT / "scenarios/seed001_single_link_pid_chain.toml"
ROBUST = ROOT / "scenarios/seed001_single_link_robust_chain.toml"
TABLE_1 = {0.1: {"hinf": 2.3, "mu": 2.58, "lsdp": 2.02}, 0.4: {"hinf": 0.7, "mu": 0.83, "lsdp": 0.92}}
BAND = 0.02


def settling(t: np.ndarray, y: np.ndarray) -> float:
    """Last instant |y| exceeds BAND x its peak."""
    out = np.flatnonzero(np.abs(y) > BAND * np.abs(y).max())
    return float(t[out[-1]]) if len(out) else 0.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--step-deg", type=float, default=2.0)
    args = ap.parse_args()
    step = [f"controllers.hub_pid.reference.amplitude={math.radians(args.step_deg)}"]
    print(f"hub step {args.step_deg:g} deg, {args.duration:g} s; settling: |tip| within {100 * BAND:g} % of its peak")
    print(f"{'tip kg':>6} {'design':>6} {'settle s':>9} {'PID/design':>10} {'tip peak mm':>11} {'PZT rms V':>9} "
          f"{'PZT peak V':>10} {'Table 1':>7} {'wall s':>6}")
    for mass in (0.1, 0.4):
        load = [f"links.beam.tip.mass={mass}"]
        rows = {}
        for design in ("pid", "hinf", "lsdp", "mu"):
            start = time.perf_counter()
            if design == "pid":
                exp = Experiment.from_file(PID, load + step)
            else:
                exp = Experiment.from_file(ROBUST, load + step + [f"controllers.pzt_robust.file=controllers/seed001_{design}.npz"])
            result = exp.run(args.duration)
            t, y = result.t("sensors/tip"), result["sensors/tip"]
            u = result["actuators/pzt"] if "actuators/pzt" in result.keys() else np.zeros(1)
            rows[design] = (settling(t, y), 1e3 * np.abs(y).max(), float(np.sqrt(np.mean(u**2))),
                            float(np.abs(u).max()), time.perf_counter() - start)
        for design, (ts, peak, rms, upeak, wall) in rows.items():
            ratio = rows["pid"][0] / ts if ts > 0 else math.inf
            paper = TABLE_1[mass].get(design)
            print(f"{mass:6g} {design:>6} {ts:9.3f} {ratio:10.2f} {peak:11.2f} {rms:9.3f} {upeak:10.2f} "
                  f"{'-' if paper is None else f'{paper:g}':>7} {wall:6.0f}")
        ours = sorted(TABLE_1[mass], key=lambda d: rows[d][2])
        paper = sorted(TABLE_1[mass], key=TABLE_1[mass].get)
        print(f"  effort ranking (least first): ours {' < '.join(ours)}; Table 1 {' < '.join(paper)}")


if __name__ == "__main__":
    main()
