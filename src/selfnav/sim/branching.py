"""Exact labels by branching the simulator: which of the three moves are safe, and how good.

From a recorded state the robot tries each move and searches its continuations
in simulation (SPEC section 11: the paper's backtracking made exhaustive). With
horizon ``H``, for each first move ``m``:

* ``m`` is **safe** when some sequence ``m, d1, ..., dS`` of ``S + 1`` moves runs
  without a collision (the paper's rule: decision k is good once k .. k + S have
  executed cleanly), or reaches the goal end on the way (the episode ends there);
  the safety horizon ``S`` is ``H`` unless asked deeper;
* its **progress** is the most displacement along the goal bearing, from the
  state, at the end of any collision-free sequence of ``H + 1`` moves (metres;
  ``NaN`` when ``m`` is not safe). A sequence that reaches the goal end after ``j``
  moves counts as if it went on straight at full speed: its progress there plus
  ``(H + 1 - j)`` times the longest move, so finishing is never worth less than
  carrying on.

The search is depth-first and compiled (numba), on the simulator's own move
kernel (:func:`selfnav.sim.compiled.move`), so a labelled sequence replays
exactly in :class:`selfnav.sim.simulator.Simulator`. It is exact and still fast:

* goal-ward moves are tried first, so the first full sequence found is usually
  the best one;
* branch and bound: a node is abandoned when even the best conceivable
  continuation (every remaining move the longest, turning towards the goal as
  fast as the robot can) cannot beat the best sequence found. The bound is a
  true upper bound, so nothing better is ever cut: the result is the exhaustive
  search's (:func:`reference_labels` checks this, in plain Python);
* only obstacles within reach of the whole tree are tested;
* a deeper safety horizon is searched apart, for moves safe at ``H`` only, and
  stops at the first survivor, or at a pose from which turning one way for ever
  is clear (:func:`_circles_clear`): a proof of survival at any depth. It is what
  makes ``S`` of 10-20 affordable, and it matters where traps are deep: in the
  office, a look-ahead of 7 moves still drives into desk nooks and door jambs
  that 9 moves see (BENCHMARKS.md, "Self-training").

Each move's best sequence is returned too, so a label can be replayed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from selfnav.sim.collision import CIRCLE
from selfnav.sim.compiled import Arena, at_goal, move
from selfnav.sim.geometry import point_polygon_distance

#: Bounds are trusted to this many metres: a branch within this of the best is still
#: searched, so float rounding in the bound never cuts a better sequence.
_SLACK = 1e-9
#: A lap is certified clear only this far from every obstacle's grown boundary, metres,
#: so rounding never certifies one that grazes.
_LAP_MARGIN_M = 1e-6
#: Deepest safety horizon: the circling proof keeps deep searches short, but a pose
#: boxed in without room to circle can still cost up to ``3 ** S`` moves.
MAX_SAFETY_HORIZON = 20


@njit(cache=True)
def _upper_bound(offset, remaining, turn, longest, shortest):  # pragma: no cover - compiled
    """Most goal-ward displacement ``remaining`` moves can add from a heading ``offset`` rad.

    Move ``j`` starts at least ``offset - j * turn`` off the goal, and its chord points
    at least ``turn / 2`` nearer still; its displacement along the goal is then at most
    its length times the cosine of that angle (the longest length when the cosine is
    positive, the shortest chord when negative).
    """
    total = 0.0
    for j in range(remaining):
        a = offset - j * turn - 0.5 * turn
        c = math.cos(a) if a > 0.0 else 1.0
        total += longest * c if c >= 0.0 else shortest * c
    return total


@njit(cache=True)
def _wrap(a):  # pragma: no cover - compiled
    return math.pi - (math.pi - a) % (2.0 * math.pi)


@njit(cache=True)
def _order(yaw, goal_yaw, turn, left, out):  # pragma: no cover - compiled
    """Moves in the order to try them: the goal-ward turn first when far off the goal."""
    signed = _wrap(goal_yaw - yaw)
    toward = left if signed > 0.0 else 5 - left
    if abs(signed) > 0.5 * turn:
        out[0], out[1], out[2] = toward, 1, 5 - toward
    else:
        out[0], out[1], out[2] = 1, toward, 5 - toward


@njit(cache=True)
def _best_sequence(
    x, y, yaw, first, horizon, moves, bumper, P, C, R, goal, chords, path, scratch, current, order
):  # pragma: no cover - compiled
    """Best progress of first move ``first`` over ``horizon`` more moves (NaN: none safe).

    ``path`` (horizon + 1,) receives the best sequence; ``scratch`` (horizon + 2, 3),
    ``current`` (horizon + 2,) and ``order`` (horizon + 2, 3) are work space.
    """
    gx, gy = goal[0], goal[1]
    goal_yaw = math.atan2(gy, gx)
    longest, shortest = chords[0], chords[1]
    turn = abs(moves[2, 1])
    left = 2 if moves[2, 1] > 0.0 else 3
    total = horizon + 1
    for k in range(total):
        path[k] = 0
    hit, x1, y1, yaw1 = move(x, y, yaw, first, moves, bumper, P, C, R)
    if hit:
        return math.nan
    path[0] = first
    p1 = (x1 - x) * gx + (y1 - y) * gy
    if at_goal(x1, y1, goal):
        return p1 + horizon * longest
    if horizon == 0:
        return p1
    # By level (moves done): the pose in scratch, the moves' order, the next to try.
    scratch[1, 0], scratch[1, 1], scratch[1, 2] = x1, y1, yaw1
    _order(yaw1, goal_yaw, turn, left, order[1])
    current[1] = 0
    current[0] = first
    best = -math.inf
    level = 1
    while level >= 1:
        if current[level] == 3 or level == total:
            level -= 1
            continue
        o = order[level, current[level]]
        current[level] += 1
        hit, nx, ny, nyaw = move(
            scratch[level, 0], scratch[level, 1], scratch[level, 2], o, moves, bumper, P, C, R
        )
        if hit:
            continue
        p = (nx - x) * gx + (ny - y) * gy
        done = level + 1
        value = math.nan
        if at_goal(nx, ny, goal):
            value = p + (total - done) * longest
        elif done == total:
            value = p
        if value == value:  # a complete sequence
            if value > best:
                best = value
                for k in range(1, level):
                    path[k] = order[k, current[k] - 1]
                path[level] = o
            continue
        offset = abs(_wrap(goal_yaw - nyaw))
        if p + _upper_bound(offset, total - done, turn, longest, shortest) <= best - _SLACK:
            continue
        level = done
        scratch[level, 0], scratch[level, 1], scratch[level, 2] = nx, ny, nyaw
        _order(nyaw, goal_yaw, turn, left, order[level])
        current[level] = 0
    if best == -math.inf:
        path[0] = 0
        return math.nan
    return best


@njit(cache=True)
def _turn_radius(moves, decision):  # pragma: no cover - compiled
    """Radius of a turning move's circle (0 for a straight move or one on the spot)."""
    linear, angular = moves[decision, 0], moves[decision, 1]
    return abs(linear / angular) if abs(angular) > 1e-12 and linear > 0.0 else 0.0


