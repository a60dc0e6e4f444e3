"""Publishing files and directories atomically: a reader sees the old version or the new
one, never half of one, and a failed or killed writer leaves the old version as it was.

Every writer in selfnav goes through here. A file is written to a temporary name beside
its destination (unique per process and call, so two writers of one path never share a
temporary), flushed to disk, then renamed over the destination; on any error the
temporary is removed. Temporaries are hidden (leading ``.``) and match
:data:`PARTIAL_GLOB`, so a reader that skips dot-files never sees one and
:func:`remove_partial_files` can clear what a killed writer left.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: What every temporary file or directory made here looks like.
PARTIAL_GLOB = ".*.tmp-*"


def temporary_name(path: Path) -> Path:
    """A fresh hidden name beside ``path`` that keeps its suffix (so tools that pick a
    format from the suffix, such as matplotlib and numpy, write the right one)."""
    token = f"{os.getpid()}-{secrets.token_hex(4)}"
    return path.with_name(f".{path.stem}.tmp-{token}{path.suffix}")


def _fsync_directory(directory: Path) -> None:
    """Make a rename in ``directory`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some filesystems refuse fsync on directories
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` atomically.

    The parent directory is created if missing. The writer may write the temporary by
    name (``fig.savefig(tmp)``); its contents are flushed to disk before the rename.
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(final)
    try:
        yield tmp
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, final)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is not None or exc.errno is None:
            raise
        # Errors such as a full disk come without a file name: name the destination.
        raise OSError(exc.errno, f"cannot write {final}: {exc.strerror or exc}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_directory(final.parent)


def write_bytes(path: str | os.PathLike, data: bytes | memoryview) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically; returns the path."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, data: Any, *, sort_keys: bool = False) -> Path:
    """Write ``data`` as indented JSON with a final newline, atomically."""
    return write_text(path, json.dumps(data, indent=1, sort_keys=sort_keys) + "\n")


def publish_directory(built: str | os.PathLike, final: str | os.PathLike) -> Path:
    """Move a finished directory ``built`` to ``final``, replacing any older copy.

    The older copy is first renamed aside, so ``final`` is always either the old
    complete directory or the new one; the old one is deleted afterwards.
    """
    built, final = Path(built), Path(final)
    aside = None
    if final.exists():
        aside = temporary_name(final)
        os.replace(final, aside)
    os.replace(built, final)
    _fsync_directory(final.parent)
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    return final


def remove_partial_files(directory: str | os.PathLike) -> int:
    """Delete the temporaries a killed writer left in ``directory``; returns how many."""
    count = 0
    for path in Path(directory).glob(PARTIAL_GLOB):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
        count += 1
    return count


def append_line(path: str | os.PathLike, line: str) -> None:
    """Append one line to a log so that it lands whole or not at all.

    The line goes out in one ``write`` on an ``O_APPEND`` descriptor; if that write
    fails or is short (a full disk), the file is cut back to its old length, so a
    reader never sees half a line fused with the next one. A log whose last line a
    killed writer left unfinished gets a newline first, for the same reason.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = (line.rstrip("\n") + "\n").encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        size = os.fstat(fd).st_size
        if size:
            with open(path, "rb") as handle:
                handle.seek(size - 1)
                if handle.read(1) != b"\n":
                    data = b"\n" + data
        try:
            written = os.write(fd, data)
        except OSError:
            os.ftruncate(fd, size)
            raise
        if written != len(data):
            os.ftruncate(fd, size)
            raise OSError(28, f"{path}: short write (disk full?); the line was not logged")
    finally:
        os.close(fd)
