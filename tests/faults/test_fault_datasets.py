"""Cases 1-4 of issue 14: incomplete, damaged, mixed and foreign data is refused by
every reader (one line naming the shard, exit 2), and --allow-partial says loudly what
it let through."""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
from dataclasses import replace

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import JOB, snapshot
from faults_helpers import damage, drop_last_listed

from selfnav.collection import CollectConfig, collect
from selfnav.data import dataset, records
from selfnav.data.training_sets import build_training_set
from selfnav.sim.world import World

READERS = [
    ("stats",),
    ("export-images", "--image", "2x67", "--out", "{tmp}/png"),
]
# `train` says it needs PyTorch before it reads a byte, so it is a reader here only with it.
if importlib.util.find_spec("torch") is not None:
    READERS.append(("train", "--image", "2x67", "--profile", "quick", "--out", "{tmp}/model"))


def _readers(data, tmp_path):
    for reader in READERS:
        yield [reader[0], data, *(a.format(tmp=tmp_path) for a in reader[1:])]


def test_the_manifest_lists_every_shard_with_counts_and_hashes(job):
    manifest = records.read_manifest(job)
    assert manifest.version == records.MANIFEST_VERSION == 2
    entries = dataset.entries_of(manifest, job)
    assert [e.name for e in entries] == [f"part-{i:06d}.parquet" for i in range(4)]
    assert sum(e.good for e in entries) == JOB.good
    for entry in entries:
        content = (job / entry.name).read_bytes()
        assert (len(content), dataset.digest(content)) == (entry.bytes, entry.sha256)
        assert records.shard_stats(job / entry.name)["job"] == manifest.job_hash
    assert dataset.open_dataset(job).read(["label"]).num_rows == sum(e.records for e in entries)


def test_a_deleted_shard_is_refused_by_every_reader(job, tmp_path, refused):
    (job / "part-000002.parquet").unlink()
    for argv in _readers(job, tmp_path):
        line = refused(*argv)
        assert "part-000002.parquet: missing" in line, line
    assert not (tmp_path / "png").exists() and not (tmp_path / "model").exists()


def test_an_unfinished_collection_is_refused(job, tmp_path, refused):
    drop_last_listed(job)  # what a job killed after 3 of 4 shards leaves
    for argv in _readers(job, tmp_path):
        line = refused(*argv)
        assert "incomplete collection: 3 of 4 shards, 2,250 of 3,000 good" in line, line


def test_allow_partial_uses_what_is_there_and_says_so(job, tmp_path, cli):
    drop_last_listed(job)
    rc, out, err = cli("stats", job, "--allow-partial")
    assert rc == 0
    assert "WARNING (--allow-partial)" in err and "incomplete" in err
    summary = json.loads(out)
    assert summary["good"] == 2250 and not summary["verified"] and summary["partial"]
    rc, out, err = cli("export-images", job, "--out", tmp_path / "png", "--allow-partial")
    assert rc == 0 and "WARNING" in err
    assert json.loads((tmp_path / "png" / "export.json").read_text())["partial"]


def test_allow_partial_is_kept_in_the_models_metadata(job, tmp_path, cli):
    pytest.importorskip("torch")
    drop_last_listed(job)
    rc, _, err = cli(
        "train",
        job,
        "--image",
        "2x67",
        "--profile",
        "quick",
        "--epochs",
        "1",
        "--per-decision",
        "40",
        "--out",
        tmp_path / "model",
        "--allow-partial",
        "--quiet",
    )
    assert rc == 0, err
    meta = json.loads((tmp_path / "model" / "model.json").read_text())
    assert any("incomplete" in note for note in meta["partial_data"])
    assert meta["training"]["set"]["partial_data"] == meta["partial_data"]


@pytest.mark.parametrize("what", ["folder", "one-column file"])
def test_something_unlisted_named_like_a_shard_is_refused(job, tmp_path, refused, what):
    foreign = job / "part-000009.parquet"
    if what == "folder":
        foreign.mkdir()
    else:
        pq.write_table(pa.table({"x": [1.0, 2.0]}), foreign)
    for argv in _readers(job, tmp_path):
        line = refused(*argv)
        assert "part-000009.parquet" in line and "not listed" in line, line


def test_a_corrupted_shard_is_refused_by_every_reader_and_by_resume(job, tmp_path, refused):
    damage(job / "part-000001.parquet", offset_fraction=0.5, length=64)
    for argv in _readers(job, tmp_path):
        line = refused(*argv)
        assert "part-000001.parquet" in line and "damaged" in line, line
    before = snapshot(job)
    line = refused(
        "collect",
        "--good",
        JOB.good,
        "--chunk-good",
        JOB.chunk_good,
        "--out",
        job,
        "--resume",
        "--quiet",
    )
    assert "part-000001.parquet" in line and "damaged" in line
    assert snapshot(job) == before