@njit(cache=True)
def _circles_clear(x, y, yaw, moves, bumper, P, C, R):  # pragma: no cover - compiled
    """Whether repeating LEFT, or RIGHT, for ever from this pose never collides.

    Repeated moves of one kind run on one circle, so a circular bumper sweeps one
    annulus of radii ``rho -+ r``; the distances from the circle's centre to a convex
    obstacle fill ``[nearest, farthest corner]``, so it misses the annulus when that
    interval lies wholly inside or outside it.
    """
    if bumper[0] != CIRCLE:
        return False
    r = bumper[1]
    c, s = math.cos(yaw), math.sin(yaw)
    for decision in (2, 3):
        rho = _turn_radius(moves, decision)
        if rho <= r:
            continue
        signed = moves[decision, 0] / moves[decision, 1]
        cx, cy = x - signed * s, y + signed * c
        outer, inner = rho + r + _LAP_MARGIN_M, rho - r - _LAP_MARGIN_M
        clear = True
        for k in range(P.shape[0]):
            if math.hypot(C[k, 0] - cx, C[k, 1] - cy) - R[k] > outer:
                continue
            if point_polygon_distance(cx, cy, P[k]) > outer:
                continue
            farthest = 0.0
            for v in range(P.shape[1]):
                farthest = max(farthest, math.hypot(P[k, v, 0] - cx, P[k, v, 1] - cy))
            if farthest < inner:
                continue
            clear = False
            break
        if clear:
            return True
    return False


