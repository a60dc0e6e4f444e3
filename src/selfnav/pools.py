"""The one policy for worker processes: how they start and how many threads each may use.

Workers start from a fork server where the platform has one: it is started
single-threaded with the named modules (and their compiled kernels) already
imported, so each worker forks from it ready in milliseconds, never from a parent
that may hold threads (tqdm's monitor, Arrow's pools, torch's). Elsewhere they are
spawned. Each worker's numeric libraries use one thread, so K workers use K cores.

A process has one fork server, started by its first pool and shared by every
later one, so it imports only what was named before it started: a job that
opens several pools (``reproduce``: collection, then training and evaluation)
names all their modules first with :func:`expect_workers`, and each is imported
once, in the server, instead of once in every worker of the later pools. The
server's imports take seconds (torch); :func:`start_server` starts it at once, so
they run beside the caller's own start-up instead of after it, when its first pool
would otherwise wait for them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_all_start_methods, get_context
from multiprocessing.context import BaseContext

#: Thread-count variables of the numeric libraries (OpenMP, OpenBLAS, MKL).
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: Modules the fork server imports when it starts, in order: every pool's so far.
_preload: list[str] = []


def expect_workers(modules: Sequence[str]) -> None:
    """Have the fork server, if not started yet, import ``modules`` (in order) too."""
    _preload.extend(m for m in modules if m not in _preload)


def start_server(modules: Sequence[str] = ()) -> None:
    """Start the fork server now (if not started yet), importing ``modules`` too.

    It returns at once: the server imports in its own process while the caller
    goes on, and the first pool's workers fork from it once it is ready.
    """
    if "forkserver" not in get_all_start_methods():
        return
    from multiprocessing import forkserver

    _limit_threads()
    start_context(modules)
    forkserver.ensure_running()


def _limit_threads() -> None:
    for name in THREAD_VARIABLES:  # the fork server and spawned children inherit these
        os.environ.setdefault(name, "1")


def start_context(preload: Sequence[str] = ()) -> BaseContext:
    """The multiprocessing context workers start from (see the module docstring)."""
    if "forkserver" in get_all_start_methods():
        expect_workers(preload)
        context = get_context("forkserver")
        context.set_forkserver_preload(list(_preload))
        return context
    return get_context("spawn")


def process_pool(workers: int, preload: Sequence[str] = ()) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes under the policy above."""
    _limit_threads()
    return ProcessPoolExecutor(workers, mp_context=start_context(preload))
