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

__all__ = ["atomic_target", "build_directory", "check_writable", "default_file_mode", "write_atomically"]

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


def check_writable(option: str, target: str | None, folder: bool) -> None:
    """An ExportError unless ``target`` (a directory if ``folder``, else a file) can be written: checked
    before long work whose results go there."""
    from ..errors import ExportError

    if not target:
        return
    path = os.path.abspath(target)
    place = path if folder and os.path.isdir(path) else os.path.dirname(path)
    if folder and os.path.exists(path) and not os.path.isdir(path):
        raise ExportError(f"{option} {target}: expected a directory, it is a file")
    if not folder and not os.path.isdir(place):
        raise ExportError(f"{option} {target}: the directory {place} does not exist")
    while not os.path.exists(place):  # a folder to be made: its nearest existing parent must be writable
        place = os.path.dirname(place)
    if not os.access(place, os.W_OK):
        raise ExportError(f"{option} {target}: {place} is not writable; expected a writable location")


def file_path(path, what: str) -> pathlib.Path:
    """``path`` as a Path, or an ExportError naming ``what`` where it is no file name (None, a number)."""
    from ..errors import ExportError

    if not isinstance(path, (str, os.PathLike)):
        raise ExportError(f"{what}: expected a file name (str or path-like), received {type(path).__name__}")
    return pathlib.Path(path)


def write_atomically(path, data: bytes, what: str) -> None:
    """Write ``data`` to ``path`` with :func:`atomic_target`; an OSError becomes an ExportError naming ``what``."""
    from ..errors import ExportError

    try:
        with atomic_target(pathlib.Path(path)) as fh:
            fh.write(data)
    except OSError as exc:
        raise ExportError(f"{what}: cannot write {path} ({exc.strerror or exc}); expected a writable file path") \
            from None
