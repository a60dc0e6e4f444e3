"""Worker pools: one fork server per process imports every module named before it starts."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from multiprocessing import get_all_start_methods

import pytest

pytestmark = pytest.mark.skipif(
    "forkserver" not in get_all_start_methods(), reason="no fork server on this platform"
)

# Run in a fresh interpreter: the test process's fork server may be running already.
SCRIPT = textwrap.dedent(
    """
    from selfnav.pools import expect_workers, process_pool

    ask = "sorted(m for m in ('json.tool', 'colorsys', 'wave') if m in __import__('sys').modules)"
    expect_workers(["json.tool"])
    for preload in (["colorsys"], ["wave"]):
        with process_pool(1, preload=preload) as pool:
            print(*pool.submit(eval, ask).result())
    """
)


def test_the_fork_server_imports_what_was_expected_before_its_first_pool():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=120
    ).stdout.splitlines()
    # The first pool's server imported the expected module and its own; the second
    # pool shares that server, so its preload is not imported (it comes too late).
    assert out == ["colorsys json.tool", "colorsys json.tool"]


def test_reproduce_workers_get_torch_from_the_server():
    from selfnav.model.kernels import TRAINING_IMPORTS
    from selfnav.reproduce.runner import WORKER_IMPORTS

    assert WORKER_IMPORTS[0] == "selfnav.reproduce.step_kinds"
    # The pins come before torch, so the server's torch reads them.
    assert TRAINING_IMPORTS.index("selfnav.model.kernels") < TRAINING_IMPORTS.index("torch")


WARM = textwrap.dedent(
    """
    from selfnav.collection.unsupervised import _walk
    from selfnav.controllers.expert import plan

    before = bool(_walk.signatures or plan.signatures)
    import selfnav.reproduce.warm  # noqa: F401
    print(before, bool(_walk.signatures and plan.signatures))
    """
)


def test_reproduce_warm_compiles_both_collection_modes_kernels():
    # What the fork server imports for reproduce: afterwards the random walk's and the
    # expert's kernels are compiled in that process, so workers forked from it need not.
    # A fresh interpreter: this one may have compiled them in another test.
    out = subprocess.run(
        [sys.executable, "-c", WARM], capture_output=True, text=True, check=True, timeout=300
    ).stdout.split()
    assert out == ["False", "True"]


STARTED = textwrap.dedent(
    """
    from multiprocessing import forkserver
    from selfnav.pools import process_pool, start_server

    start_server(["colorsys"])
    print(forkserver._forkserver._forkserver_pid is not None)  # running before any pool
    ask = "'colorsys' in __import__('sys').modules"
    with process_pool(1, preload=["wave"]) as pool:
        print(pool.submit(eval, ask).result())
    """
)


def test_start_server_starts_the_fork_server_at_once_with_its_modules():
    out = subprocess.run(
        [sys.executable, "-c", STARTED], capture_output=True, text=True, check=True, timeout=120
    ).stdout.splitlines()
    assert out == ["True", "True"]
