"""The simulator: one robot in one world, stepping by decisions and scanning.

It holds the robot's pose and its own seeded ``numpy.random.Generator``; every
random draw (reset zone and yaw, sensor noise) comes from it, so a seed fixes a
run. Batch forms scan or move many poses in one compiled call, which is what
makes data collection fast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from selfnav.decision import Decision
from selfnav.frames import Pose, bearing_to_yaw, goal_direction
from selfnav.sim.collision import rectangle_clearance, sweep_many
from selfnav.sim.compass import CompassConfig, read_bearing_deg
from selfnav.sim.goals import arrival_fraction, bearing_to_point_deg
from selfnav.sim.kinematics import Move, RobotConfig, advance
from selfnav.sim.lidar import LidarConfig
from selfnav.sim.movers import MOVER_STEP_M, MoverField, lidar_for
from selfnav.sim.real_lidar import RealLidar
from selfnav.sim.realism import Realism, disturbance_deg, slipped
from selfnav.sim.shapes import Goal, WorldError
from selfnav.sim.skew import deskew
from selfnav.sim.usability import check_usable, zone_room
from selfnav.sim.world import World

#: The robot "reaches the goal end" within this distance of the far wall, metres.
GOAL_MARGIN_M = 1.0


@dataclass(frozen=True)
class StepResult:
    """What one decision did.

    Attributes:
        decision: the move executed.
        start: pose before the move.
        pose: pose after it: the end of the arc, or the point of first contact.
        collided: whether the bumper touched anything anywhere along the arc.
        path_length_m: distance the robot centre actually travelled.
        reached_goal: whether the robot ended within the goal margin of the far wall, or
            (with a goal point) stopped on coming within its tolerance.
    """

    decision: Decision
    start: Pose
    pose: Pose
    collided: bool
    path_length_m: float
    reached_goal: bool


class Simulator:
    """A differential-drive robot with a lidar and a compass in a static world.

    ``realism`` (a :class:`~selfnav.sim.realism.Realism` or a profile name: ``none``,
    ``urg04lx``, ``harsh``) makes :meth:`scan`, :meth:`bearing_deg` and :meth:`step`
    behave like a real robot's; the batch forms :meth:`step_many` stay exact, and
    :meth:`scan_many` applies the lidar part (as from a robot standing still).
    With a scan that takes time (``scan_time_ms``), :meth:`scan` is skewed along the
    command the robot was driving; ``deskew`` undoes that from odometry (the
    commanded arc) before the scan is returned, as a controller's input would be.

    ``goal`` (default: the world's own ``goal``) is a goal point: the robot then
    steers for the bearing to it (:meth:`target_bearing_deg`) and a move stops where
    the robot comes within its tolerance (:mod:`selfnav.sim.goals`). Without one the
    goal is ``goal_bearing_deg``, reached at the far wall, as in the paper.
    """

    def __init__(
        self,
        world: World,
        seed: int | None = None,
        *,
        robot: RobotConfig | None = None,
        lidar: LidarConfig | None = None,
        compass: CompassConfig | None = None,
        goal_bearing_deg: float = 0.0,
        goal_margin_m: float = GOAL_MARGIN_M,
        realism: Realism | str | None = None,
        deskew: bool = False,
        goal: Goal | None = None,
    ) -> None:
        if not math.isfinite(goal_bearing_deg):
            raise ValueError(f"goal_bearing_deg must be finite, got {goal_bearing_deg!r}")
        self.world = world
        self.robot = robot or RobotConfig()
        self._bumper = self.robot.bumper_array()
        self.movers = MoverField(world.movers, world.obstacles) if world.movers else None
        self.lidar = lidar_for(world.obstacles, lidar, self.movers)
        self.realism = Realism.parse(realism)
        self._real = RealLidar(
            self.lidar, self.realism.lidar, self.robot.decision_period_s, self.movers
        )
        self.deskew = bool(deskew)
        # The command driving the wheels (slipped) and what odometry measures of it.
        self._driving = np.zeros(2)
        self._odometry = np.zeros(2)
        self.compass = compass or CompassConfig()
        self.goal_bearing_deg = float(goal_bearing_deg)
        self.goal_margin_m = goal_margin_m
        self.goal_point: Goal | None = goal if goal is not None else world.goal
        self.rng = np.random.default_rng(seed)
        self._moves = self.robot.move_table()
        gx, gy = goal_direction(self.goal_bearing_deg)
        corners = np.array(
            [[0, 0], [world.width, 0], [0, world.length], [world.width, world.length]]
        )
        self._goal_axis = (gx, gy)
        self._goal_limit = float((corners @ np.array([gx, gy])).max()) - goal_margin_m
        check_usable(world, self.robot)
        # The first start zone's centre, or the grid point nearest it with room to stand.
        x, y = zone_room(world, world.start_zones[0], self.robot)[0]
        self._pose = self._checked(Pose(float(x), float(y), bearing_to_yaw(self.goal_bearing_deg)))

    # -- state ---------------------------------------------------------------
    @property
    def pose(self) -> Pose:
        """The robot's true pose (what the beacon system measures on the real robot)."""
        return self._pose

    @property
    def bearing_deg(self) -> float:
        """A magnetometer reading: compass bearing, degrees CW from north, maybe noisy.

        With compass realism, also its noise, bias and the disturbance near obstacles.
        """
        bearing = read_bearing_deg(self._pose.yaw, self.compass, self.rng)
        c = self.realism.compass
        if not c.active:
            return bearing
        p = self._pose
        error = c.bias_deg + (self.rng.normal(0.0, c.noise_std_deg) if c.noise_std_deg else 0.0)
        if c.disturbance_deg > 0:
            clearance = float(self.world.clearance(np.array([[p.x, p.y]]))[0])
            error += float(disturbance_deg(c, p.x, p.y, clearance))
        return (bearing + error) % 360.0

    def fits(self, pose: Pose) -> bool:
        """Whether the robot's bumper fits at ``pose`` without touching anything."""
        if self.robot.bumper == "circle":
            return self.world.is_free(pose, self.robot.bumper_radius_m)
        o = self.world.obstacles
        half_length, half_width = self._bumper[2], self._bumper[3]
        gap = rectangle_clearance(
            pose.x, pose.y, pose.yaw, half_length, half_width, o.polygons, o.centres, o.radii
        )
        return gap > 0.0

    def _checked(self, pose: Pose) -> Pose:
        if not self.fits(pose):
            raise ValueError(
                f"pose ({pose.x:.3f}, {pose.y:.3f}) is not free: the bumper would touch a box "
                "or wall there, or it lies outside the arena"
            )
        return pose

    def reset(self, pose: Pose | None = None) -> Pose:
        """Put the robot at ``pose``, or in a random start zone with a random yaw.

        A random reset picks a zone uniformly, a point uniformly inside its disk
        where the bumper fits, and a yaw uniformly in [-pi, pi).
        """
        self._driving, self._odometry = np.zeros(2), np.zeros(2)
        if pose is not None:
            self._pose = self._checked(pose)
            return self._pose
        zones = self.world.start_zones
        for _ in range(1000):
            zone = zones[self.rng.integers(len(zones))]
            radius = zone.r * math.sqrt(self.rng.random())
            angle = self.rng.uniform(-math.pi, math.pi)
            yaw = self.rng.uniform(-math.pi, math.pi)
            candidate = Pose(
                zone.x + radius * math.cos(angle), zone.y + radius * math.sin(angle), yaw
            )
            if self.fits(candidate) and self._clear_of_movers(candidate):
                self._pose = candidate
                return candidate
        raise WorldError("no start zone has room for the robot's bumper")

    def _clear_of_movers(self, pose: Pose) -> bool:
        if self.movers is None:
            return True
        return self.movers.gap(pose.x, pose.y, pose.yaw, self._bumper) > MOVER_STEP_M

    # -- sensing -------------------------------------------------------------
    def scan(self) -> NDArray[np.float64]:
        """A lidar scan from the current pose: (beams,) metres, REP 117 encoded."""
        p = self._pose
        if not self.realism.lidar.active:
            return self.lidar.scan(p.x, p.y, p.yaw, self.rng)
        ranges = self._real.scan_many(np.array([[p.x, p.y, p.yaw]]), self.rng, self._driving[None])
        if not self.deskew:
            return ranges[0]
        period = self.robot.decision_period_s
        odometry = (float(self._odometry[0]), float(self._odometry[1]))
        return deskew(ranges[0], self.lidar.config, odometry, self._real.scan_time_s, period)

    def scan_many(self, poses: ArrayLike) -> NDArray[np.float64]:
        """Scans (n, beams) from poses (n, 3) ``[x, y, yaw]``; the robot does not move."""
        poses = np.asarray(poses, dtype=np.float64)
        if not self.realism.lidar.active:
            return self.lidar.scan_many(poses, self.rng)
        return self._real.scan_many(poses, self.rng)

    # -- motion --------------------------------------------------------------
    def target_bearing_deg(self, pose: Pose | None = None) -> float:
        """The bearing to steer for from ``pose`` (default: the robot's): to the goal point
        when there is one, else the goal bearing."""
        g = self.goal_point
        if g is None:
            return self.goal_bearing_deg
        p = pose or self._pose
        return bearing_to_point_deg(p.x, p.y, g.x, g.y)

    def at_goal(self, pose: Pose) -> bool:
        """Whether ``pose`` is within the goal point's tolerance, or (without one) within
        the goal margin of the far wall along the goal bearing."""
        if self.goal_point is not None:
            g = self.goal_point
            return math.hypot(pose.x - g.x, pose.y - g.y) <= g.r
        gx, gy = self._goal_axis
        return gx * pose.x + gy * pose.y >= self._goal_limit

    def step(self, decision: Decision | int | str) -> StepResult:
        """Drive one decision's arc; stop at the first contact if there is one.

        With actuation latency the previous command drives the move's first
        ``latency`` and this one the rest; both pieces are swept.
        """
        decision = Decision.parse(decision)
        start = self._pose
        nominal = self._moves[int(decision)]
        move = slipped(nominal, self.realism.motion, self.rng)
        late = self.realism.motion.latency_ms / 1000.0 / self.robot.decision_period_s
        # the control loops each piece lasts (movers move on by loops); at least one each
        first = min(max(round(late * self.robot.loops), 1), self.robot.loops - 1)
        pieces = (
            [(move, self.robot.loops)]
            if late == 0
            else [(self._driving * late, first), (move * (1.0 - late), self.robot.loops - first)]
        )
        pose, collided, travelled, arrived = start, False, 0.0, False
        for arc, loops in pieces:
            pose, collided, length, arrived = self._drive(pose, arc, loops)
            travelled += length
            if collided or arrived:
                break
        self._pose = pose
        self._driving, self._odometry = (np.zeros(2), np.zeros(2)) if collided else (move, nominal)
        if self.goal_point is None:
            arrived = self.at_goal(pose)
        return StepResult(decision, start, pose, collided, travelled, arrived)

    def _drive(self, start: Pose, arc: NDArray, loops: int) -> tuple[Pose, bool, float, bool]:
        """Drive one arc over ``loops`` control loops: the end, whether it touched
        something, the length driven, and whether it came within a goal point's
        tolerance (then it stops there, if before any contact)."""
        ends, hit, travelled = self._sweep(start.as_array()[None], arc[None])
        end, collided, length = Pose.from_array(ends[0]), bool(hit[0]), float(travelled[0])
        linear, angular = float(arc[0]), float(arc[1])
        if self.movers is not None:
            # The movers move on through the arc; the first contact with one, if it comes
            # before any with a wall or box, ends it.
            upto = length / linear if linear > 0 else float(not collided)
            m = self.movers.sweep(start, linear, angular, upto, self._bumper, loops)
            if m >= 0:
                end, collided, length = advance(start, Move(linear, angular), m), True, linear * m
        g = self.goal_point
        if g is None:
            return end, collided, length, False
        upto = length / linear if linear > 0 else 0.0
        f = arrival_fraction(start.x, start.y, start.yaw, linear, angular, upto, g.x, g.y, g.r)
        if f > 0:
            return advance(start, Move(linear, angular), f), False, linear * f, True
        return end, collided, length, False

    def _sweep(self, poses: NDArray, moves: NDArray):
        o = self.world.obstacles
        return sweep_many(
            poses,
            np.ascontiguousarray(moves),
            self._bumper,
            o.polygons,
            o.centres,
            o.radii,
        )

    def step_many(
        self, poses: ArrayLike, decisions: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
        """Move many robots at once; the simulator's own robot does not move.

        Args:
            poses: (n, 3) start poses ``[x, y, yaw]``.
            decisions: (n,) decision numbers 1..3.

        Returns:
            End poses (n, 3) (at first contact for collisions), collided (n,),
            path lengths (n,) in metres.
        """
        poses = np.ascontiguousarray(poses, dtype=np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"poses must have shape (n, 3), got {poses.shape}")
        d = np.asarray(decisions)
        if d.shape != (len(poses),) or d.dtype.kind not in "iu" or not np.isin(d, (1, 2, 3)).all():
            raise ValueError("decisions must be an (n,) array of 1 (STRAIGHT), 2 (LEFT), 3 (RIGHT)")
        return self._sweep(poses, self._moves[d.astype(np.intp)])
