"""Closed loop on a real DDS graph: ``selfnav-ros`` drives ``selfnav-ros-sim`` to the goal.

Two processes talk only through ROS topics: the simulator publishes scan, imu, odom,
bumper and /clock, the navigator answers on cmd_vel. The simulator runs in lockstep:
it steps its clock (0.2 s a step) once the navigator has answered the step and each
scan, so the run is as fast as the two processes can talk (a ~750 s drive up the
default arena in about 20 s here) and the same on a loaded machine as on a quiet one:
no timing jitter decides a collision. It then makes exactly the decisions that
``Simulator.step`` makes, which the VFH run checks through the recorded bag.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from rosgraph import NodeProcess, Probe, odom_pose, require_ros

from selfnav import Pose, Simulator, World, load_controller
from selfnav.cli import main as selfnav_main
from selfnav.data.records import read_records

require_ros()

from nav_msgs.msg import Odometry
from std_msgs.msg import Bool

pytestmark = [pytest.mark.ros, pytest.mark.slow]

STEP_HZ = 5.0
SIM = {
    "lockstep": True,
    "clock_rate_hz": STEP_HZ,
    "scan_rate_hz": STEP_HZ,
    "imu_rate_hz": STEP_HZ,
    "odom_rate_hz": STEP_HZ,
    # A loaded machine can keep the navigator past the default 1 s; the simulator would
    # then step on without it and apply the late answer a step later.
    "lockstep_timeout_s": 20.0,
}
#: The navigator ticks once a simulated step, so it answers every step.
NAV = {"use_sim_time": True, "rate_hz": STEP_HZ}
#: About 230 decisions of 3.2 s take the robot up the 100 m arena: ~750 s. Twice that
#: bounds a run that wanders; the wall-clock limit only ends a hung one.
SIM_TIME_LIMIT_S = 1500.0
WALL_TIMEOUT_S = 300.0


@dataclass
class Outcome:
    arrived: bool
    bumped: bool
    sim_time_s: float
    wall_s: float
    logs: str


def _wait_for(node: NodeProcess, text: str, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while text not in node.log():
        assert node.running() and time.monotonic() < end, node.log()
        time.sleep(0.05)


def drive_to_goal(
    tmp_path: Path, world: World, controller: str, bag: Path | None = None
) -> Outcome:
    """Run the simulator and the navigator (and a recorder) in the default arena until
    the goal end, a contact, or the time limit; then stop them all with SIGINT."""
    at_goal = Simulator(world, seed=0).at_goal
    probe = Probe("referee")
    odom = probe.listen(Odometry, "odom")
    bumper = probe.listen(Bool, "bumper")
    nodes = [NodeProcess("sim_node", tmp_path / "sim.log", **SIM)]
    try:
        if bag is not None:
            nodes.append(NodeProcess("record", tmp_path / "rec.log", out=str(bag)))
            _wait_for(nodes[-1], "recording")  # before the first decision
        nodes.append(NodeProcess("node", tmp_path / "nav.log", controller=controller, **NAV))

        def sim_time() -> float:
            stamp = odom[-1][1].header.stamp
            return stamp.sec + stamp.nanosec * 1e-9

        def done() -> bool:
            if not odom:
                return False
            if any(m.data for _, m in bumper) or sim_time() > SIM_TIME_LIMIT_S:
                return True
            return at_goal(Pose(*odom_pose(odom[-1][1])))

        start = time.monotonic()
        probe.spin_until(done, WALL_TIMEOUT_S)
        wall = time.monotonic() - start
        statuses = [node.stop(signal.SIGINT) for node in reversed(nodes)]
    finally:
        for node in nodes:
            node.kill()
        probe.close()
    logs = "\n".join(node.log()[-3000:] for node in nodes)
    assert statuses == [0] * len(nodes), logs
    return Outcome(
        arrived=bool(odom) and at_goal(Pose(*odom_pose(odom[-1][1]))),
        bumped=any(m.data for _, m in bumper),
        sim_time_s=sim_time() if odom else 0.0,
        wall_s=wall,
        logs=logs,
    )


def _check(outcome: Outcome) -> None:
    assert outcome.arrived and not outcome.bumped, outcome
    assert outcome.sim_time_s <= SIM_TIME_LIMIT_S
    assert "reached the goal end" in outcome.logs and "0 contacts" in outcome.logs
    assert "Traceback" not in outcome.logs


def _simulated_run(world: World, controller: str) -> tuple[list[str], np.ndarray]:
    """The decisions the same controller makes with ``Simulator.step`` until the goal
    end, and the (x, y) it makes each one at."""
    sim, c = Simulator(world, seed=0), load_controller(controller)
    names, where = [], []
    for _ in range(1000):
        where.append((sim.pose.x, sim.pose.y))
        result = sim.step(c.decide(sim.scan(), sim.bearing_deg, 0.0))
        names.append(result.decision.name)
        if result.reached_goal or result.collided:
            break
    return names, np.array(where)


def test_vfh_drives_the_simulated_robot_to_the_goal_end_and_the_bag_becomes_records(
    tmp_path, default_world
):
    bag = tmp_path / "recorded"
    outcome = drive_to_goal(tmp_path, default_world, "vfh", bag=bag)
    _check(outcome)
    data = tmp_path / "data"
    assert selfnav_main(["bag", "import", str(bag), "--out", str(data)]) == 0
    records = read_records(data)
    assert set(records.column("source").to_pylist()) == {"human"}
    # the graph made the very decisions Simulator.step makes, at the same poses: one
    # record each, from the start zone to the goal end
    decisions, where = _simulated_run(default_world, "vfh")
    recorded = records.column("decision").to_pylist()
    xy = np.column_stack([records.column("x").to_numpy(), records.column("y").to_numpy()])
    n = len(decisions)
    assert recorded[:n] == decisions
    np.testing.assert_allclose(xy[:n], where, atol=1e-6)
    # the navigator may decide once more before the referee stops the graph, and then
    # only from the goal end
    at_goal = Simulator(default_world, seed=0).at_goal
    assert len(recorded) - n <= 1, recorded[n:]
    assert all(at_goal(Pose(float(x), float(y), 0.0)) for x, y in xy[n:]), xy[n:]


@pytest.fixture(scope="module")
def onnx_model(tmp_path_factory):
    """A CNN trained here on expert data (about 15 s), exported to ONNX."""
    root = tmp_path_factory.mktemp("onnx")
    quiet = ["--quiet"]
    collect = ["collect", "--mode", "expert", "--good", "12000", "--out", str(root / "data")]
    assert selfnav_main(collect + quiet) == 0
    train = ["train", str(root / "data"), "--image", "2x67", "--source", "expert"]
    train += ["--profile", "quick", "--per-decision", "2500", "--out", str(root / "model")]
    assert selfnav_main(train + quiet) == 0
    assert selfnav_main(["export", str(root / "model"), "--onnx", str(root / "m.onnx")]) == 0
    return root / "m.onnx"


def test_a_trained_onnx_model_drives_the_simulated_robot_to_the_goal_end(
    tmp_path, default_world, onnx_model
):
    _check(drive_to_goal(tmp_path, default_world, str(onnx_model)))
