"""Collection's compiled kernels, made ready in the fork server that ``reproduce``'s workers
fork from (imported for :data:`~selfnav.reproduce.runner.WORKER_IMPORTS`).

Numba compiles (or loads from its on-disk cache) a kernel in each process that
first calls it, so every collection worker did it again, two at once on a cold
cache. Importing this module collects a few records of each mode on the default
arena of seed 0 (what ``reproduce`` collects on; the same array types, so the
same compiled versions), once, in the server; workers fork with the kernels
loaded. Nothing here touches a random state the real chunks use: each chunk
draws from its own seeded generators.
"""

from __future__ import annotations

import contextlib

from selfnav.collection.chunks import collect_chunk
from selfnav.collection.config import CollectConfig
from selfnav.reproduce.step_kinds import world_for


def compile_collection() -> None:
    """A few records of each collection mode, for the kernels they compile."""
    for mode in ("unsupervised", "expert"):
        collect_chunk(world_for(0), CollectConfig(mode=mode, good=10, chunk_good=10), 0)


# Only an optimisation: an error here must not stop the fork server (which would fail
# every pool); a worker then compiles what it needs itself, and meets the error there.
with contextlib.suppress(Exception):
    compile_collection()
