"""Where a result comes from: the code that made it (a hash of the sources, the git commit)
and the file it ran (SHA-256 of its bytes), for ``metrics.json`` and the sweep's rows."""

from __future__ import annotations

import hashlib
import subprocess
from functools import cache
from pathlib import Path


@cache
def code_version() -> str:
    """SHA-256 (16 hex digits) of the package's Python sources and the arms' model files: a run's
    result can change when either does."""
    from flexlink.arms.base import MODELS

    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for root in (package, MODELS):
        for f in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".py", ".xml", ".stl", ".obj", ".msh")):
            digest.update(str(f.relative_to(root.parent)).encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


@cache
def git_commit(folder: Path = Path(__file__).resolve().parents[1]) -> str | None:
    """The commit of the checkout at ``folder`` (default: the one the package runs from), with
    "-dirty" for local changes; None if it is not a git checkout (or git is missing)."""
    try:
        head = subprocess.run(["git", "-C", str(folder), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "-C", str(folder), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")


def file_sha256(path: str | Path) -> str | None:
    """SHA-256 (hex) of a file's bytes; None if it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None
