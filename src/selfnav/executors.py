"""Where work runs: local worker processes or tasks on a Ray cluster, behind one interface.

Both backends are :class:`concurrent.futures.Executor`\\ s: ``submit(fn, *args)``
returns a future, so a caller that spreads work (collection chunks, reproduction
steps, self-training rounds) is written once for both. The one thing that
differs is the disk: a Ray task may run on another machine, so a caller ships
the directories it reads as :func:`pack_directory` bytes and writes what comes
back itself (the driver owns every output file; no shared filesystem needed).

This is the only module of the core that imports Ray, and only when asked to.
"""

from __future__ import annotations

import contextlib
import threading
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

from selfnav.pools import process_pool

BACKENDS = ("local", "ray")
#: How long the dispatcher waits on running tasks before looking for new submissions.
_POLL_S = 0.05


def import_ray() -> Any:
    """Ray, or a clear error saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError(
            "--backend ray needs Ray: pip install 'selfnav[ray]' (or pip install ray)"
        ) from None
    return ray


@contextlib.contextmanager
def ray_connection(address: str | None = None) -> Iterator[Any]:
    """Ray, connected for the block to the cluster at ``address``.

    ``None``: ``RAY_ADDRESS`` if set, else a Ray started on this machine. A
    connection already open in this process is used and left open, so one
    connection around a long job serves every executor inside it.
    """
    ray = import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        if started_here and ray.is_initialized():
            ray.shutdown()


class RayExecutor(Executor):
    """Runs submitted functions as Ray tasks, at most ``workers`` at a time.

    Connects through :func:`ray_connection` (disconnecting on shutdown only if it
    connected). Functions and
    arguments must be picklable; module-level functions are sent by name, so
    every node needs selfnav installed (the same version). One dispatcher thread
    owns every task submission and wait, so results arrive in any order.
    """

    def __init__(self, workers: int, address: str | None = None) -> None:
        self._connection = ray_connection(address)
        self._ray = self._connection.__enter__()
        self._workers = max(1, int(workers))
        self._remotes: dict[Callable, Any] = {}
        self._queue: deque[tuple[Future, Callable, tuple, dict]] = deque()
        self._running: dict[Any, Future] = {}
        self._closing = False
        self._wake = threading.Condition()
        self._thread = threading.Thread(target=self._dispatch, name="selfnav-ray", daemon=True)
        self._thread.start()

    def put(self, value: Any) -> Any:
        """Store ``value`` once in the cluster; pass the reference to many tasks."""
        return self._ray.put(value)

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        with self._wake:
            if self._closing:
                raise RuntimeError("cannot submit to a RayExecutor after shutdown")
            self._queue.append((future, fn, args, kwargs))
            self._wake.notify()
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop taking work; wait for running tasks (queued ones are cancelled)."""
        with self._wake:
            self._closing = True
            while self._queue:
                self._queue.popleft()[0].cancel()
            self._wake.notify()
        self._thread.join()
        self._connection.__exit__(None, None, None)

    def _remote(self, fn: Callable) -> Any:
        if fn not in self._remotes:
            self._remotes[fn] = self._ray.remote(fn)
        return self._remotes[fn]

    def _launch_queued(self) -> bool:
        """Start queued work while slots are free; ``False`` once closed and drained."""
        with self._wake:
            while not (self._queue or self._running or self._closing):
                self._wake.wait()
            while self._queue and len(self._running) < self._workers:
                future, fn, args, kwargs = self._queue.popleft()
                if not future.set_running_or_notify_cancel():
                    continue
                try:
                    self._running[self._remote(fn).remote(*args, **kwargs)] = future
                except BaseException as exc:  # e.g. an argument that cannot be pickled
                    future.set_exception(exc)
            return bool(self._running or self._queue or not self._closing)

    def _dispatch(self) -> None:
        ray = self._ray
        while self._launch_queued():
            if not self._running:
                continue
            ready, _ = ray.wait(list(self._running), num_returns=1, timeout=_POLL_S)
            for ref in ready:
                with self._wake:
                    future = self._running.pop(ref)
                try:
                    future.set_result(ray.get(ref))
                except BaseException as exc:  # a task's own error, re-raised as its type
                    future.set_exception(exc)


def executor(
    backend: str, workers: int, address: str | None = None, preload: Sequence[str] = ()
) -> Executor:
    """``workers`` local processes (``preload``: modules they import first), or Ray tasks."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if backend == "ray":
        return RayExecutor(workers, address)
    return process_pool(workers, preload=preload)


def run_once(backend: str, address: str | None, fn: Callable, /, *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)``: called here (``local``), or as one Ray task."""
    if backend == "local":
        return fn(*args, **kwargs)
    with executor(backend, 1, address) as pool:
        return pool.submit(fn, *args, **kwargs).result()


def pack_directory(path: str | Path) -> dict[str, bytes]:
    """Every file under ``path`` by its relative POSIX name: a directory to send to a task."""
    root = Path(path)
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def unpack_directory(files: dict[str, bytes], path: str | Path) -> Path:
    """Write :func:`pack_directory`'s files under ``path`` (created); returns ``path``."""
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        target = root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    return root
