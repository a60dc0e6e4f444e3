"""Whole runs of the protocol in compiled code: scan, decide, move and reset in one loop.

Driven from Python, even in lockstep, every decision pays a few calls into compiled
kernels and the bookkeeping between them. A run of a CNN controller on the numpy
backend that needs no Python between decisions (no realism, moving obstacles or goal
point, no lidar or compass noise) is instead one compiled loop over the same kernels:
the lidar's :func:`~selfnav.sim.lidar.cast_scan_grid`, the controller's
:func:`~selfnav.model.fused.decide_scan`, the arena's
:func:`~selfnav.sim.compiled.sweep` and :func:`~selfnav.sim.compiled.at_goal`, and the
simulator's random reset drawn from the simulator's own generator (numba's
``Generator`` shares numpy's state and draws what numpy draws). Same kernels, same
draws in the same order: each run's trajectory is, bit for bit, what
:func:`selfnav.evaluation.rollout.drive` gives it.

The kernels it compiles in live in other files; :mod:`selfnav.kernel_cache` keys numba's
cache folder by all kernel sources, so an edit to any of them recompiles this one too.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from tqdm.auto import tqdm

from selfnav.controllers.cnn import CNNController
from selfnav.evaluation.rollout import Trajectory, goal_point_array
from selfnav.frames import Pose, yaw_to_bearing_deg
from selfnav.model.fused import decide_scan
from selfnav.sim.compiled import RESET_ATTEMPTS, Arena, at_goal, fits, sweep
from selfnav.sim.lidar import cast_scan_grid
from selfnav.sim.shapes import WorldError
from selfnav.sim.simulator import Simulator

#: ``drive_run``'s status when no start zone had room for the robot.
_NO_ROOM = -1000


@njit(cache=True, nogil=True)
def _reset(rng, zones, bumper, bounds, polygons, centres, radii):  # pragma: no cover
    """``Simulator.reset()`` (a random start) with the same draws: ``(ok, x, y, yaw)``."""
    for _ in range(RESET_ATTEMPTS):
        zone = rng.integers(0, zones.shape[0])
        radius = zones[zone, 2] * math.sqrt(rng.random())
        angle = rng.uniform(-math.pi, math.pi)
        yaw = rng.uniform(-math.pi, math.pi)
        x = zones[zone, 0] + radius * math.cos(angle)
        y = zones[zone, 1] + radius * math.sin(angle)
        if fits(x, y, yaw, bumper, bounds, polygons, centres, radii):
            return True, x, y, yaw
    return False, 0.0, 0.0, 0.0


@njit(cache=True, nogil=True)
def drive_run(
    rng, state, first, stop, random_start, lidar, arena, decider, records
):  # pragma: no cover
    """Decisions ``first`` to ``stop`` of one run, from the pose in ``state[:3]``.

    ``state`` = [x, y, yaw, initial x, y, yaw, last reset's x, y, yaw, resets so far];
    ``lidar`` is ``Lidar.kernel_args()``; ``arena`` = (moves, bumper, polygons, centres,
    radii, zones, bounds, goal) of :class:`Arena`; ``decider`` = (goal bearing, allowed
    moves (3,), then ``FusedDecider.kernel_args()``); ``records`` = the run's starts,
    ends, decisions, bearings, collided, reached, path lengths and float32 scans.
    Returns ``(status, step)``: 0 when done, the scan check's ``-code`` for a scan the
    controller refuses, or ``_NO_ROOM``, with the step it stopped at.
    """
    moves, bumper, polygons, centres, radii, zones, bounds, goal = arena
    goal_bearing, allowed, scene, ints, w, s = decider
    starts, ends, chosen, bearings, collided, reached, lengths, scans = records
    ranges = np.empty(scans.shape[1])
    x, y, yaw = state[0], state[1], state[2]
    for i in range(first, stop):
        starts[i, 0], starts[i, 1], starts[i, 2] = x, y, yaw
        bearing = yaw_to_bearing_deg(yaw)
        bearings[i] = bearing
        cast_scan_grid(x, y, yaw, *lidar, ranges)
        for k in range(ranges.shape[0]):
            scans[i, k] = ranges[k]
        move = decide_scan(ranges, bearing, goal_bearing, allowed, scene, ints, w, s)
        if move < 0:
            state[0], state[1], state[2] = x, y, yaw
            return move, i
        chosen[i] = move + 1
        hit, x, y, yaw, travelled = sweep(
            x, y, yaw, move + 1, moves, bumper, polygons, centres, radii
        )
        ends[i, 0], ends[i, 1], ends[i, 2] = x, y, yaw
        arrived = at_goal(x, y, goal)
        collided[i], reached[i], lengths[i] = hit, arrived, travelled
        if hit or arrived:
            if random_start:
                ok, x, y, yaw = _reset(rng, zones, bumper, bounds, polygons, centres, radii)
                if not ok:
                    return _NO_ROOM, i
            else:
                x, y, yaw = state[3], state[4], state[5]
            state[6], state[7], state[8] = x, y, yaw
            state[9] += 1
    state[0], state[1], state[2] = x, y, yaw
    return 0, stop


def compiled_decider(sim: Simulator, controller: object) -> CNNController | None:
    """``controller`` if ``sim``'s run can be driven by :func:`drive_run` with it."""
    if not isinstance(controller, CNNController) or controller.fused is None:
        return None
    c = sim.lidar.config
    quiet = not c.noise and c.dropout_prob == 0 and sim.compass.noise_std_deg == 0
    plain = quiet and not stepped_alone(sim)
    return controller if plain and c.beams == controller.lidar.beams else None


def stepped_alone(sim: Simulator) -> bool:
    """Whether a run needs its own simulator's ``step``: what the batch kernels leave out."""
    return sim.realism.active or sim.movers is not None or sim.goal_point is not None


def drive_compiled(
    sim: Simulator,
    controller: CNNController,
    decisions: int,
    start: str = "random",
    chunk: int | None = None,
    progress: tqdm | None = None,
) -> Trajectory:
    """``drive(sim, controller, decisions, start)``'s trajectory from one compiled loop,
    ``chunk`` decisions a call (all by default), updating ``progress`` after each; leaves
    ``sim`` as lockstep does (its generator drawn from as ``drive`` draws, its robot where
    the last reset put it)."""
    fused = controller.fused
    if fused is None:
        raise ValueError("a compiled run needs a CNN controller on the numpy backend")
    n = decisions
    records = (
        np.empty((n, 3)),  # starts
        np.empty((n, 3)),  # ends
        np.empty(n, dtype=np.int8),  # decisions
        np.empty(n),  # bearings
        np.zeros(n, dtype=bool),  # collided
        np.zeros(n, dtype=bool),  # reached the goal
        np.empty(n),  # path lengths
        np.empty((n, sim.lidar.config.beams), dtype=np.float32),  # scans
    )
    pose = sim.pose.as_array()
    state = np.concatenate([pose, pose, pose, [0.0]])
    a = Arena.build(sim.world, sim.robot, sim.goal_bearing_deg, sim.goal_margin_m)
    arena = (a.moves, a.bumper, a.polygons, a.centres, a.radii, a.zones, a.bounds, a.goal)
    decider = (float(sim.goal_bearing_deg), np.ones(3, dtype=np.bool_), *fused.kernel_args())
    lidar = sim.lidar.kernel_args()
    step = chunk or n
    for first in range(0, n, step):
        stop = min(first + step, n)
        status, at = drive_run(
            sim.rng, state, first, stop, start == "random", lidar, arena, decider, records
        )
        if status == _NO_ROOM:
            raise WorldError("no start zone has room for the robot's bumper")
        if status < 0:  # a scan the compiled checks refuse: raise the readable error
            bearings, scans = records[3], records[7]
            controller.decide(scans[at].astype(np.float64), bearings[at], sim.goal_bearing_deg)
            raise ValueError(f"the controller refused the scan of decision {at}")
        if progress is not None:
            progress.update(stop - first)
    if state[9] > 0:
        sim.reset(Pose(float(state[6]), float(state[7]), float(state[8])))
    starts, ends, chosen, bearings, collided, reached, lengths, scans = records
    return Trajectory(
        starts, ends, chosen, bearings, collided, reached, lengths, scans,
        sim.goal_bearing_deg, sim.robot.decision_period_s, goal_point_array(sim),
    )  # fmt: skip
