"""Reproduction and self-training on a two-node Ray cluster started on this machine.

A head and a second worker node (one CPU each, ``ray.cluster_utils.Cluster``:
the same as ``ray start --head --num-cpus 1`` and ``ray start --address HEAD
--num-cpus 1``); selfnav reaches it by its address, as it would an existing
cluster. The fast test (CI) checks that work spreads over both nodes; the slow
ones that ``--backend ray --address`` gives the local backend's files byte for byte.
"""

from __future__ import annotations

import time

import pytest

ray = pytest.importorskip("ray", reason="the ray extra: pip install selfnav[ray]")
pytest.importorskip("torch", reason="training steps need the train extra")

from ray.cluster_utils import Cluster

from selfnav.cli import main
from selfnav.executors import RayExecutor


@pytest.fixture(scope="module")
def cluster():
    """A head node and a second node, one CPU each, shut down after the module."""
    assert not ray.is_initialized()
    nodes = Cluster(
        initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False}
    )
    try:
        nodes.add_node(num_cpus=1)
        nodes.wait_for_nodes()
        yield nodes
    finally:
        nodes.shutdown()
    assert not ray.is_initialized()


def test_two_tasks_at_once_run_on_the_two_nodes(cluster):
    def where(_: int) -> str:
        time.sleep(1.0)  # both must be running at once: one per node's only CPU
        return ray.get_runtime_context().get_node_id()

    with RayExecutor(workers=2, address=cluster.address) as pool:
        assert len([n for n in ray.nodes() if n["Alive"]]) == 2
        nodes = {f.result() for f in [pool.submit(where, i) for i in range(2)]}
    assert len(nodes) == 2
    assert not ray.is_initialized(), "the executor closes the connection it opened"


TINY = [
    "--profile",
    "smoke",
    *("--set", "biases=0", "--set", "output_biases=0", "--set", "unsupervised_good=1000"),
    *("--set", "expert_good=1000", "--set", "chunk_good=500", "--set", "per_decision=20"),
    *("--set", "decisions=30", "--quiet"),
]


@pytest.mark.slow
def test_reproduce_on_the_cluster_writes_the_local_results_json(cluster, tmp_path):
    assert main(["reproduce", *TINY, "--out", str(tmp_path / "local"), "--workers", "2"]) == 0
    args = ["--backend", "ray", "--address", cluster.address, "--workers", "2"]
    assert main(["reproduce", *TINY, "--out", str(tmp_path / "ray"), *args]) == 0
    local = (tmp_path / "local" / "results.json").read_bytes()
    assert (tmp_path / "ray" / "results.json").read_bytes() == local


@pytest.mark.slow
def test_selftrain_on_the_cluster_writes_the_local_model(cluster, tmp_path):
    tiny = ["--rounds", "2", "--worlds", "2", "--states", "300", "--epochs", "1", "--quiet"]
    assert main(["selftrain", *tiny, "--out", str(tmp_path / "local"), "--workers", "2"]) == 0
    args = ["--backend", "ray", "--address", cluster.address, "--workers", "2"]
    assert main(["selftrain", *tiny, "--out", str(tmp_path / "ray"), *args]) == 0
    for name in ("selftrain.json", "weights.safetensors"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes()
