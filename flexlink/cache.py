"""Layer 0: derived numerics computed once per set of inputs, kept in memory for the process and
on disk for the next one.

An entry is a JSON value under a *kind* (``dampers``, ``clamp_gamma``) and a key, the SHA-256 of
its inputs together with the code that derives it (``code_version``: the deriving modules'
source, MuJoCo's, NumPy's and SciPy's versions), so a changed input or a changed formula never
finds an old value. The folder is ``$FLEXLINK_CACHE``, else ``$XDG_CACHE_HOME/flexlink``, else
``~/.cache/flexlink``; ``FLEXLINK_CACHE=off`` keeps nothing on disk. Files are written atomically
(``flexlink.files``); one that cannot be read or parsed counts as missing, and a folder that
cannot be written leaves the value in memory only.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from functools import cache
from pathlib import Path

from flexlink.files import atomic_output

ENV = "FLEXLINK_CACHE"
_memory: dict[tuple[str, str], object] = {}


def folder() -> Path | None:
    """The cache folder, or None where ``FLEXLINK_CACHE=off``."""
    given = os.environ.get(ENV)
    if given is not None:
        return None if given.strip().lower() in ("off", "0", "") else Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "flexlink"


@cache
def code_version(*modules: str) -> str:
    """A digest of the named modules' source and the numerical libraries' versions."""
    import mujoco
    import numpy
    import scipy

    digest = hashlib.sha256(f"{mujoco.__version__} {numpy.__version__} {scipy.__version__}".encode())
    for name in modules:
        digest.update(Path(sys.modules[name].__file__).read_bytes())
    return digest.hexdigest()


def key(*inputs: object) -> str:
    """The SHA-256 of the inputs (JSON-serialisable, or str/bytes)."""
    digest = hashlib.sha256()
    for item in inputs:
        digest.update(item if isinstance(item, bytes) else json.dumps(item, sort_keys=True).encode())
        digest.update(b"\0")
    return digest.hexdigest()


def _path(kind: str, digest: str) -> Path | None:
    base = folder()
    return None if base is None else base / kind / f"{digest}.json"


def lookup(kind: str, digest: str):
    """The stored value, or None."""
    if (kind, digest) in _memory:
        return _memory[kind, digest]
    path = _path(kind, digest)
    if path is None:
        return None
    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    _memory[kind, digest] = value
    return value


def store(kind: str, digest: str, value) -> None:
    """Keep the value in memory and, where the folder can be written, on disk."""
    _memory[kind, digest] = value
    path = _path(kind, digest)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as tmp:
            tmp.write_text(json.dumps(value))
    except OSError:
        pass


def clear_memory() -> None:
    """Forget what this process holds (the disk stays): for tests of a fresh process."""
    _memory.clear()
