"""Atomic output files: a failed or interrupted write never leaves a partial file under the
requested name. Errors are ``OSError`` naming the path; the front ends turn them into one line.

The temporary is ``.<name>.<pid>.<random>.tmp`` beside the target. A process killed outright
(SIGKILL, a power cut) cannot remove its own; the next write of the same name removes those
whose process is gone (an interrupted one removes its own: ``flexlink.cli`` turns SIGTERM and
SIGINT into an orderly exit).
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def remove_stale(path: Path) -> None:
    """Remove the temporaries of ``path`` left by processes that no longer run."""
    pattern = re.compile(rf"\.{re.escape(path.name)}\.(\d+)\.[^.]+\.tmp")
    for old in path.parent.iterdir():
        found = pattern.fullmatch(old.name)
        if found and not running(int(found.group(1))):
            old.unlink(missing_ok=True)


def running(pid: int) -> bool:
    """Whether a process ``pid`` exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's
        return True
    return True


@contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary file in ``path``'s folder that becomes ``path`` when the block succeeds
    and is removed otherwise."""
    path = Path(path)
    if not path.parent.is_dir():
        raise OSError(f"{path}: output folder does not exist")
    remove_stale(path)
    try:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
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


def check_writable(path: Path) -> None:
    """Before a long computation: that ``atomic_output`` could write ``path`` (its folder
    exists and takes a file, and it is not a folder itself); an ``OSError`` naming it."""
    path = Path(path)
    if path.is_dir():
        raise OSError(f"{path}: is a folder; give a file name")
    if not path.parent.is_dir():
        raise OSError(f"{path}: output folder does not exist")
    try:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
    except OSError as exc:
        raise OSError(f"{path}: cannot write: {exc.strerror}") from None
    os.close(fd)
    os.unlink(name)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through ``atomic_output``."""
    with atomic_output(path) as tmp:
        try:
            tmp.write_text(text)
        except OSError as exc:
            raise OSError(f"{path}: cannot write: {exc.strerror}") from None
