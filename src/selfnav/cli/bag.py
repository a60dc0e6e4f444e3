"""``selfnav bag``: rosbag2 export of a simulated run, and import of a driven one."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from selfnav import atomic
from selfnav.cli.args import finite, run_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bag",
        help="write a run as a rosbag2, or turn a recorded bag into records",
        description="rosbag2 (MCAP or SQLite 3) through the rosbags library; no ROS install "
        "is needed.",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    export = verbs.add_parser(
        "export",
        help="write a simulated run as a bag",
        description="Write a run (a directory with run.npz, or the .npz itself) as /scan, "
        "/imu, /pose, /cmd_vel and /selfnav/decision, openable by Foxglove and ros2 bag play.",
    )
    export.add_argument("run", type=Path, metavar="RUN", help="run directory or run.npz")
    export.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="BAG",
        help="bag directory to create (must not exist)",
    )
    export.add_argument(
        "--storage",
        choices=("mcap", "sqlite3"),
        default="mcap",
        help="rosbag2 storage plugin (default mcap)",
    )
    export.set_defaults(func=run_export)
    imp = verbs.add_parser(
        "import",
        help="turn a recorded bag into human-driven records",
        description="Read LaserScan, IMU heading and cmd_vel from a bag and write the driven "
        "moves as selfnav records with source 'human' (a supervised dataset).",
    )
    imp.add_argument("bag", type=Path, metavar="BAG", help="bag directory or file")
    imp.add_argument("--out", type=Path, required=True, metavar="DATA", help="records directory")
    imp.add_argument(
        "--goal-bearing",
        type=finite,
        default=0.0,
        metavar="DEG",
        help="goal bearing the driver headed for (default 0: north)",
    )
    imp.add_argument("--scan-topic", default="/scan")
    imp.add_argument("--imu-topic", default="/imu")
    imp.add_argument("--cmd-topic", default="/cmd_vel")
    imp.add_argument("--pose-topic", default="/pose")
    imp.set_defaults(func=run_import)


def run_export(args: argparse.Namespace) -> int:
    from selfnav.evaluation.rollout import Trajectory
    from selfnav.ros.bag import export_run

    source = run_file(args.run)
    if args.out.exists():
        raise ValueError(f"{args.out} exists already; choose a new bag directory")
    run = Trajectory.load(source)
    # Written in a hidden folder beside --out (under its own name, which the bag's files
    # are named after), then renamed: a failure leaves no half bag.
    scratch = atomic.temporary_name(args.out)
    scratch.mkdir(parents=True)
    try:
        export_run(run, scratch / args.out.name, args.storage)
        bag = atomic.publish_directory(scratch / args.out.name, args.out)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"wrote {bag} ({args.storage})")
    return 0


def run_import(args: argparse.Namespace) -> int:
    from selfnav.ros.bag import import_bag

    shard = import_bag(
        args.bag,
        args.out,
        args.goal_bearing,
        scan_topic=args.scan_topic,
        imu_topic=args.imu_topic,
        cmd_topic=args.cmd_topic,
        pose_topic=args.pose_topic,
    )
    print(f"wrote {shard}")
    return 0
