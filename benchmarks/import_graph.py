"""The shape of the package from its source: the import graph and the calls from the CLI to MuJoCo.

Modules, arrows (one per importing module and imported module, function-level imports
included, as ``tests/test_imports.py`` reads them) and layers (the longest import path from a
module down to one that imports no flexlink module, plus one); then, with ``--path SCENARIO``,
the chains of flexlink functions (module.function) on the stack at ``flexlink run SCENARIO``'s
calls of ``mujoco.mj_step`` and the stages of a step, one line per distinct chain.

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


STAGES = ("mj_step", "mj_step1", "mj_step2", "mj_forward")


def call_paths(scenario: Path, stages: tuple[str, ...] = STAGES) -> list[str]:
    """The distinct chains of flexlink functions (module.qualified name) on the stack at each
    call of MuJoCo's ``stages`` during ``flexlink run scenario`` (metrics written to a
    temporary folder), with their counts."""
    import inspect

    import mujoco

    from flexlink import cli

    chains: dict[str, int] = {}
    originals = {name: getattr(mujoco, name) for name in stages}

    def traced(name: str):
        def call(*args, **kwargs):
            frames, frame = [], inspect.currentframe().f_back
            while frame is not None:
                module = frame.f_globals.get("__name__", "")
                if module.startswith("flexlink"):
                    frames.append(f"{module.removeprefix('flexlink.')}.{frame.f_code.co_qualname}")
                frame = frame.f_back
            chain = " -> ".join([*reversed(frames), f"mujoco.{name}"])
            chains[chain] = chains.get(chain, 0) + 1
            return originals[name](*args, **kwargs)
        return call

    for name in stages:
        setattr(mujoco, name, traced(name))
    try:
        with tempfile.TemporaryDirectory() as tmp:
            sys.argv = ["flexlink", "run", str(scenario), "--metrics", f"{tmp}/m.json"]
            try:
                cli.main()
            except SystemExit:
                pass
    finally:
        for name, fn in originals.items():
            setattr(mujoco, name, fn)
    return [f"{n:6d} calls: {c}" for c, n in chains.items()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--package", type=Path, default=ROOT / "flexlink")
    parser.add_argument("--path", type=Path, help="scenario whose calls of mj_step to trace")
    parser.add_argument("--arrows", action="store_true", help="list every arrow")
    args = parser.parse_args()
    g = graph(args.package.resolve())
    depth = layers(g)
    print(f"{len(g)} modules, {sum(map(len, g.values()))} arrows, {max(depth.values())} layers")
    for level in range(1, max(depth.values()) + 1):
        names = sorted(n.removeprefix("flexlink.") for n, d in depth.items() if d == level)
        print(f"  layer {level}: {' '.join(names)}")
    if args.arrows:
        for n in sorted(g):
            print(f"  {n} -> {', '.join(sorted(g[n]))}")
    if args.path:
        for line in call_paths(args.path):
            print(line)


if __name__ == "__main__":
    main()
