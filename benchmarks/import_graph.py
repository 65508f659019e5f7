"""The shape of the package from its source: the import graph and the calls from the CLI to MuJoCo.

Modules, arrows (one per importing module and imported module, function-level imports
included, as ``tests/test_imports.py`` reads them) and layers (the longest import path from a
module down to one that imports no flexlink module, plus one); then, with ``--path SCENARIO``,
the chain of flexlink functions (module.function) on the stack at ``flexlink run SCENARIO``'s
``mujoco.mj_step`` calls, one line per distinct chain.

    python benchmarks/import_graph.py [--package DIR] [--path scenarios/x.toml] [--arrows]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_imports import imports  # noqa: E402  (the import test's reading of a file)


def graph(package: Path) -> dict[str, set[str]]:
    """Each flexlink module with the flexlink modules it imports."""
    def name(path: Path) -> str:
        parts = path.relative_to(package.parent).with_suffix("").parts
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    files = {name(p): p for p in package.rglob("*.py")}
    return {n: imports(p, set(files)) - {n} for n, p in files.items()}


def layers(g: dict[str, set[str]]) -> dict[str, int]:
    """Longest-path depth of each module (1: imports no flexlink module); the graph is acyclic."""
    @cache
    def depth(n: str) -> int:
        return 1 + max((depth(m) for m in g[n]), default=0)

    return {n: depth(n) for n in g}


def call_paths(scenario: Path) -> list[str]:
    """The distinct chains of flexlink functions on the stack at each ``mujoco.mj_step`` call of
    ``flexlink run scenario`` (metrics written to a temporary folder)."""
    import traceback

    import mujoco

    from flexlink import cli

    chains: dict[str, int] = {}
    step = mujoco.mj_step

    def traced(*args, **kwargs):
        frames = [f for f in traceback.extract_stack()[:-1] if "/flexlink/" in f.filename]
        chain = " -> ".join(f"{Path(f.filename).stem}.{f.name}" for f in frames) + " -> mujoco.mj_step"
        chains[chain] = chains.get(chain, 0) + 1
        return step(*args, **kwargs)

    mujoco.mj_step = traced
    try:
        with tempfile.TemporaryDirectory() as tmp:
            sys.argv = ["flexlink", "run", str(scenario), "--metrics", f"{tmp}/m.json"]
            try:
                cli.main()
            except SystemExit:
                pass
    finally:
        mujoco.mj_step = step
    return [f"{n:6d} calls: {c}" for c, n in chains.items()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--package", type=Path, default=ROOT / "flexlink")
    parser.add_argument("--path", type=Path, help="scenario whose calls to mj_step to trace")
    parser.add_argument("--arrows", action="store_true", help="list every arrow")
    args = parser.parse_args()
    g = graph(args.package.resolve())
    depth = layers(g)
    print(f"{len(g)} modules, {sum(map(len, g.values()))} arrows, {max(depth.values())} layers")
    for level in range(1, max(depth.values()) + 1):
        print(f"  layer {level}: {' '.join(sorted(n.removeprefix('flexlink.') for n, d in depth.items() if d == level))}")
    if args.arrows:
        for n in sorted(g):
            print(f"  {n} -> {', '.join(sorted(g[n]))}")
    if args.path:
        for line in call_paths(args.path):
            print(line)


if __name__ == "__main__":
    main()
