"""Starts a robot can survive: which start zones are fair.

The robot can neither stop nor turn on the spot (its tightest turn has a 0.95 m
radius), so from a pose facing a wall or a desk from too close every sequence of
moves collides: the start is *doomed*, whatever the controller does. Such resets
once ended 12 % of the office's traverses and 5 % of the corridors'
(BENCHMARKS.md, "Doomed starts"): a measure of the world, not of the controller.

A pose is doomed when no move has a collision-free continuation of
:data:`SAFETY_HORIZON` moves by the exact labeller (:mod:`selfnav.sim.branching`). A
start zone is *fair* when no pose checked in it is: the centre, the rim and half-way
out, at :data:`YAWS` yaws each. The built layouts keep only fair zones;
``selfnav world --check`` reports the doomed starts of any world's zones.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from selfnav.sim.branching import BranchingLabeller
from selfnav.sim.compiled import Arena
from selfnav.sim.kinematics import RobotConfig
from selfnav.sim.shapes import StartZone
from selfnav.sim.usability import fit_radius
from selfnav.sim.world import World

#: Moves a start must be able to survive after its first (the labeller's S).
SAFETY_HORIZON = 14
#: Yaws tried at each point of a start zone.
YAWS = 16
#: Rings of points checked in a zone (fractions of its radius) and points on each.
_RINGS = ((0.0, 1), (0.5, 8), (1.0, 16))
#: Poses labelled at once by :meth:`StartCheck.fair`, which stops at the first doomed one.
_BATCH = 48
#: Shallower safety horizons :meth:`StartCheck.fair` tries first: a pose doomed within
#: one is doomed at any depth, and proving it costs a far smaller search.
_SCREEN_HORIZONS = (4, 8)


class StartCheck:
    """Which starts of one world are doomed for one robot (goal bearing 0: reaching the
    goal end on the way counts as surviving)."""

    def __init__(self, world: World, robot: RobotConfig | None = None) -> None:
        self.world = world
        self.robot = robot or RobotConfig()
        arena = Arena.build(world, self.robot)
        self._labeller = BranchingLabeller(arena, 0, SAFETY_HORIZON)
        self._screens = [BranchingLabeller(arena, 0, s) for s in _SCREEN_HORIZONS]

    def poses(self, zone: StartZone) -> NDArray[np.float64]:
        """Poses ``[x, y, yaw]`` checked in ``zone``: the points where the bumper fits,
        each at :data:`YAWS` yaws; the centre's first, then from the most cramped point
        to the least, so a zone that is not fair shows it early. A point fits when its
        clearance exceeds :func:`fit_radius`: exact for the disc bumper; a rectangle
        that does not fit at some yaw there counts that pose doomed."""
        points = np.concatenate(
            [
                np.stack([zone.x + f * zone.r * np.cos(a), zone.y + f * zone.r * np.sin(a)], 1)
                for f, n in _RINGS
                for a in [2 * math.pi * np.arange(n) / n]
            ]
        )
        clearance = self.world.clearance(points)
        order = np.concatenate([[0], 1 + np.argsort(clearance[1:], kind="stable")])
        points = points[order[clearance[order] > fit_radius(self.robot)]]
        yaws = np.linspace(-math.pi, math.pi, YAWS, endpoint=False)
        return np.column_stack([np.repeat(points, len(yaws), 0), np.tile(yaws, len(points))])

    def doomed(self, poses: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which of ``poses`` (n, 3) have no move that survives :data:`SAFETY_HORIZON`
        more."""
        return _no_safe_move(self._labeller, poses)

    def fair(self, zone: StartZone) -> bool:
        """Whether no start checked in ``zone`` is doomed (stops at the first)."""
        poses = self.poses(zone)
        batches = [poses[k : k + _BATCH] for k in range(0, len(poses), _BATCH)]
        return not any(
            _no_safe_move(labeller, b).any()
            for labeller in (*self._screens, self._labeller)
            for b in batches
        )

    def counts(self) -> list[tuple[int, int]]:
        """Per start zone, ``(doomed, checked)`` starts."""
        out = []
        for zone in self.world.start_zones:
            poses = self.poses(zone)
            out.append((int(self.doomed(poses).sum()), len(poses)))
        return out


def _no_safe_move(labeller: BranchingLabeller, poses: NDArray[np.float64]) -> NDArray[np.bool_]:
    return ~np.any(labeller.label(poses).safe, axis=1)
