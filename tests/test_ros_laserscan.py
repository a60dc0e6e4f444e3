"""LaserScan messages become the model's 667-beam scan, whatever layout the lidar has."""

import math

import numpy as np
import pytest
from rosmsgs import URG_ANGLE_MAX, URG_ANGLE_MIN, URG_BEAMS, imu, laserscan

from selfnav import LidarConfig, Simulator, World
from selfnav.controllers import GreedyController
from selfnav.ros.heading import imu_bearing_deg
from selfnav.ros.laserscan import ScanError, clean_ranges, laserscan_to_ranges, scan_geometry
from selfnav.sim.lidar import Lidar

MODEL = LidarConfig()


def test_the_models_own_layout_passes_through_unchanged():
    ranges = np.linspace(0.5, 5.0, MODEL.beams)
    ranges[[3, 7]] = np.inf
    msg = laserscan(ranges, MODEL.angle_min, MODEL.angle_increment)
    out = laserscan_to_ranges(msg)
    np.testing.assert_array_equal(out, ranges.astype(np.float32).astype(np.float64))


def test_urg_quirks_become_rep117_values():
    raw = np.array([0.0, np.nan, 0.005, 0.5, 7.0, np.inf, -np.inf])
    cleaned = clean_ranges(raw, range_min=0.02, range_max=5.6)
    assert np.isnan(cleaned[:3]).all()  # raw 0, NaN, and an error code below range_min
    assert cleaned[3] == 0.5
    assert cleaned[4] == np.inf and cleaned[5] == np.inf
    assert cleaned[6] == -np.inf


def test_beams_outside_the_lidars_view_are_invalid():
    narrow = np.full(181, 2.0)  # a 180-degree scanner
    msg = laserscan(narrow, -math.pi / 2, math.pi / 180)
    out = laserscan_to_ranges(msg)
    angles = MODEL.angles()
    inside = np.abs(angles) <= math.pi / 2
    assert np.all(out[inside] == 2.0)
    assert np.isnan(out[np.abs(angles) > math.pi / 2 + math.pi / 360]).all()


@pytest.mark.parametrize(
    ("ranges", "angle_min", "increment", "angle_max", "problem"),
    [
        ([], -1.0, 0.01, -1.0, "no ranges"),
        ([1.0, 2.0, 3.0], -1.0, 0.0, 1.0, "angle_increment is 0"),
        ([1.0] * 10, -1.0, 0.01, 1.0, "angles disagree"),
        ([1.0] * 10, math.nan, 0.01, 1.0, "not finite"),
    ],
)
def test_inconsistent_scans_are_refused_with_the_reason(
    ranges, angle_min, increment, angle_max, problem
):
    msg = laserscan(ranges, angle_min, increment, angle_max=angle_max)
    with pytest.raises(ScanError, match=problem):
        scan_geometry(msg)


def _urg_scan(world: World, pose: np.ndarray) -> np.ndarray:
    """The scene as a URG-04LX publishes it: 683 beams from -2.086 to +2.092 rad."""
    fov = URG_ANGLE_MAX - URG_ANGLE_MIN
    centre = (URG_ANGLE_MAX + URG_ANGLE_MIN) / 2
    urg = Lidar(world.obstacles, LidarConfig(beams=URG_BEAMS, fov_deg=math.degrees(fov)))
    return urg.scan(pose[0], pose[1], pose[2] + centre)


def test_a_real_urg_layout_and_the_simulated_scan_give_the_same_decisions():
    world = World.generate(seed=0)
    sim = Simulator(world, seed=0)
    controller = GreedyController()
    rng = np.random.default_rng(5)
    same = scenes = 0
    while scenes < 60:
        pose = np.array([rng.uniform(1, 19), rng.uniform(1, 99), rng.uniform(-math.pi, math.pi)])
        if not world.is_free(pose):
            continue
        scenes += 1
        bearing = (90 - math.degrees(pose[2])) % 360
        simulated = sim.scan_many(pose[None])[0]
        inc = (URG_ANGLE_MAX - URG_ANGLE_MIN) / (URG_BEAMS - 1)
        real = laserscan_to_ranges(
            laserscan(_urg_scan(world, pose), URG_ANGLE_MIN, inc, angle_max=URG_ANGLE_MAX)
        )
        same += controller.decide(simulated, bearing) == controller.decide(real, bearing)
    assert same == scenes


def test_imu_orientation_gives_the_compass_bearing():
    assert imu_bearing_deg(imu(math.pi / 2)) == pytest.approx(0.0)  # facing north
    assert imu_bearing_deg(imu(0.0)) == pytest.approx(90.0)  # facing east
    assert imu_bearing_deg(imu(math.pi)) == pytest.approx(270.0)


def test_an_imu_without_orientation_or_a_unit_quaternion_is_refused():
    msg = imu(0.3)
    msg.orientation_covariance[0] = -1.0
    with pytest.raises(ValueError, match="no orientation"):
        imu_bearing_deg(msg)
    msg = imu(0.3)
    msg.orientation.w *= 1.01
    with pytest.raises(ValueError, match="not a unit quaternion"):
        imu_bearing_deg(msg)
