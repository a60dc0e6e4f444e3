"""The simulated robot as a velocity-driven base: no ROS here.

A real base holds the last ``cmd_vel`` until a newer one comes or it grows too
old, and stops on its bumper. :class:`VelocityBase` does the same with the
simulator's robot: between two events (a command, a sensor reading) the
velocity is constant, so the motion is one exact arc, checked for contact with
the simulator's own swept-bumper test. A decision's Twist held for its period
therefore ends where ``Simulator.step`` ends, to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from selfnav.frames import Pose, wrap_rad
from selfnav.sim.collision import sweep_many
from selfnav.sim.compass import read_bearing_deg
from selfnav.sim.kinematics import Move, advance
from selfnav.sim.simulator import Simulator

#: How far a pressed bumper may move before the swept test takes over, metres.
AWAY_M = 1e-4


#: What a command taken late rolls back before it is replayed from its publication time.
_REPLAYED_STATE = (
    "_time",
    "_pose",
    "_linear",
    "_angular",
    "_command_until",
    "_in_contact",
    "_contacts",
    "_distance",
)


@dataclass(frozen=True)
class BaseState:
    """What the base reports: its pose, what it is doing, and what it has hit.

    Attributes:
        time_s: simulated time of this state.
        pose: the true pose (odometry without drift).
        linear, angular: the velocity being driven now, m/s and rad/s.
        in_contact: the bumper is pressed: the last motion stopped at a contact.
        contacts: bumper contacts since the start.
        distance_m: path length driven since the start.
    """

    time_s: float
    pose: Pose
    linear: float
    angular: float
    in_contact: bool
    contacts: int
    distance_m: float


class VelocityBase:
    """Integrates whatever velocities arrive, exactly, with the swept-bumper check.

    Args:
        sim: the simulator whose world, robot, lidar and compass this base uses; its
            pose is the start pose.
        cmd_timeout_s: a command older than this stops the robot.
        time_s: the simulated time now.
    """

    def __init__(self, sim: Simulator, cmd_timeout_s: float = 0.5, time_s: float = 0.0) -> None:
        if not cmd_timeout_s > 0:
            raise ValueError(f"cmd_timeout_s must be > 0, got {cmd_timeout_s}")
        self.sim = sim
        self.cmd_timeout_s = cmd_timeout_s
        self._bumper = sim.robot.bumper_array()
        self._time = time_s
        self._pose = sim.pose
        self._linear = self._angular = 0.0
        self._command_until = -math.inf
        self._in_contact = False
        self._contacts = 0
        self._distance = 0.0
        self._last_command = self._saved()

    @property
    def state(self) -> BaseState:
        moving = self._time < self._command_until
        return BaseState(
            self._time,
            self._pose,
            self._linear if moving else 0.0,
            self._angular if moving else 0.0,
            self._in_contact,
            self._contacts,
            self._distance,
        )

    def command(self, linear: float, angular: float, time_s: float) -> None:
        """A ``cmd_vel`` sent at ``time_s``: drive it from then on (until the timeout).

        A command sent before now (it waited in a queue while the simulation ran on)
        is replayed from its time, so the simulator's own delays do not bend the path;
        never from before the previous command.
        """
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise ValueError(f"cmd_vel ({linear}, {angular}) is not finite")
        now = self._time
        time_s = max(time_s, self._last_command[0])
        if time_s < now:
            self._restore(self._last_command)
        self.advance(time_s)
        self._linear, self._angular = float(linear), float(angular)
        stop = linear == 0.0 and angular == 0.0
        self._command_until = -math.inf if stop else time_s + self.cmd_timeout_s
        self._last_command = self._saved()
        self.advance(now)

    def _saved(self) -> tuple:
        return tuple(getattr(self, name) for name in _REPLAYED_STATE)

    def _restore(self, saved: tuple) -> None:
        for name, value in zip(_REPLAYED_STATE, saved, strict=True):
            setattr(self, name, value)

    def advance(self, time_s: float) -> BaseState:
        """Drive until ``time_s``: the held command up to its timeout, then stand still."""
        if time_s > self._time:
            driven_until = min(time_s, self._command_until)
            if driven_until > self._time:
                self._drive(driven_until - self._time)
            self._time = time_s
        return self.state

    def _drive(self, dt: float) -> None:
        linear, turn = self._linear * dt, self._angular * dt
        start = self._pose
        backwards = linear < 0.0
        if backwards:  # reversing along an arc = driving forwards facing the other way
            start, linear = Pose(start.x, start.y, start.yaw + math.pi), -linear
        if linear == 0.0 and self.sim.robot.bumper == "circle":
            end, hit, travelled = advance(start, Move(0.0, turn)), False, 0.0  # sweeps nothing
        else:
            end, hit, travelled = self._sweep(start, linear, turn)
            if hit and travelled == 0.0 and self._in_contact:
                # a pressed bumper stops motion into the obstacle, not away from it
                f = min(1.0, AWAY_M / max(linear, abs(turn) * self.sim.robot.bumper_extent_m))
                nudged = advance(start, Move(linear, turn), f)
                if self.sim.fits(nudged):
                    end, hit, travelled = self._sweep(nudged, linear * (1 - f), turn * (1 - f))
                    travelled += linear * f
        if backwards:
            end = Pose(end.x, end.y, wrap_rad(end.yaw - math.pi))
        self._pose = end
        self._distance += travelled
        if hit:
            self._contacts += 0 if self._in_contact else 1
            self._in_contact = True
            self._command_until = -math.inf  # the bumper stops the base
        else:
            self._in_contact = False

    def _sweep(self, start: Pose, linear: float, turn: float) -> tuple[Pose, bool, float]:
        """The simulator's swept-bumper test along one forward arc."""
        o = self.sim.world.obstacles
        ends, hit, travelled = sweep_many(
            start.as_array()[None],
            np.array([[linear, turn]]),
            self._bumper,
            o.polygons,
            o.centres,
            o.radii,
        )
        return Pose.from_array(ends[0]), bool(hit[0]), float(travelled[0])

    # -- sensing, through the simulator's lidar and compass ----------------------
    def scan(self, yaw_offset: float = 0.0) -> np.ndarray:
        """A scan from the current pose, the lidar turned by ``yaw_offset`` (rad)."""
        p = self._pose
        return self.sim.lidar.scan(p.x, p.y, p.yaw + yaw_offset, self.sim.rng)

    def bearing_deg(self) -> float:
        """A compass reading (with the simulator's compass noise)."""
        return read_bearing_deg(self._pose.yaw, self.sim.compass, self.sim.rng)

    def at_goal(self) -> bool:
        """Whether the robot is at the goal end of the arena."""
        return self.sim.at_goal(self._pose)
