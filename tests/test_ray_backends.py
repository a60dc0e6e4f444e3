"""Every reproduce step kind and every selftrain phase as Ray tasks: the same files as local.

CI installs the ray extra, so these run on a local Ray there (one per module);
``test_ray_cluster.py`` runs the same on a two-node cluster.
"""

from __future__ import annotations

import itertools
import json
import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="the ray extra: pip install selfnav[ray]")
pytest.importorskip("torch", reason="training steps need the train extra")

from selfnav.cli import main
from selfnav.executors import RayExecutor, pack_directory, unpack_directory
from selfnav.reproduce import get_profile, reproduce
from selfnav.selftrain.rounds import selftrain

#: Every step kind of a reproduction (both data sets, four networks, every controller).
TINY_SETTINGS = {
    "biases": (0.0,),
    "output_biases": (0.0,),
    "unsupervised_good": 1_000,
    "expert_good": 1_000,
    "chunk_good": 500,
    "per_decision": 20,
    "decisions": 30,
}


def tiny_selftrain_config():
    from selfnav.model.training import TrainConfig
    from selfnav.selftrain.config import SelfTrainConfig

    train = TrainConfig(
        learning_rate=2e-3, epochs=1, batch_size=64, optimizer="adam", validation_fraction=0.1
    )
    return SelfTrainConfig(
        rounds=2,
        worlds_per_round=2,
        states_per_world=300,
        train=train,
        eval_seeds=1,
        eval_decisions=100,
    )


#: Files that record when and how long (creation times, seconds), not what was computed.
TIMED = ("_manifest.json", "model.json")


def step_outputs(out: Path) -> dict[str, object]:
    """What every cached step computed, by kind/key/file: bytes, or a shard's table."""
    import pyarrow.parquet as pq

    found: dict[str, object] = {}
    for path in sorted((out / "cache").glob("*/*/**/*")):
        if path.is_file() and path.name != "step.json" and path.name not in TIMED:
            name = path.relative_to(out / "cache").as_posix()
            # A shard's metadata holds its chunk's seconds; its rows are what count.
            found[name] = pq.read_table(path) if path.suffix == ".parquet" else path.read_bytes()
    return found


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray for the module: the executors use the open connection."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_executor_runs_at_most_workers_tasks_at_once_and_raises_their_errors(local_ray):
    def spell(i: int) -> tuple[int, float, float]:
        started = time.time()
        time.sleep(0.3)
        return i, started, time.time()

    def boom() -> None:
        raise ValueError("bad task")

    with RayExecutor(workers=1) as pool:
        results = [f.result() for f in [pool.submit(spell, i) for i in range(4)]]
        failed = pool.submit(boom)
        with pytest.raises(ValueError, match="bad task"):
            failed.result()
        with pytest.raises(TypeError, match=r"pickle|serializ"):
            pool.submit(spell, threading.Lock()).result()  # refused, not hung
    assert [r[0] for r in results] == [0, 1, 2, 3]
    spans = sorted(r[1:] for r in results)
    assert all(a[1] <= b[0] for a, b in itertools.pairwise(spans)), "ran side by side"
    assert ray.is_initialized(), "an executor leaves a connection it did not open"


def test_directories_travel_packed_byte_for_byte(tmp_path):
    (tmp_path / "a" / "sub").mkdir(parents=True)
    (tmp_path / "a" / "x.bin").write_bytes(b"\x00\x01")
    (tmp_path / "a" / "sub" / "y.json").write_text("{}")
    files = pack_directory(tmp_path / "a")
    assert sorted(files) == ["sub/y.json", "x.bin"]
    assert pack_directory(unpack_directory(files, tmp_path / "b")) == files


def test_reproduce_on_ray_writes_the_same_steps_and_results_as_local(local_ray, tmp_path):
    profile = get_profile("smoke", **TINY_SETTINGS)
    here = reproduce(profile, tmp_path / "local", workers=2)
    there = reproduce(profile, tmp_path / "ray", workers=2, backend="ray")
    kinds = {s.kind for s in there.stats.ran}
    assert kinds == {"collect", "train", "evaluate", "suite"} and not there.stats.reused
    assert len(there.stats.ran) == len(here.stats.ran)
    local_json = (tmp_path / "local" / "results.json").read_bytes()
    assert (tmp_path / "ray" / "results.json").read_bytes() == local_json
    ours, theirs = step_outputs(tmp_path / "ray"), step_outputs(tmp_path / "local")
    assert sorted(ours) == sorted(theirs)
    for name, value in theirs.items():
        assert ours[name] == value if isinstance(value, bytes) else ours[name].equals(value), name
    timings = json.loads((tmp_path / "ray" / "timings.json").read_text())
    assert timings["backend"] == "ray" and timings["workers"] == 2
    # A second run on Ray reuses every step and rewrites the same results.
    again = reproduce(profile, tmp_path / "ray", workers=1, backend="ray")
    assert not again.stats.ran
    assert (tmp_path / "ray" / "results.json").read_bytes() == local_json


@pytest.mark.parametrize("ensemble", [1, 2], ids=["one network", "members as tasks"])
def test_selftrain_on_ray_writes_the_same_model_and_report_as_local(local_ray, tmp_path, ensemble):
    config = replace(tiny_selftrain_config(), ensemble=ensemble)
    here = selftrain(tmp_path / "local", config, workers=2)
    there = selftrain(tmp_path / "ray", config, workers=2, backend="ray")
    assert there == here
    for name in ("selftrain.json", "weights.safetensors", "curves.csv"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes()


def test_an_address_without_the_ray_backend_is_refused(tmp_path, capsys):
    with pytest.raises(ValueError, match="needs backend ray"):
        reproduce(get_profile("smoke"), tmp_path / "r", address="127.0.0.1:6379")
    with pytest.raises(ValueError, match="needs backend ray"):
        selftrain(tmp_path / "s", tiny_selftrain_config(), address="127.0.0.1:6379")
    args = ["--out", str(tmp_path / "c"), "--address", "127.0.0.1:6379"]
    assert main(["reproduce", "--profile", "smoke", *args]) == 2
    assert "needs backend ray" in capsys.readouterr().err
    assert not any(tmp_path.iterdir()), "nothing is written"
