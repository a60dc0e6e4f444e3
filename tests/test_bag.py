"""rosbag2 export of a simulated run and import of a driven one, without ROS."""

import numpy as np
import pyarrow.dataset as ds
import pytest

pytest.importorskip("rosbags", reason="the bag extra: pip install selfnav[bag]")
pytest.importorskip("mcap", reason="the bag extra: pip install selfnav[bag]")

from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosmsgs import laserscan

from selfnav import LidarConfig, Simulator, World
from selfnav.cli import main
from selfnav.controllers import GreedyController
from selfnav.evaluation.rollout import drive
from selfnav.ros.bag import BagError, export_run, read_driven

TYPES = get_typestore(Stores.ROS2_HUMBLE)


@pytest.fixture(scope="module")
def run():
    world = World.generate(seed=0)
    sim = Simulator(world, seed=1, lidar=LidarConfig(dropout_prob=0.02))
    return drive(sim, GreedyController(), 40)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_exported_bag_reads_back_with_rosbags_and_keeps_inf_and_nan(run, tmp_path, storage):
    bag = export_run(run, tmp_path / "bag", storage)
    with AnyReader([bag], default_typestore=TYPES) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        scans = [
            reader.deserialize(raw, c.msgtype).ranges
            for c, _, raw in reader.messages()
            if c.topic == "/scan"
        ]
    assert topics == {"/scan": 40, "/imu": 40, "/pose": 40, "/cmd_vel": 80, "/selfnav/decision": 40}
    scans = np.array(scans)
    assert np.isnan(scans).any() and np.isposinf(scans).any()
    np.testing.assert_array_equal(scans, run.scans)  # NaN == NaN here


def test_exported_mcap_reads_with_the_mcap_package(run, tmp_path):
    bag = export_run(run, tmp_path / "bag", "mcap")
    (path,) = bag.glob("*.mcap")
    with path.open("rb") as handle:
        summary = make_reader(handle).get_summary()
    counts = {
        summary.channels[k].topic: v for k, v in summary.statistics.channel_message_counts.items()
    }
    assert counts["/scan"] == 40 and counts["/cmd_vel"] == 80
    assert {s.name for s in summary.schemas.values()} >= {"sensor_msgs/msg/LaserScan"}


def test_import_turns_driven_moves_into_human_records(run, tmp_path):
    export_run(run, tmp_path / "bag", "mcap")
    assert main(["bag", "import", str(tmp_path / "bag"), "--out", str(tmp_path / "data")]) == 0
    table = ds.dataset(tmp_path / "data", format="parquet").to_table()
    assert table.num_rows == 40
    assert set(table.column("source").to_pylist()) == {"human"}
    assert table.column("decision").to_pylist() == [
        ["STRAIGHT", "LEFT", "RIGHT"][d - 1] for d in run.decisions
    ]
    np.testing.assert_allclose(table.column("x").to_numpy(), run.starts[:, 0])
    ranges = np.array(table.column("ranges").to_pylist(), dtype=np.float32)
    np.testing.assert_array_equal(ranges, run.scans)


def _bag(path, scans, with_imu=True):
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        scan_conn = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TYPES)
        for i, msg in enumerate(scans):
            writer.write(scan_conn, i + 1, TYPES.serialize_cdr(msg, msg.__msgtype__))
        if not with_imu:
            return path
        writer.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=TYPES)
        writer.add_connection("/cmd_vel", "geometry_msgs/msg/Twist", typestore=TYPES)
    return path


def test_a_bag_without_the_needed_topics_is_refused_by_name(tmp_path):
    bag = _bag(tmp_path / "bag", [laserscan(np.ones(5), -0.1, 0.05)], with_imu=False)
    with pytest.raises(BagError, match=r"missing topic\(s\) \['/imu', '/cmd_vel'\]"):
        read_driven(bag)
    assert main(["bag", "import", str(bag), "--out", str(tmp_path / "d")]) == 2


def test_laserscans_of_varying_geometry_are_refused(tmp_path):
    bag = _bag(
        tmp_path / "bag", [laserscan(np.ones(5), -0.1, 0.05), laserscan(np.ones(7), -0.15, 0.05)]
    )
    with pytest.raises(BagError, match="geometry changes"):
        read_driven(bag)


def test_export_cli_refuses_an_existing_bag_and_a_missing_run(run, tmp_path):
    run.save(tmp_path / "run.npz")
    assert main(["bag", "export", str(tmp_path), "--out", str(tmp_path / "b")]) == 0
    assert main(["bag", "export", str(tmp_path), "--out", str(tmp_path / "b")]) == 2
    assert main(["bag", "export", str(tmp_path / "nope.npz"), "--out", str(tmp_path / "c")]) == 2
