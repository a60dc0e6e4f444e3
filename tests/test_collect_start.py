"""Collection while its pool's workers start: this process runs chunks itself until the
first worker is up, and the records are those of any other run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from multiprocessing import get_all_start_methods

import pytest

from selfnav.collection import CollectConfig, collect
from selfnav.data import records
from selfnav.sim.world import World

pytestmark = pytest.mark.skipif(
    "forkserver" not in get_all_start_methods(), reason="no fork server on this platform"
)

# A fork server that takes 3 s to start (as reproduce's, which imports torch), in a
# fresh interpreter: the test process's own server may be running already.
SCRIPT = textwrap.dedent(
    """
    import json, sys
    from selfnav.collection import CollectConfig, collect
    from selfnav.pools import expect_workers
    from selfnav.sim.world import World

    expect_workers(["slow_to_import"])
    order = []
    config = CollectConfig(good=1000, chunk_good=300)
    collect(World.generate(seed=0), config, sys.argv[1], workers=2,
            on_chunk=lambda stats: order.append(stats["chunk"]))
    print(json.dumps(order))
    """
)


def test_chunks_run_here_while_the_workers_start_and_give_the_same_records(tmp_path):
    (tmp_path / "slow_to_import.py").write_text("import time\ntime.sleep(3)\n")
    out = tmp_path / "two"
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(out)],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": f"{tmp_path}:{':'.join(sys.path)}"},
    )
    order = json.loads(done.stdout.splitlines()[-1])
    # This process took the last chunk while the server slept; every chunk landed once.
    assert order[0] == 3 and sorted(order) == [0, 1, 2, 3]
    collect(World.generate(seed=0), CollectConfig(good=1000, chunk_good=300), tmp_path / "one")
    assert records.read_records(tmp_path / "one").equals(records.read_records(out))
