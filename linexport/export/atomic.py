"""Atomic file writing: a target appears complete or not at all, with a normal file's permissions, and the
temporary files of writers that were killed are removed by the next writer."""

from __future__ import annotations

import contextlib
import os
import pathlib
import re
import shutil
import tempfile
from typing import BinaryIO, Iterator

__all__ = ["atomic_target", "build_directory", "default_file_mode"]

_TAG = "linexport"


def default_file_mode() -> int:
    """The permissions of a newly created file under the current umask (0666 & ~umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _sweep(directory: pathlib.Path, pattern: re.Pattern) -> None:
    """Remove the entries of ``directory`` named by ``pattern`` (group 1: a pid) whose process has ended."""
    try:
        entries = list(directory.iterdir())
    except OSError:
        return
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match and int(match.group(1)) != os.getpid() and not _alive(int(match.group(1))):
            if entry.is_dir():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    entry.unlink()


@contextlib.contextmanager
def atomic_target(path: pathlib.Path) -> Iterator[BinaryIO]:
    """A binary file to write that replaces ``path`` only when the block completes.

    It is a hidden temporary file beside the target (``.NAME.linexport-PID-XXXX.tmp``), flushed, fsync'ed,
    given a normal file's permissions and renamed over the target; an exception removes it.  A writer
    killed outright (SIGKILL) cannot remove its own: the next write to that directory removes those whose
    process has ended.
    """
    path = pathlib.Path(path)
    _sweep(path.parent, re.compile(rf"\.{re.escape(path.name)}\.{_TAG}-(\d+)-\w+\.tmp"))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{_TAG}-{os.getpid()}-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fchmod(fh.fileno(), default_file_mode())  # mkstemp makes it 0600
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


@contextlib.contextmanager
def build_directory(kind: str) -> Iterator[str]:
    """A temporary directory (``linexport-KIND-PID-XXXX`` in the system's), removed afterwards; those of
    killed processes are removed by the next build."""
    root = pathlib.Path(tempfile.gettempdir())
    _sweep(root, re.compile(rf"{_TAG}-{re.escape(kind)}-(\d+)-\w+"))
    build = tempfile.mkdtemp(prefix=f"{_TAG}-{kind}-{os.getpid()}-")
    try:
        yield build
    finally:
        shutil.rmtree(build, ignore_errors=True)
