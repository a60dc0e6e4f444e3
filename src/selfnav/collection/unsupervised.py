"""The paper's unsupervised collector: a random walk that labels its own decisions.

The rules, exactly as SPEC section 5 states them, with horizon ``H`` (5):

* at each decision point the robot takes a uniformly random decision among those
  not yet tried there;
* decision ``k`` is **good** once decisions ``k .. k + H`` have all executed
  without collision (reaching point ``k + H + 1`` confirms ``k``: point 13
  confirms decision 7);
* on a collision at decision ``n`` the robot goes back to the oldest unconfirmed
  point ``p``, discards every decision after ``p``, records the option taken at
  ``p`` as **bad**, and tries another untried option at ``p``. The first time,
  ``p = max(n - H, start of the run)``; once the robot has been sent back to
  ``p`` it returns there again and again while ``p`` stays unconfirmed (the
  paper: "moved back to this seventh decision point until all decision
  scenarios were exhausted"), because every point before ``p`` is confirmed;
* when all three options at ``p`` have failed, ``p`` is a dead end: reset to a
  random start zone with a random yaw;
* on reaching the goal end, the unconfirmed decisions are discarded and the
  robot resets.

Only the points still unconfirmed are kept (at most ``H + 2``), in a ring, so
a walk runs in constant memory however long it lasts. The walk is one compiled
loop (numba) driving the simulator's own swept-collision kernel; its state lives
in arrays, so :meth:`UnsupervisedWalker.run` can stop whenever it is asked to
and carry on later exactly where it was. Nothing is scanned here: the caller
scans the poses of the records it keeps, with the command each point was arrived
by (for a scan skewed along it).

With motion realism (slip, latency) each move is driven by
:func:`selfnav.sim.actuation.actuated_move` from a second generator, so the
walk's own draws stay as they were; a bump stops the robot (the next move's
latency then starts from standstill). Without it the walk is the paper's,
draw for draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from selfnav.sim.actuation import actuated_move
from selfnav.sim.compiled import Arena, at_goal, move, random_reset
from selfnav.sim.realism import MotionRealism
from selfnav.sim.shapes import WorldError

# Indices into the walker's integer state.
_NEED_RESET, _C, _N, _EPISODE, _GOOD = range(5)
#: Counter names, in the order the kernel keeps them.
COUNTERS = ("decisions", "collisions", "dead_ends", "goal_arrivals", "episodes", "bad")
_DECISIONS, _COLLISIONS, _DEAD_ENDS, _GOAL_ARRIVALS, _EPISODES, _BAD = range(6)
_ALL_TRIED = 0b1110  # bits 1..3: STRAIGHT, LEFT, RIGHT


#: Longest confirmation horizon accepted (the paper's is 5; a walk that must survive
#: more moves than this without a collision is never confirmed in a bounded arena).
MAX_HORIZON = 1000


@dataclass(frozen=True)
class PaperRules:
    """The unsupervised labelling rules; the paper's values are the defaults.

    Attributes:
        horizon: ``H``: decision ``k`` is good once ``k .. k + H`` executed without
            collision, and a collision at ``n`` sends the robot back to ``n - H``.
        reset_at_goal: reset (discarding the unconfirmed decisions) on reaching the
            goal end; off, the walk simply carries on.
        record_bad: emit a bad record for each failed option.
    """

    horizon: int = 5
    reset_at_goal: bool = True
    record_bad: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, (int, np.integer)):
            raise ValueError(f"PaperRules.horizon must be an integer, got {self.horizon!r}")
        if not 0 <= self.horizon <= MAX_HORIZON:
            raise ValueError(
                f"horizon must be in 0..{MAX_HORIZON} (the paper's is 5; a walk rarely "
                f"survives more moves without a reset), got {self.horizon}"
            )


@dataclass(frozen=True)
class RawRecords:
    """Records before scanning: where each decision was taken and how it was judged.

    Attributes:
        poses: (n, 3) ``[x, y, yaw]`` of the decision point.
        decisions: (n,) decision numbers 1..3.
        good: (n,) True for good records, False for bad ones.
        episodes: (n,) run index (one run per reset) within the walk.
        steps: (n,) index of the decision point within its run, from 0 at the reset.
        arrivals: (n, 2) ``[linear_m, angular_rad]`` command the robot was driving
            when it reached the decision point (zeros at a reset).
    """

    poses: NDArray[np.float64]
    decisions: NDArray[np.int8]
    good: NDArray[np.bool_]
    episodes: NDArray[np.int64]
    steps: NDArray[np.int64]
    arrivals: NDArray[np.float64]

    @classmethod
    def concat(cls, parts: list[RawRecords]) -> RawRecords:
        """Join batches in order."""
        if not parts:
            return cls(
                np.empty((0, 3)),
                np.empty(0, np.int8),
                np.empty(0, bool),
                np.empty(0, np.int64),
                np.empty(0, np.int64),
                np.empty((0, 2)),
            )
        return cls(
            np.concatenate([p.poses for p in parts]),
            np.concatenate([p.decisions for p in parts]),
            np.concatenate([p.good for p in parts]),
            np.concatenate([p.episodes for p in parts]),
            np.concatenate([p.steps for p in parts]),
            np.concatenate([p.arrivals for p in parts]),
        )

    def __len__(self) -> int:
        return len(self.decisions)


@njit(cache=True)
def _emit(out, row, pose, decision, good, episode, step, arrival):  # pragma: no cover
    """Write one record (a decision point and the option taken there) as output ``row``.

    ``out`` is the tuple ``(poses, decisions, good, episodes, steps, arrivals)`` of
    output arrays.
    """
    out_pose, out_dec, out_good, out_episode, out_step, out_arrive = out
    out_pose[row, 0], out_pose[row, 1], out_pose[row, 2] = pose[0], pose[1], pose[2]
    out_dec[row] = decision
    out_good[row] = good
    out_episode[row] = episode
    out_step[row] = step
    out_arrive[row, 0], out_arrive[row, 1] = arrival[0], arrival[1]


@njit(cache=True)
def _walk(
    rng,
    noise_rng,
    motion,
    realistic,
    driving,
    polygons,
    centres,
    radii,
    moves,
    bumper,
    zones,
    bounds,
    goal,
    horizon,
    reset_at_goal,
    record_bad,
    target_good,
    max_decisions,
    state,
    counts,
    ring_pose,
    ring_dec,
    ring_tried,
    ring_arrive,
    out_pose,
    out_dec,
    out_good,
    out_episode,
    out_step,
    out_arrive,
    trace,
):  # pragma: no cover - compiled
    """Walk until ``target_good`` good records, a full output buffer or ``max_decisions``.

    Returns the number of records written, or -1 when a reset found no room.
    ``trace`` (m, 6) rows ``[episode, point, decision, collided, reached_goal,
    rollback_point]`` log every executed decision while it has room (m may be 0).
    """
    width = ring_pose.shape[0]
    out = (out_pose, out_dec, out_good, out_episode, out_step, out_arrive)
    rows = 0
    traced = 0
    while (
        state[_GOOD] < target_good
        and rows < out_dec.shape[0]
        and counts[_DECISIONS] < max_decisions
        and (trace.shape[0] == 0 or traced < trace.shape[0])
    ):
        if state[_NEED_RESET]:
            ok, x, y, yaw = random_reset(rng, zones, bumper, bounds, polygons, centres, radii)
            if not ok:
                return -1
            state[_NEED_RESET] = 0
            state[_C] = 0
            state[_N] = 0
            state[_EPISODE] += 1
            counts[_EPISODES] += 1
            ring_pose[0, 0], ring_pose[0, 1], ring_pose[0, 2] = x, y, yaw
            ring_tried[0] = 0
            ring_arrive[0, 0], ring_arrive[0, 1] = 0.0, 0.0
            driving[0], driving[1] = 0.0, 0.0
        c, n = state[_C], state[_N]
        point = n
        i = n % width
        tried = ring_tried[i]
        untried = 3 - ((tried >> 1) & 1) - ((tried >> 2) & 1) - ((tried >> 3) & 1)
        pick = min(int(rng.random() * untried), untried - 1)
        d = 0
        for option in range(1, 4):
            if not (tried >> option) & 1:
                if pick == 0:
                    d = option
                    break
                pick -= 1
        ring_tried[i] = tried | (1 << d)
        ring_dec[i] = d
        if realistic:
            hit, nx, ny, nyaw, linear, angular = actuated_move(
                ring_pose[i, 0],
                ring_pose[i, 1],
                ring_pose[i, 2],
                driving,
                moves[d, 0],
                moves[d, 1],
                motion,
                noise_rng,
                bumper,
                polygons,
                centres,
                radii,
            )
        else:
            hit, nx, ny, nyaw = move(
                ring_pose[i, 0],
                ring_pose[i, 1],
                ring_pose[i, 2],
                d,
                moves,
                bumper,
                polygons,
                centres,
                radii,
            )
            linear, angular = moves[d, 0], moves[d, 1]
        if hit:
            driving[0], driving[1] = 0.0, 0.0
        else:
            driving[0], driving[1] = linear, angular
        counts[_DECISIONS] += 1
        goal_reached = False
        if hit:
            counts[_COLLISIONS] += 1
            # Every point before c is confirmed, and c >= n - horizon: c is the target.
            j = c % width
            if record_bad:
                _emit(
                    out, rows, ring_pose[j], ring_dec[j], False, state[_EPISODE], c, ring_arrive[j]
                )
                rows += 1
            counts[_BAD] += 1
            state[_N] = c
            if ring_tried[j] == _ALL_TRIED:
                counts[_DEAD_ENDS] += 1
                state[_NEED_RESET] = 1
        else:
            n += 1
            k = n % width
            ring_pose[k, 0], ring_pose[k, 1], ring_pose[k, 2] = nx, ny, nyaw
            ring_tried[k] = 0
            ring_arrive[k, 0], ring_arrive[k, 1] = linear, angular
            state[_N] = n
            if n - c > horizon:  # decisions c .. c + horizon all executed: c is good
                w = c % width
                _emit(
                    out, rows, ring_pose[w], ring_dec[w], True, state[_EPISODE], c, ring_arrive[w]
                )
                rows += 1
                state[_GOOD] += 1
                state[_C] = c + 1
            if at_goal(nx, ny, goal):
                goal_reached = True
                counts[_GOAL_ARRIVALS] += 1
                if reset_at_goal:
                    state[_NEED_RESET] = 1
        if trace.shape[0] > 0:
            trace[traced, 0] = state[_EPISODE]
            trace[traced, 1] = point
            trace[traced, 2] = d
            trace[traced, 3] = 1 if hit else 0
            trace[traced, 4] = 1 if goal_reached else 0
            trace[traced, 5] = c if hit else -1
            traced += 1
    return rows


class UnsupervisedWalker:
    """One robot collecting by the paper's rules, from its own seeded generator.

    Args:
        arena: the world, robot and goal (:meth:`Arena.build`).
        rng: every random draw (resets, choices) comes from it.
        rules: the labelling rules (the paper's by default).
        batch: records buffered per compiled call.
        motion: wheel slip and actuation latency (none by default).
        noise_rng: the generator slip is drawn from (needed when ``motion`` is on).
    """

    def __init__(
        self,
        arena: Arena,
        rng: np.random.Generator,
        rules: PaperRules | None = None,
        batch: int = 8192,
        motion: MotionRealism | None = None,
        noise_rng: np.random.Generator | None = None,
    ) -> None:
        self.arena = arena
        self.rng = rng
        self.rules = rules or PaperRules()
        motion = motion or MotionRealism()
        self._realistic = motion.active
        self._motion = motion.kernel_array(arena.period_s)
        self._noise_rng = noise_rng or np.random.default_rng(0)
        if self._realistic and noise_rng is None:
            raise ValueError("motion realism needs a noise_rng to draw slips from")
        self._driving = np.zeros(2)
        width = self.rules.horizon + 2
        self._state = np.zeros(5, dtype=np.int64)
        self._state[_NEED_RESET] = 1
        self._state[_EPISODE] = -1
        self._counts = np.zeros(len(COUNTERS), dtype=np.int64)
        self._ring_pose = np.zeros((width, 3))
        self._ring_dec = np.zeros(width, dtype=np.int8)
        self._ring_tried = np.zeros(width, dtype=np.int64)
        self._ring_arrive = np.zeros((width, 2))
        self._batch = batch
        self._no_trace = np.zeros((0, 6), dtype=np.int64)

    @property
    def good(self) -> int:
        """Good records emitted so far."""
        return int(self._state[_GOOD])

    @property
    def counts(self) -> dict[str, int]:
        """Decisions driven, collisions, dead ends, goal arrivals, episodes, bad records."""
        return {name: int(v) for name, v in zip(COUNTERS, self._counts, strict=True)}

    def _call(self, target_good: int, max_decisions: int, buffers: tuple, trace: NDArray) -> int:
        a, r = self.arena, self.rules
        rows = _walk(
            self.rng,
            self._noise_rng,
            self._motion,
            self._realistic,
            self._driving,
            a.polygons,
            a.centres,
            a.radii,
            a.moves,
            a.bumper,
            a.zones,
            a.bounds,
            a.goal,
            r.horizon,
            r.reset_at_goal,
            r.record_bad,
            target_good,
            max_decisions,
            self._state,
            self._counts,
            self._ring_pose,
            self._ring_dec,
            self._ring_tried,
            self._ring_arrive,
            *buffers,
            trace,
        )
        if rows < 0:
            raise WorldError("no start zone has room for the robot's bumper")
        return int(rows)

    def _buffers(self, size: int) -> tuple:
        return (
            np.empty((size, 3)),
            np.empty(size, dtype=np.int8),
            np.empty(size, dtype=np.bool_),
            np.empty(size, dtype=np.int64),
            np.empty(size, dtype=np.int64),
            np.empty((size, 2)),
        )

    def run(self, good: int, max_decisions: int | None = None) -> RawRecords:
        """Walk on until ``good`` more good records (or ``max_decisions`` in all); return them.

        Records come in the order they were judged: bad ones as their collision
        happens, good ones as they are confirmed.
        """
        if good < 0:
            raise ValueError(f"good must be >= 0, got {good}")
        target = self.good + good
        limit = np.iinfo(np.int64).max if max_decisions is None else int(max_decisions)
        parts: list[RawRecords] = []
        while self.good < target and self._counts[_DECISIONS] < limit:
            size = min(self._batch, 2 * (target - self.good) + 64)
            buffers = self._buffers(size)
            rows = self._call(target, limit, buffers, self._no_trace)
            parts.append(RawRecords(*(b[:rows].copy() for b in buffers)))
        return RawRecords.concat(parts)

    def trace(self, decisions: int) -> tuple[RawRecords, NDArray[np.int64]]:
        """Drive exactly ``decisions`` decisions, logging each; for tests and inspection.

        Returns the records judged meanwhile and a (decisions, 6) log of rows
        ``[episode, point, decision, collided, reached_goal, back_to]``: the point
        the decision was taken at, and after a collision the point the robot
        went back to (-1 otherwise).
        """
        log = np.zeros((decisions, 6), dtype=np.int64)
        buffers = self._buffers(decisions + 1)
        rows = self._call(np.iinfo(np.int64).max, np.iinfo(np.int64).max, buffers, log)
        return RawRecords(*(b[:rows].copy() for b in buffers)), log
