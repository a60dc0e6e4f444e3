"""Driving many robots at once through one world, to see which states a policy visits.

Each step scans every robot (one compiled batch call), turns the scans into
images, asks the policy for all moves in one batched forward pass, replaces a
share ``epsilon`` of them by uniformly random moves (exploration), and moves
every robot (one batch call). A robot that collides, reaches the goal end or
has driven ``max_episode`` moves starts again: in a random start zone with a
random yaw (``starts="zones"``, the evaluation protocol's reset) or at a random
free pose anywhere (``starts="anywhere"``, for broad coverage). Everything is
drawn from one seeded generator, so the same seed visits the same states.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from selfnav.data.images import Downsample, scan_to_image
from selfnav.frames import yaw_to_bearing_deg
from selfnav.sim.compiled import Arena, at_goal, fits, random_reset
from selfnav.sim.simulator import Simulator
from selfnav.sim.world import World

#: A policy maps a batch of images (n, rows, 67) to decisions (n,) 1..3.
Policy = Callable[[NDArray[np.uint8]], NDArray[np.integer]]
STARTS = ("zones", "anywhere")


@dataclass
class Visits:
    """The decision points a drive went through, in order per robot.

    Attributes:
        poses: (n, 3) ``[x, y, yaw]`` where each decision was taken.
        ranges: (n, beams) float32 scans there.
        bearings_deg: (n,) compass bearings there.
        decisions: (n,) the move taken (1..3).
        episodes: (n,) a number per episode (robot run between resets).
        steps: (n,) decision index within its episode.
        collisions, arrivals: how the drive's finished episodes ended.
        motion: (n, 2) ``[linear_m, angular_rad]`` of the move that ended at each state
            (zeros where an episode starts): what a scan taking time is skewed along.
    """

    poses: NDArray[np.float64]
    ranges: NDArray[np.float32]
    bearings_deg: NDArray[np.float64]
    decisions: NDArray[np.int8]
    episodes: NDArray[np.int64]
    steps: NDArray[np.int64]
    collisions: int
    arrivals: int
    motion: NDArray[np.float64]


def _random_pose(arena: Arena, rng: np.random.Generator, starts: str) -> tuple[float, float, float]:
    a = arena
    if starts == "zones":
        ok, x, y, yaw = random_reset(
            rng, a.zones, a.bumper, a.bounds, a.polygons, a.centres, a.radii
        )
        if not ok:
            raise ValueError("no start zone has room for the robot's bumper")
        return x, y, yaw
    for _ in range(100_000):
        x, y = rng.random() * a.bounds[0], rng.random() * a.bounds[1]
        yaw = -math.pi + 2.0 * math.pi * rng.random()
        if fits(x, y, yaw, a.bumper, a.bounds, a.polygons, a.centres, a.radii) and not at_goal(
            x, y, a.goal
        ):
            return x, y, yaw
    raise ValueError("found no free pose in the world")


def drive(
    world: World,
    policy: Policy | None,
    states: int,
    rng: np.random.Generator,
    *,
    rows: int = 2,
    downsampling: Downsample = "stride",
    robots: int = 32,
    epsilon: float = 0.05,
    starts: str = "zones",
    max_episode: int = 400,
    goal_bearing_deg: float = 0.0,
) -> Visits:
    """Drive ``robots`` robots until ``states`` decisions were taken; ``policy=None`` is random.

    Args:
        world: where to drive.
        policy: batch policy, or None for uniformly random moves.
        states: decisions to take in all.
        rng: the only source of randomness.
        rows: image rows the policy reads (1 or 2).
        downsampling: how those images take 67 of the beams (the policy's own way).
        robots: robots driven side by side.
        epsilon: share of moves replaced by random ones.
        starts: ``zones`` or ``anywhere`` (see the module docstring).
        max_episode: moves after which a robot starts again anyway.
        goal_bearing_deg: the goal bearing.
    """
    if starts not in STARTS:
        raise ValueError(f"starts must be one of {STARTS}, got {starts!r}")
    if states <= 0 or robots <= 0 or max_episode <= 0:
        raise ValueError("states, robots and max_episode must be > 0")
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must be in 0..1, got {epsilon!r}")
    sim = Simulator(world, seed=0, goal_bearing_deg=goal_bearing_deg)
    arena = Arena.build(world, sim.robot, goal_bearing_deg)
    robots = min(robots, states)
    poses = np.array([_random_pose(arena, rng, starts) for _ in range(robots)])
    episode = np.arange(robots, dtype=np.int64)
    step = np.zeros(robots, dtype=np.int64)
    next_episode = robots
    moves = sim.robot.move_table()
    last = np.zeros((robots, 2))  # the move each robot arrived by
    out_poses, out_ranges, out_bearings, out_dec, out_ep, out_step = [], [], [], [], [], []
    out_motion = []
    collisions = arrivals = taken = 0
    while taken < states:
        k = min(robots, states - taken)
        p = poses[:k]
        ranges = sim.scan_many(p)
        bearings = np.asarray(yaw_to_bearing_deg(p[:, 2]), dtype=np.float64)
        if policy is None:
            decisions = rng.integers(1, 4, size=k)
        else:
            images = scan_to_image(ranges, bearings, goal_bearing_deg, rows, downsampling)
            decisions = np.asarray(policy(images), dtype=np.int64)
            explore = rng.random(k) < epsilon
            decisions = np.where(explore, rng.integers(1, 4, size=k), decisions)
        out_poses.append(p.copy())
        out_ranges.append(ranges.astype(np.float32))
        out_bearings.append(bearings)
        out_dec.append(decisions.astype(np.int8))
        out_ep.append(episode[:k].copy())
        out_step.append(step[:k].copy())
        out_motion.append(last[:k].copy())
        taken += k
        last[:k] = moves[decisions]
        ends, hit, _ = sim.step_many(p, decisions)
        goal = ends[:, 0] * arena.goal[0] + ends[:, 1] * arena.goal[1] >= arena.goal[2]
        step[:k] += 1
        restart = hit | goal | (step[:k] >= max_episode)
        collisions += int(hit.sum())
        arrivals += int((goal & ~hit).sum())
        poses[:k] = ends
        for i in np.flatnonzero(restart):
            poses[i] = _random_pose(arena, rng, starts)
            episode[i], step[i] = next_episode, 0
            last[i] = 0.0
            next_episode += 1
    return Visits(
        np.concatenate(out_poses),
        np.concatenate(out_ranges),
        np.concatenate(out_bearings),
        np.concatenate(out_dec),
        np.concatenate(out_ep),
        np.concatenate(out_step),
        collisions,
        arrivals,
        np.concatenate(out_motion),
    )
