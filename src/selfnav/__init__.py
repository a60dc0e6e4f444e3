"""selfnav: a robot that trains its own lidar navigation controller.

The public API in one place; see the README for a tour.
"""

# First, as numba picks a kernel's cache folder when it decorates it.
import selfnav.kernel_cache  # noqa: F401  # isort: split
from selfnav._version import __version__
from selfnav.controllers.base import Controller
from selfnav.controllers.registry import load_controller
from selfnav.data.images import augment, downsample, scan_to_image
from selfnav.decision import Decision
from selfnav.frames import Pose, Sector, heading_offset_deg, sector_of, yaw_to_bearing_deg
from selfnav.sim.compass import CompassConfig
from selfnav.sim.kinematics import Move, RobotConfig
from selfnav.sim.lidar import Lidar, LidarConfig
from selfnav.sim.simulator import Simulator, StepResult
from selfnav.sim.world import Box, StartZone, World, WorldError
from selfnav.sim.worldgen import ArenaConfig

__all__ = [
    "ArenaConfig",
    "Box",
    "CompassConfig",
    "Controller",
    "Decision",
    "Lidar",
    "LidarConfig",
    "Move",
    "Pose",
    "RobotConfig",
    "Sector",
    "Simulator",
    "StartZone",
    "StepResult",
    "World",
    "WorldError",
    "__version__",
    "augment",
    "downsample",
    "heading_offset_deg",
    "load_controller",
    "scan_to_image",
    "sector_of",
    "yaw_to_bearing_deg",
]
