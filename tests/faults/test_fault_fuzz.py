"""Fuzzing the two loaders that read what users hand in: world files and record shards.

Whatever bytes they meet, they return a valid result or raise the project's own error
(``WorldError``, ``RecordError``), never anything else, and they change nothing on disk.
"""

from __future__ import annotations

import contextlib
import re
import shutil
import tempfile
from pathlib import Path

import pytest
from conftest import snapshot
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from selfnav import World
from selfnav.data import dataset, records
from selfnav.sim.shapes import WorldError

WORLD_TEXT = World.generate(seed=0).to_json()
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def corrupted(draw, data: bytes, max_len: int = 16) -> bytes:
    """``data`` with a run of up to ``max_len`` bytes replaced, cut short, or spliced."""
    kind = draw(st.sampled_from(["overwrite", "truncate", "insert"]))
    at = draw(st.integers(0, len(data) - 1))
    if kind == "truncate":
        return data[:at]
    chunk = draw(st.binary(min_size=1, max_size=max_len))
    if kind == "insert":
        return data[:at] + chunk + data[at:]
    out = bytearray(data)
    for i, b in enumerate(chunk):
        if at + i < len(out):
            out[at + i] ^= b or 0xFF
    return bytes(out)


@FUZZ
@given(content=corrupted(WORLD_TEXT.encode()))
def test_the_world_loader_raises_only_world_errors(content):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "w.json"
        path.write_bytes(content)
        try:
            world = World.load(path)
        except WorldError as exc:
            assert str(path) in str(exc)
        else:
            assert isinstance(world, World)
        assert path.read_bytes() == content


@FUZZ
@given(content=st.binary(max_size=200))
def test_the_world_loader_takes_any_bytes(content):
    with contextlib.suppress(WorldError):
        World.from_json(content.decode("utf-8", errors="replace"), "fuzz")


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory) -> Path:
    from synthetic_records import make_records

    directory = tmp_path_factory.mktemp("fuzz") / "data"
    table = make_records(20)
    dataset.append_shard(directory, table.slice(0, 30), "part-000000")
    dataset.append_shard(directory, table.slice(30), "part-000001")
    return directory


def test_the_shard_reader_refuses_every_corruption(small_dataset):
    shard = (small_dataset / "part-000001.parquet").read_bytes()

    @FUZZ
    @given(content=corrupted(shard))
    def check(content):
        with tempfile.TemporaryDirectory() as tmp:
            directory = Path(shutil.copytree(small_dataset, Path(tmp) / "data"))
            path = directory / "part-000001.parquet"
            path.write_bytes(content)
            before = snapshot(directory)
            if content == shard:
                return
            with pytest.raises(records.RecordError, match=re.escape("part-000001.parquet")):
                dataset.open_dataset(directory).read()
            # Below the manifest, the shard's own checks raise nothing but RecordError.
            try:
                records.read_shard(path)
            except records.RecordError as exc:
                assert "part-000001.parquet" in str(exc)
            assert snapshot(directory) == before

    check()