def test_a_truncated_shard_names_itself_in_one_line(job, tmp_path, refused):
    path = job / "part-000003.parquet"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    for argv in _readers(job, tmp_path):
        line = refused(*argv)
        assert "part-000003.parquet" in line and "truncated" in line, line


def test_page_checksums_catch_what_parquet_would_decode(job):
    # Below the manifest's hash, every page's CRC-32 is checked as well.
    path = job / "part-000000.parquet"
    meta = pq.ParquetFile(path).metadata
    column = meta.row_group(0).column(0)  # the ranges
    start = column.data_page_offset + column.total_compressed_size // 2
    damage(path, offset=start, length=16)
    with pytest.raises(records.RecordError, match=re.escape("part-000000.parquet")):
        records.read_shard(path)


def test_resume_refuses_a_shard_of_another_job(tmp_path, refused):
    world = World.generate(seed=0)
    mine, theirs = tmp_path / "mine", tmp_path / "theirs"
    collect(world, CollectConfig(good=1500, chunk_good=750, seed=0), theirs)
    collect(world, CollectConfig(good=1500, chunk_good=750, seed=1), mine)
    drop_last_listed(mine)  # killed after its first shard
    shutil.copy(theirs / "part-000001.parquet", mine / "part-000001.parquet")
    before = snapshot(mine)
    line = refused(
        "collect",
        "--good",
        1500,
        "--chunk-good",
        750,
        "--seed",
        1,
        "--out",
        mine,
        "--resume",
        "--quiet",
    )
    assert "part-000001.parquet: a shard of another job (source unsupervised, seed 0" in line
    assert snapshot(mine) == before
    line = refused("stats", mine)
    assert "part-000001.parquet" in line and "not listed" in line


def test_resume_adopts_its_own_shard_written_but_not_yet_listed(tmp_path):
    world = World.generate(seed=0)
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    config = CollectConfig(good=1500, chunk_good=750, seed=2)
    collect(world, config, whole)
    shutil.copytree(whole, killed)
    manifest = records.read_manifest(killed)
    records.write_manifest(
        killed, manifest.__class__(**{**manifest.__dict__, "shards": manifest.shards[:1]})
    )
    summary = collect(world, config, killed, resume=True)
    assert summary.resumed == 2
    assert records.read_manifest(killed).shards == records.read_manifest(whole).shards
    assert dataset.open_dataset(killed).read().equals(dataset.open_dataset(whole).read())


def test_resume_recollects_a_listed_shard_that_was_deleted(tmp_path):
    world = World.generate(seed=0)
    out = tmp_path / "data"
    config = CollectConfig(good=1500, chunk_good=750, seed=3)
    collect(world, config, out)
    before = dataset.open_dataset(out).read()
    (out / "part-000000.parquet").unlink()
    summary = collect(world, config, out, resume=True)
    assert summary.resumed == 1
    assert dataset.open_dataset(out).read().equals(before)


def test_training_sets_read_by_the_same_rules(job):
    (job / "part-000000.parquet").unlink()
    with pytest.raises(dataset.DatasetError, match=re.escape("part-000000.parquet: missing")):
        build_training_set(job, per_decision=30)


def test_stats_shows_the_job_and_its_world_ids(job, cli):
    rc, out, _ = cli("stats", job)
    summary = json.loads(out)
    world_id = World.generate(seed=0).world_id
    assert (
        rc == 0 and summary["verified"] and summary["world_ids"] == {world_id: summary["records"]}
    )
    assert summary["job"] == {
        "mode": "unsupervised",
        "seed": 0,
        "world_id": world_id,
        "good_target": JOB.good,
    }


def test_stats_of_a_file_says_it_is_a_file(tmp_path, refused):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert "is a file, not a records directory" in refused("stats", afile)


def test_a_directory_without_a_shard_list_is_refused_unless_allowed(tmp_path, refused, cli):
    from synthetic_records import make_records

    records.write_shard(tmp_path / "old", make_records(30), "part-000000")
    assert "no _manifest.json" in refused("stats", tmp_path / "old")
    rc, out, err = cli("stats", tmp_path / "old", "--allow-partial")
    assert rc == 0 and "cannot be verified" in err and json.loads(out)["records"] == 90


def test_an_edited_manifest_is_refused(job, refused):
    path = job / records.MANIFEST_NAME
    text = json.loads(path.read_text())
    text["seed"] = 7  # claims another job
    path.write_text(json.dumps(text))
    assert "job_hash does not match" in refused("stats", job)


def test_a_shard_the_job_wrote_but_did_not_list_yet_is_named_as_such(job, refused):
    # A kill -9 between a shard's rename and the manifest's next rewrite.
    manifest = records.read_manifest(job)
    records.write_manifest(job, replace(manifest, shards=manifest.shards[:-1]))
    line = refused("stats", job)
    assert "part-000003.parquet: written by this job but not yet listed" in line
    assert "collect --resume` lists it" in line