@njit(cache=True)
def _survives(
    x, y, yaw, first, more, moves, bumper, P, C, R, goal, scratch, current
):  # pragma: no cover - compiled
    """Whether move ``first`` and then ``more`` moves can all run without a collision.

    Depth-first, stopping at the first survivor, at the goal end, or at a pose whose
    lap is clear (:func:`_circles_clear`). ``scratch`` (more + 2, 3) and ``current``
    (more + 2,) are work space.
    """
    hit, x1, y1, yaw1 = move(x, y, yaw, first, moves, bumper, P, C, R)
    if hit:
        return False
    if more == 0 or at_goal(x1, y1, goal) or _circles_clear(x1, y1, yaw1, moves, bumper, P, C, R):
        return True
    scratch[1, 0], scratch[1, 1], scratch[1, 2] = x1, y1, yaw1
    current[1] = 0
    level = 1
    while level >= 1:
        if current[level] == 3:
            level -= 1
            continue
        current[level] += 1
        hit, nx, ny, nyaw = move(
            scratch[level, 0], scratch[level, 1], scratch[level, 2], current[level], moves,
            bumper, P, C, R,
        )  # fmt: skip
        if hit:
            continue
        if level == more or at_goal(nx, ny, goal):
            return True
        if _circles_clear(nx, ny, nyaw, moves, bumper, P, C, R):
            return True
        level += 1
        scratch[level, 0], scratch[level, 1], scratch[level, 2] = nx, ny, nyaw
        current[level] = 0
    return False


@njit(cache=True)
def _near(x, y, reach, polygons, centres, radii):  # pragma: no cover - compiled
    keep = np.empty(polygons.shape[0], dtype=np.bool_)
    for k in range(polygons.shape[0]):
        keep[k] = math.hypot(centres[k, 0] - x, centres[k, 1] - y) - radii[k] <= reach
    return polygons[keep], centres[keep], radii[keep]


@njit(cache=True, parallel=True)
def label_many(
    poses,
    horizon,
    safety_horizon,
    moves,
    bumper,
    polygons,
    centres,
    radii,
    goal,
    chords,
    progress,
    paths,
):  # pragma: no cover - compiled
    """Fill ``progress`` (n, 3) and ``paths`` (n, 3, horizon + 1) for poses (n, 3).

    ``safety_horizon`` >= ``horizon`` (equal: no deeper search); a move safe at
    ``horizon`` but not at a deeper ``safety_horizon`` gets ``NaN``.
    """  # fmt: skip
    longest = max(moves[1, 0], max(moves[2, 0], moves[3, 0]))
    extent = bumper[1] if bumper[0] == CIRCLE else math.hypot(bumper[2], bumper[3])
    reach = (horizon + 1) * longest + extent + 0.1
    deep = safety_horizon > horizon
    # The deep search's poses lie within S moves, each with a lap around it.
    lap = 2.0 * max(_turn_radius(moves, 2), _turn_radius(moves, 3))
    deep_reach = (safety_horizon + 1) * longest + lap + extent + 0.1
    for i in prange(poses.shape[0]):
        x, y, yaw = poses[i, 0], poses[i, 1], poses[i, 2]
        P, C, R = _near(x, y, reach, polygons, centres, radii)
        scratch = np.empty((safety_horizon + 2, 3))  # S >= H: room for both searches
        current = np.zeros(safety_horizon + 2, dtype=np.int64)
        order = np.zeros((horizon + 2, 3), dtype=np.int64)
        for m in range(3):
            progress[i, m] = _best_sequence(
                x, y, yaw, m + 1, horizon, moves, bumper, P, C, R, goal, chords, paths[i, m],
                scratch, current, order,
            )  # fmt: skip
        if not deep:
            continue
        DP, DC, DR = _near(x, y, deep_reach, polygons, centres, radii)
        for m in range(3):
            if progress[i, m] == progress[i, m] and not _survives(
                x, y, yaw, m + 1, safety_horizon, moves, bumper, DP, DC, DR, goal, scratch,
                current,
            ):  # fmt: skip
                progress[i, m] = math.nan
                paths[i, m, :] = 0


def move_chords(moves: NDArray[np.float64]) -> NDArray[np.float64]:
    """``[longest, shortest]`` chord of the three moves (straight-line displacement)."""
    chords = []
    for d in (1, 2, 3):
        linear, angular = moves[d]
        half = angular / 2.0
        chords.append(linear * (math.sin(half) / half if abs(half) > 1e-12 else 1.0))
    # The bound needs the longest displacement a move can make and the shortest chord.
    return np.array([max(chords), min(chords)], dtype=np.float64)


@dataclass(frozen=True)
class Labels:
    """Branching labels of n states.

    Attributes:
        safe: (n, 3) whether STRAIGHT, LEFT, RIGHT has a collision-free continuation.
        progress_m: (n, 3) best progress along the goal bearing after each move
            (metres, ``NaN`` where not safe).
        paths: (n, 3, horizon + 1) the best sequence for each first move (decision
            numbers, 0 where none).
        horizon: ``H``.
        safety_horizon: ``S``, the moves a safe move is known to be followed by
            without a collision (``H`` unless the labeller was asked deeper).
    """

    safe: NDArray[np.bool_]
    progress_m: NDArray[np.float64]
    paths: NDArray[np.int8]
    horizon: int
    safety_horizon: int


