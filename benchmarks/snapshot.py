"""Snapshot every shipped scenario's results, to show that a refactor changes none of them.

For each ``scenarios/*.toml``: the text ``flexlink run`` writes to ``metrics.json`` and a
SHA-256 of every series of the ``Result`` (times and values, bit for bit) and of the final
state. Run it before and after a change and compare:

    python benchmarks/snapshot.py before.json          # on the old code
    python benchmarks/snapshot.py after.json           # on the new code
    python benchmarks/snapshot.py --compare before.json after.json

``--compare`` lists every metrics file or series that differs (series that only the new code
records are listed as new) and exits 1 if any differ. A full snapshot takes a few minutes:
the 3D flex scenarios run at dt = 2e-6 s.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def digest(*arrays: np.ndarray) -> str:
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)).hexdigest()


def snapshot(folder: Path) -> dict:
    from flexlink.runner import run_one

    out = {}
    for path in sorted(folder.glob("*.toml")):
        record = run_one(path)
        result = record.result
        hashes = {key: digest(s.t, s.values) for key, s in sorted(result.series.items())}
        hashes["state"] = digest(result.qpos, result.qvel)
        out[path.name] = {"metrics_json": json.dumps(record.report(), indent=2) + "\n", "hashes": hashes}
        print(f"{path.name}: {len(hashes) - 1} series, {record.wall_s:.1f} s", file=sys.stderr)
    return out


def compare(before: dict, after: dict) -> int:
    total = 0
    for name, old in before.items():
        new = after.get(name, {"metrics_json": None, "hashes": {}})
        differ = ["metrics.json"] if old["metrics_json"] != new["metrics_json"] else []
        differ += [key for key, h in old["hashes"].items() if new["hashes"].get(key) != h]
        added = sorted(set(new["hashes"]) - set(old["hashes"]))
        print(f"{name}: " + (f"differ: {', '.join(differ)}" if differ else "identical")
              + (f"; new series: {', '.join(added)}" if added else ""))
        total += len(differ)
    print(f"{total} differences")
    return 1 if total else 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path, help="snapshot to write, or two to compare")
    parser.add_argument("--compare", action="store_true")
    parser.add_argument("--scenarios", type=Path, default=ROOT / "scenarios")
    args = parser.parse_args()
    if args.compare:
        before, after = (json.loads(p.read_text()) for p in args.files)
        raise SystemExit(compare(before, after))
    args.files[0].write_text(json.dumps(snapshot(args.scenarios), indent=1))


if __name__ == "__main__":
    main()
