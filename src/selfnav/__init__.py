"""selfnav: a robot that trains its own lidar navigation controller.

The public API in one place; see the README for a tour.
"""

from selfnav.compass import CompassConfig
from selfnav.controllers.registry import load_controller
from selfnav.decision import Decision
from selfnav.frames import Pose, Sector, heading_offset_deg, sector_of, yaw_to_bearing_deg
from selfnav.images import augment, downsample, scan_to_image
from selfnav.kinematics import Move, RobotConfig
from selfnav.lidar import Lidar, LidarConfig
from selfnav.simulator import Simulator, StepResult
from selfnav.world import Box, StartZone, World, WorldError
from selfnav.worldgen import ArenaConfig

__version__ = "0.1.0"

__all__ = [
    "ArenaConfig",
    "Box",
    "CompassConfig",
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
