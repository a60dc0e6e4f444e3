"""A lidar as a real scanner sees: its beam pattern, skew while moving, range errors.

One place for the order the lidar realism is applied in, so the simulator and the
collectors scan alike: cast (the URG-04LX's own beams when asked, skewed along
the motion when the scan takes time), resample onto the configured beams, the
plain lidar's own noise model, then :func:`selfnav.sim.realism.range_errors` (which
resamples and adds the noise in one pass when the plain model is off).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from selfnav.frames import yaw_to_bearing_deg
from selfnav.sim.lidar import Lidar
from selfnav.sim.movers import MoverField, MoverLidar, lidar_for
from selfnav.sim.nearest import grid_clearance
from selfnav.sim.realism import (
    LidarRealism,
    Realism,
    compass_errors_deg,
    nearest_beams,
    range_errors,
    urg_config,
)
from selfnav.sim.skew import skewed_scans
from selfnav.sim.world import World


class RealLidar:
    """Scans with lidar realism applied; every draw comes from the caller's generator.

    Args:
        lidar: the configured (ideal) lidar, whose beams the scans come out on.
        realism: the lidar realism.
        period_s: how long a move lasts (velocities are per move).
        movers: the world's moving obstacles, if any (seen where they are at scan time;
            a skewed scan sees them from the pose it ends at).
    """

    def __init__(
        self,
        lidar: Lidar,
        realism: LidarRealism,
        period_s: float,
        movers: MoverField | None = None,
    ) -> None:
        self.lidar = lidar
        self.realism = realism
        self.period_s = period_s
        self._cast = lidar
        self._index: NDArray[np.intp] | None = None
        if realism.urg_beams:
            urg = urg_config(lidar.config)
            self._cast = lidar_for(lidar.obstacles, urg, movers)
            self._index = nearest_beams(urg, lidar.config)

    @property
    def scan_time_s(self) -> float:
        return self.realism.scan_time_ms / 1000.0

    def scan_many(
        self,
        poses: NDArray[np.float64],
        rng: np.random.Generator,
        velocity: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Scans (n, beams) ending at poses (n, 3), taken while driving ``velocity``
        (n, 2) ``[linear_m, angular_rad]`` per move (None: standing still)."""
        poses = np.ascontiguousarray(poses, dtype=np.float64)
        if velocity is not None and self.scan_time_s > 0:
            ranges = skewed_scans(self._cast, poses, velocity, self.scan_time_s, self.period_s)
            if isinstance(self._cast, MoverLidar):
                for row, (x, y, yaw) in zip(ranges, poses, strict=True):
                    self._cast.overlay(row, x, y, yaw)
        else:
            ranges = self._cast.scan_many(poses)
        index = self._index
        c = self.lidar.config
        if c.noise or c.dropout_prob > 0:  # the plain lidar's own model comes first
            if index is not None:
                ranges, index = np.ascontiguousarray(ranges[:, index]), None
            ranges = self.lidar.add_noise(ranges, rng)
        return range_errors(ranges, self.realism, c, rng, index)


#: Rows scanned per compiled call by :func:`real_readings` (bounds memory).
SCAN_BLOCK = 4096


def real_readings(
    world: World,
    poses: NDArray[np.float64],
    realism: Realism,
    rng: np.random.Generator | None,
    period_s: float,
    motion: NDArray[np.float64] | None = None,
    lidar: Lidar | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """Scans (n, beams) and compass bearings (n,) read at poses (n, 3), as a robot with
    ``realism`` reads them: exactly when it is off; else with its lidar errors (the scans
    skewed along ``motion``, (n, 2) ``[linear_m, angular_rad]`` per move of ``period_s``,
    when given) and compass errors, all drawn from ``rng``, scans first.
    """
    lidar = lidar or Lidar(world.obstacles)
    # The realistic lidar and the generator every error is drawn from.
    noisy: tuple[RealLidar, np.random.Generator] | None = None
    if realism.active:
        if rng is None:
            raise ValueError("readings with realism need a generator to draw errors from")
        noisy = (RealLidar(lidar, realism.lidar, period_s), rng)
    n = len(poses)
    ranges = np.empty((n, lidar.config.beams), dtype=np.float32)
    for start in range(0, n, SCAN_BLOCK):
        block = poses[start : start + SCAN_BLOCK]
        if noisy is None:
            ranges[start : start + len(block)] = lidar.scan_many(block)
        else:
            arrival = None if motion is None else motion[start : start + SCAN_BLOCK]
            ranges[start : start + len(block)] = noisy[0].scan_many(block, noisy[1], arrival)
    bearings = yaw_to_bearing_deg(poses[:, 2]) if n else np.empty(0)
    if noisy is not None and realism.compass.active and n:
        clearance = grid_clearance(world.obstacles, poses[:, :2])
        errors = compass_errors_deg(realism.compass, poses[:, :2], clearance, noisy[1])
        bearings = (bearings + errors) % 360.0
    return ranges, bearings
