"""Up-front limits from the machine: refuse a request that cannot fit before any work.

Why: a job that fills the disk or memory half-way fails late, may take the machine
down with it (the kernel's out-of-memory killer does not pick politely), and leaves
the user to clean up. Commands estimate what a request needs (bytes on disk, bytes
in memory, files) from a few measured sizes and compare it with what the machine
has *now*; an estimate is a rough upper bound, so the margins are generous and a
refusal says what was asked, what it needs and what there is.
"""

from __future__ import annotations

import os
from pathlib import Path


class ResourceError(ValueError):
    """A request that does not fit the machine; the message names the argument."""


#: ``--workers`` above this multiple of the CPU count only adds start-up cost.
WORKERS_PER_CPU = 2


def human_bytes(n: float) -> str:
    """``n`` bytes as a short text (``3.2 GB``)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} PB"  # pragma: no cover


def _existing(path: Path) -> Path:
    """``path`` or its nearest existing parent (where a new file would be made)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path.parent != path:
        path = path.parent
    return path


def free_disk(path: str | os.PathLike) -> tuple[int, int]:
    """Free bytes and free inodes on the filesystem that would hold ``path``."""
    st = os.statvfs(_existing(Path(path)))
    return st.f_bavail * st.f_frsize, st.f_favail


def available_memory() -> int:
    """Memory the kernel can give without swapping (``MemAvailable``), in bytes."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        pass
    try:  # pragma: no cover - not Linux
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return 1 << 62


def check_disk(path: str | os.PathLike, need_bytes: float, what: str, files: int = 0) -> None:
    """Refuse ``what`` if ``need_bytes`` (and ``files`` new files) do not fit at ``path``."""
    free, inodes = free_disk(path)
    if need_bytes > free:
        raise ResourceError(
            f"{what} needs about {human_bytes(need_bytes)} on disk at {path}, "
            f"only {human_bytes(free)} free"
        )
    if files and inodes and files > inodes:
        raise ResourceError(
            f"{what} makes about {files:,} files at {path}, the filesystem has room for "
            f"{inodes:,} more"
        )


def check_memory(need_bytes: float, what: str) -> None:
    """Refuse ``what`` if it needs more than the memory available now."""
    available = available_memory()
    if need_bytes > available:
        raise ResourceError(
            f"{what} needs about {human_bytes(need_bytes)} of memory, "
            f"{human_bytes(available)} available"
        )


def cap_workers(workers: int) -> tuple[int, str | None]:
    """``workers`` capped at :data:`WORKERS_PER_CPU` times the CPU count, and a note
    saying so when it was."""
    cpus = os.cpu_count() or 1
    cap = max(1, WORKERS_PER_CPU * cpus)
    if workers <= cap:
        return workers, None
    return cap, f"--workers {workers} capped at {cap} ({WORKERS_PER_CPU} per CPU, {cpus} CPUs)"
