"""Atomic output files: a failed or interrupted write never leaves a partial file under the
requested name. Errors are ``OSError`` naming the path; the front ends turn them into one line."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary file in ``path``'s folder that becomes ``path`` when the block succeeds
    and is removed otherwise."""
    path = Path(path)
    if not path.parent.is_dir():
        raise OSError(f"{path}: output folder does not exist")
    try:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OSError(f"{path}: cannot write: {exc.strerror}") from None
    os.close(fd)
    tmp = Path(name)
    umask = os.umask(0)
    os.umask(umask)
    tmp.chmod(0o666 & ~umask)  # mkstemp makes it private; the result gets the usual mode
    try:
        yield tmp
        try:
            os.replace(tmp, path)
        except OSError as exc:
            raise OSError(f"{path}: cannot write: {exc.strerror}") from None
    finally:
        tmp.unlink(missing_ok=True)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through ``atomic_output``."""
    with atomic_output(path) as tmp:
        try:
            tmp.write_text(text)
        except OSError as exc:
            raise OSError(f"{path}: cannot write: {exc.strerror}") from None
