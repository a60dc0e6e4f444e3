"""The selfnav-records/2 format: schema, atomic shards, validation that names the file."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pa_parquet
import pytest

from selfnav import vocabulary
from selfnav.data import records


def _columns(n: int = 4, **overrides):
    rng = np.random.default_rng(n)
    ranges = rng.uniform(0.1, 5.5, size=(n, records.BEAMS))
    ranges[:, :10] = np.inf
    cols = {
        "ranges": ranges,
        "x": rng.uniform(0, 20, n),
        "y": rng.uniform(0, 100, n),
        "yaw": rng.uniform(-3, 3, n),
        "bearing_deg": rng.uniform(0, 360, n),
        "goal_bearing_deg": 0.0,
        "sector": ["N", "E", "S", "W"][:n] + ["N"] * max(0, n - 4),
        "decision": "LEFT",
        "label": "good",
        "source": "unsupervised",
        "world_id": "0123456789abcdef",
        "seed": 7,
        "episode": np.arange(n),
        "step": np.arange(n),
    }
    cols.update(overrides)
    return cols


def test_schema_has_exactly_the_contract_columns_and_types():
    expected = [
        ("ranges", pa.list_(pa.float32(), 667)),
        ("x", pa.float64()),
        ("y", pa.float64()),
        ("yaw", pa.float64()),
        ("bearing_deg", pa.float64()),
        ("goal_bearing_deg", pa.float64()),
        ("sector", pa.string()),
        ("decision", pa.string()),
        ("label", pa.string()),
        ("source", pa.string()),
        ("world_id", pa.string()),
        ("seed", pa.int64()),
        ("episode", pa.int64()),
        ("step", pa.int64()),
        ("format", pa.string()),
        ("safe", pa.list_(pa.bool_(), 3)),
        ("progress_m", pa.list_(pa.float32(), 3)),
        ("horizon", pa.int64()),
    ]
    assert [(f.name, f.type) for f in records.SCHEMA] == expected
    assert records.SCHEMA.metadata[b"selfnav.format"] == b"selfnav-records/2"


def test_shard_round_trips_and_is_an_ordinary_parquet_dataset(tmp_path):
    cols = _columns()
    path = records.write_shard(tmp_path, cols, "part-000000", stats={"decisions": 9})
    assert path == tmp_path / "part-000000.parquet"
    table = records.read_records(tmp_path)
    assert table.num_rows == 4
    assert table.column("format").to_pylist() == ["selfnav-records/2"] * 4
    np.testing.assert_array_equal(
        records.ranges_array(table), np.asarray(cols["ranges"], dtype=np.float32)
    )
    np.testing.assert_array_equal(table.column("x").to_numpy(), cols["x"])
    assert records.shard_stats(path) == {"decisions": 9}
    # pyarrow's own reader sees the same rows and skips the manifest and temp files.
    records.write_manifest(tmp_path, records.Manifest("w", "unsupervised", 0, 4, 4))
    (tmp_path / ".part-000001.parquet.tmp-1").write_bytes(b"partial")
    dataset = ds.dataset(tmp_path, format="parquet")
    assert dataset.to_table().num_rows == 4
    assert dataset.schema.field("ranges").type == pa.list_(pa.float32(), 667)


def test_write_leaves_no_temporary_file(tmp_path):
    records.write_shard(tmp_path, _columns(), "part-000000")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["part-000000.parquet"]


def test_failed_write_leaves_earlier_shards_and_no_temp(tmp_path, monkeypatch):
    records.write_shard(tmp_path, _columns(), "part-000000")

    def no_space(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(records.pq, "write_table", no_space)
    with pytest.raises(OSError, match="No space"):
        records.write_shard(tmp_path, _columns(), "part-000001")
    assert [p.name for p in tmp_path.iterdir()] == ["part-000000.parquet"]
    assert records.read_records(tmp_path).num_rows == 4


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"sector": "NE"}, "sector"),
        ({"decision": "BACK"}, "decision"),
        ({"label": "maybe"}, "label"),
        ({"source": "oracle"}, "source"),
        ({"ranges": np.zeros((4, 666))}, "ranges"),
        ({"x": np.array([0.0, np.nan, 0, 0])}, "finite"),
        ({"episode": np.array([0.5, 1, 2, 3])}, "integers"),
    ],
)
def test_bad_columns_are_refused_by_name(tmp_path, override, message):
    with pytest.raises(records.RecordError, match=message):
        records.write_shard(tmp_path, _columns(**override), "part-000000")


def test_unknown_or_missing_columns_are_refused():
    with pytest.raises(records.RecordError, match="unknown column"):
        records.make_table({**_columns(), "colour": 1})
    cols = _columns()
    del cols["world_id"]
    with pytest.raises(records.RecordError, match="world_id"):
        records.make_table(cols)


def test_truncated_shard_is_named_and_the_others_stay_readable(tmp_path):
    records.write_shard(tmp_path, _columns(), "part-000000")
    bad = records.write_shard(tmp_path, _columns(), "part-000001")
    bad.write_bytes(bad.read_bytes()[: len(bad.read_bytes()) // 2])
    with pytest.raises(records.RecordError, match=r"part-000001\.parquet"):
        records.read_records(tmp_path)
    assert records.read_shard(tmp_path / "part-000000.parquet").num_rows == 4
    report = records.check_shards(tmp_path)
    assert report[tmp_path / "part-000000.parquet"] is None
    assert "part-000001" in report[bad]


def test_corrupted_shard_is_named(tmp_path):
    good = records.write_shard(tmp_path, _columns(), "part-000000")
    bad = tmp_path / "part-000001.parquet"
    data = bytearray(good.read_bytes())
    data[8:4000] = b"\x00" * (4000 - 8)  # wreck the column chunks, keep the footer
    bad.write_bytes(bytes(data))
    with pytest.raises(records.RecordError, match=r"part-000001\.parquet"):
        records.read_records(tmp_path)
    garbage = tmp_path / "part-000002.parquet"
    garbage.write_bytes(b"not parquet at all")
    with pytest.raises(records.RecordError, match=r"part-000002\.parquet"):
        records.read_shard(garbage)


def test_a_shard_of_another_format_is_refused(tmp_path):
    import pyarrow.parquet as pq

    table = records.make_table(_columns()).replace_schema_metadata(
        {b"selfnav.format": b"selfnav-records/0"}
    )
    pq.write_table(table, tmp_path / "part-000000.parquet")
    with pytest.raises(records.RecordError, match="selfnav-records/0"):
        records.read_records(tmp_path)


def test_tables_from_other_writers_with_nullable_fields_are_accepted(tmp_path):
    table = records.make_table(_columns())
    loose = pa.Table.from_arrays(
        table.columns, schema=pa.schema([f.with_nullable(True) for f in records.SCHEMA])
    )
    records.write_shard(tmp_path, loose, "part-000000")
    assert records.read_records(tmp_path).num_rows == 4


def test_read_records_columns_and_empty_directory(tmp_path):
    assert records.read_records(tmp_path).num_rows == 0
    records.write_shard(tmp_path, _columns(), "part-000000")
    table = records.read_records(tmp_path, columns=["label", "sector"])
    assert table.column_names == ["label", "sector"]
    with pytest.raises(records.RecordError, match="unknown column"):
        records.read_records(tmp_path, columns=["colour"])
    with pytest.raises(records.RecordError, match="does not exist"):
        records.read_records(tmp_path / "missing")


def test_manifest_round_trip_and_mismatches(tmp_path):
    m = records.Manifest("abc", "unsupervised", 3, 100, 10, {"horizon": 5})
    records.write_manifest(tmp_path, m)
    assert records.read_manifest(tmp_path) == m
    other = records.Manifest("def", "unsupervised", 3, 100, 10, {"horizon": 5})
    assert m.mismatches(other) == ["world_id: 'abc' != 'def'"]
    (tmp_path / "_manifest.json").write_text(json.dumps({**json.loads(m.to_json()), "format": "x"}))
    with pytest.raises(records.RecordError, match="records format 'x'"):
        records.read_manifest(tmp_path)
    (tmp_path / "_manifest.json").write_text("{not json")
    with pytest.raises(records.RecordError, match="not a selfnav manifest"):
        records.read_manifest(tmp_path)


def test_folder_names_follow_sector_and_decision():
    table = records.make_table(_columns())
    assert records.folder_names(table).tolist() == ["N_LEFT", "E_LEFT", "S_LEFT", "W_LEFT"]
    assert len(vocabulary.FOLDERS) == 12 and vocabulary.FOLDERS[0] == "N_STRAIGHT"


def test_branching_labels_round_trip_and_version_1_shards_still_read(tmp_path):
    cols = _columns()
    safe = np.array([[True, False, True]] * 4)
    progress = np.where(safe, 1.5, np.nan)
    records.write_shard(tmp_path, {**cols, "safe": safe, "progress_m": progress, "horizon": 5}, "b")
    # A shard as selfnav 0.x wrote it: the version-1 columns and metadata only.
    old = records.make_table(cols).select(list(records.SCHEMA_V1.names))
    at = old.schema.get_field_index("format")
    old = old.set_column(at, "format", pa.array(["selfnav-records/1"] * 4))
    old = pa.Table.from_arrays(old.columns, schema=records.SCHEMA_V1)
    pa_parquet.write_table(old, tmp_path / "a.parquet")
    table = records.read_records(tmp_path)
    assert table.schema.names == list(records.COLUMNS)
    assert table.column("safe").to_pylist() == [None] * 4 + [[True, False, True]] * 4
    assert table.column("horizon").to_pylist() == [None] * 4 + [5] * 4
    assert table.column("format").to_pylist()[:1] == ["selfnav-records/1"]
    assert records.read_records(tmp_path, columns=["safe"]).column("safe").null_count == 4
    with pytest.raises(records.RecordError, match="NaN exactly"):
        records.make_table({**cols, "safe": safe, "progress_m": np.ones((4, 3)), "horizon": 5})
    with pytest.raises(records.RecordError, match="go together"):
        records.make_table({**cols, "safe": safe})