class BranchingLabeller:
    """Labels states of one world, robot and goal bearing by branching the simulator.

    Args:
        arena: the world laid out for the kernels (:meth:`Arena.build`).
        horizon: ``H``, moves searched after the first (the paper's 5).
        safety_horizon: ``S`` >= ``H``, moves that must follow a safe move (None: ``H``).
    """

    def __init__(self, arena: Arena, horizon: int = 5, safety_horizon: int | None = None) -> None:
        self.horizon = _checked("horizon", horizon, 0, 12)
        self.safety_horizon = (
            self.horizon
            if safety_horizon is None
            else _checked("safety_horizon", safety_horizon, self.horizon, MAX_SAFETY_HORIZON)
        )
        self.arena = arena
        self._chords = move_chords(arena.moves)

    def label(self, poses: NDArray[np.float64]) -> Labels:
        """Labels of poses (n, 3) ``[x, y, yaw]``."""
        poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
        if not np.isfinite(poses).all():
            raise ValueError("poses must be finite")
        n, a = len(poses), self.arena
        progress = np.empty((n, 3))
        paths = np.zeros((n, 3, self.horizon + 1), dtype=np.int64)
        if n:
            label_many(
                poses,
                self.horizon,
                self.safety_horizon,
                a.moves,
                a.bumper,
                a.polygons,
                a.centres,
                a.radii,
                a.goal,
                self._chords,
                progress,
                paths,
            )
        return Labels(
            ~np.isnan(progress),
            progress,
            paths.astype(np.int8),
            self.horizon,
            self.safety_horizon,
        )


def _checked(name: str, value: object, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{name} must be in {low}..{high}, got {value}")
    return int(value)


def reference_labels(
    sim, poses: NDArray[np.float64], horizon: int, safety_horizon: int | None = None
) -> Labels:
    """The same labels by brute force in plain Python: every sequence, no pruning.

    Level by level, every live branch is stepped with each of the three moves
    through :meth:`selfnav.sim.simulator.Simulator.step_many` (the simulator's public
    batch API); it is slow (``3 ** (H + 1)`` branches a move, ``3 ** (S + 1)`` with a
    deeper safety horizon, searched with no lap proof) and only for checking
    :class:`BranchingLabeller`. No witness paths.
    """
    safety_horizon = horizon if safety_horizon is None else safety_horizon
    gx, gy, limit = Arena.build(sim.world, sim.robot, sim.goal_bearing_deg).goal
    longest = float(move_chords(sim.robot.move_table())[0])
    total = horizon + 1
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    progress = np.full((len(poses), 3), np.nan)
    for i, start in enumerate(poses):
        for first in (1, 2, 3):
            best = -math.inf
            live = start[None].copy()
            choice = np.array([first])
            for done in range(1, total + 1):
                ends, hit, _ = sim.step_many(live, choice)
                keep = ~hit
                ends = ends[keep]
                gained = (ends[:, 0] - start[0]) * gx + (ends[:, 1] - start[1]) * gy
                goal = gx * ends[:, 0] + gy * ends[:, 1] >= limit
                if goal.any():
                    best = max(best, float((gained[goal] + (total - done) * longest).max()))
                if done == total:
                    if len(ends[~goal]):
                        best = max(best, float(gained[~goal].max()))
                    break
                live = np.repeat(ends[~goal], 3, axis=0)
                choice = np.tile(np.array([1, 2, 3]), len(ends[~goal]))
                if not len(live):
                    break
            deep_safe = safety_horizon <= horizon or _reference_survives(
                sim, start, first, safety_horizon + 1, gx, gy, limit
            )
            progress[i, first - 1] = best if best > -math.inf and deep_safe else math.nan
    paths = np.zeros((len(poses), 3, total), dtype=np.int8)
    return Labels(~np.isnan(progress), progress, paths, horizon, safety_horizon)


def _reference_survives(sim, start, first: int, total: int, gx, gy, limit) -> bool:
    """Whether some ``total`` moves starting with ``first`` run clean or reach the goal end."""
    live, choice = start[None].copy(), np.array([first])
    for _ in range(total):
        ends, hit, _ = sim.step_many(live, choice)
        ends = ends[~hit]
        if (gx * ends[:, 0] + gy * ends[:, 1] >= limit).any():
            return True
        if not len(ends):
            return False
        live = np.repeat(ends, 3, axis=0)
        choice = np.tile(np.array([1, 2, 3]), len(ends))
    return True
