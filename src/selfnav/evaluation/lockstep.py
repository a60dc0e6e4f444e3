"""Many runs of the protocol driven together: one batched decision per step across runs.

An evaluation is many independent runs (seeds x worlds) of one controller. Driven one
after the other, each decision pays Python overhead several times over; driven in
lockstep, every step scans all runs that share a world in one compiled call, decides
for all runs in one call of a :class:`BatchController` (one batched forward pass of a
CNN) and moves all runs that share a world in one compiled sweep.

Each run keeps its own simulator: its random draws (resets, sensor noise) come from
that simulator's generator in the order :func:`selfnav.evaluation.rollout.drive`
makes them, and each kernel computes a run's numbers as it does for the run alone, so
every run's trajectory is exactly the one ``drive`` gives it. Runs with realism,
moving obstacles or a goal point, or whose controller plans from the simulator's pose
(the expert), step their own simulator one by one inside the same loop. A CNN's run
that needs no Python between decisions skips the loop altogether: it is driven whole
in compiled code (:mod:`selfnav.evaluation.compiled_runs`), to the same trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from tqdm.auto import tqdm

from selfnav.controllers.base import Controller
from selfnav.controllers.cnn import CNNController
from selfnav.evaluation.compiled_runs import compiled_decider, drive_compiled, stepped_alone
from selfnav.evaluation.rollout import START_MODES, Trajectory, goal_point_array
from selfnav.frames import yaw_to_bearing_deg
from selfnav.sim.compass import read_bearing_deg
from selfnav.sim.compiled import Arena, step_runs
from selfnav.sim.simulator import Simulator

#: Decisions a compiled run makes between updates of a progress bar.
PROGRESS_CHUNK = 500


@runtime_checkable
class BatchController(Protocol):
    """A controller that decides for many robots in one call, each as ``decide`` would:
    one instance serves every run (it keeps no state between decisions)."""

    def decide_many(
        self,
        ranges: NDArray[np.float64],
        bearings_deg: NDArray[np.float64],
        goal_bearings_deg: NDArray[np.float64],
    ) -> NDArray[np.int8]:
        """Decision numbers (n,) 1..3 for scans (n, beams)."""
        ...


@dataclass(frozen=True)
class _Group:
    """Runs that share a world, a lidar and a robot: scanned and moved in one call each."""

    runs: NDArray[np.intp]
    rows: slice | NDArray[np.intp]  # the runs as a slice when consecutive (no copies)
    sim: Simulator
    arena: Arena


def _groups(sims: Sequence[Simulator], plain: NDArray[np.bool_]) -> list[_Group]:
    found: dict[tuple, list[int]] = {}
    for r in np.flatnonzero(plain).tolist():
        s = sims[r]
        robot = (s.robot.move_table().tobytes(), s.robot.bumper_array().tobytes())
        found.setdefault((id(s.world), s.lidar.config, robot), []).append(r)
    groups = []
    for runs in found.values():
        consecutive = runs == list(range(runs[0], runs[-1] + 1))
        index = np.array(runs, dtype=np.intp)
        rows = slice(runs[0], runs[-1] + 1) if consecutive else index
        first = sims[runs[0]]
        groups.append(_Group(index, rows, first, Arena.build(first.world, first.robot)))
    return groups


def drive_together(
    sims: Sequence[Simulator],
    controllers: BatchController | Sequence[Controller],
    decisions: int,
    start: str = "random",
    track: bool = False,
    progress: bool = False,
    desc: str = "driving",
) -> list[Trajectory]:
    """:func:`~selfnav.evaluation.rollout.drive` for every simulator at once.

    Args:
        sims: one simulator per run, each at its run's first pose (all with the same beams).
        controllers: one :class:`BatchController` for all runs, or one controller per run.
        decisions, start: as for ``drive``.
        track: move each simulator's own robot along with its run (for controllers that
            read ``sim.pose``); otherwise a run without realism keeps its pose here, and
            its simulator's robot stays where the run began.
    """
    if decisions <= 0:
        raise ValueError(f"decisions must be > 0, got {decisions}")
    if start not in START_MODES:
        raise ValueError(f"start must be one of {', '.join(START_MODES)}, got {start!r}")
    runs = len(sims)
    batch = controllers if isinstance(controllers, BatchController) else None
    each: Sequence[Controller] = () if batch is not None else controllers  # type: ignore[assignment]
    if batch is None and len(each) != runs:
        raise ValueError(f"need one controller per run: {runs} runs, {len(each)} controllers")
    beams = {s.lidar.config.beams for s in sims}
    if len(beams) != 1:
        raise ValueError(f"runs driven together need the same lidar beams, got {sorted(beams)}")
    # Runs a compiled loop can drive whole (see compiled_runs) go first, one call each.
    fast = [None if track else compiled_decider(s, batch or each[r]) for r, s in enumerate(sims)]
    if any(c is not None for c in fast):
        return _with_compiled(sims, controllers, decisions, start, progress, desc, fast)
    plain = np.array([not (track or stepped_alone(s)) for s in sims], dtype=bool)
    groups = _groups(sims, plain)
    stepped = np.flatnonzero(~plain).tolist()  # runs whose own simulator steps them
    noisy = [r for r in np.flatnonzero(plain).tolist() if _noisy(sims[r])]
    compass = [r for r in np.flatnonzero(plain).tolist() if sims[r].compass.noise_std_deg > 0]
    initial = [s.pose for s in sims]
    goal_bearings = np.array([s.goal_bearing_deg for s in sims])
    arenas = [Arena.build(s.world, s.robot, s.goal_bearing_deg, s.goal_margin_m) for s in sims]
    goal_axis = np.array([a.goal for a in arenas])  # [east, north, limit] per run

    # Run-major records: each run's arrays are contiguous views, filled a step at a time.
    n = decisions
    starts, ends = np.empty((runs, n, 3)), np.empty((runs, n, 3))
    chosen = np.empty((runs, n), dtype=np.int8)
    bearings, lengths = np.empty((runs, n)), np.empty((runs, n))
    collided, reached = np.zeros((runs, n), dtype=bool), np.zeros((runs, n), dtype=bool)
    scans = np.empty((runs, n, next(iter(beams))), dtype=np.float32)
    poses = np.array([p.as_array() for p in initial])
    ranges = np.empty((runs, scans.shape[2]))
    records = (ends, collided, lengths, reached)
    for i in tqdm(range(n), desc=desc, unit="step", disable=not progress, mininterval=0.5):
        starts[:, i] = poses
        b = yaw_to_bearing_deg(poses[:, 2])
        for r in compass:
            b[r] = read_bearing_deg(float(poses[r, 2]), sims[r].compass, sims[r].rng)
        for r in stepped:
            b[r] = sims[r].bearing_deg
        bearings[:, i] = b
        for g in groups:
            if isinstance(g.rows, slice):
                g.sim.lidar.cast_many(poses[g.rows], ranges[g.rows])
            else:
                ranges[g.rows] = g.sim.lidar.cast_many(poses[g.rows])
        for r in noisy:
            sims[r].lidar.add_noise(ranges[r], sims[r].rng)
        for r in stepped:
            ranges[r] = sims[r].scan()
            goal_bearings[r] = sims[r].target_bearing_deg()
        scans[:, i] = ranges
        if batch is not None:
            d = batch.decide_many(ranges, b, goal_bearings)
        else:
            d = np.array(
                [each[r].decide(ranges[r], b[r], float(goal_bearings[r])) for r in range(runs)],
                np.int8,
            )
        chosen[:, i] = d
        for g in groups:
            a = g.arena
            step_runs(
                g.runs, poses, d, a.moves, a.bumper, a.polygons, a.centres, a.radii,
                goal_axis, i, records,
            )  # fmt: skip
        for r in stepped:
            result = sims[r].step(int(d[r]))
            poses[r] = ends[r, i] = result.pose.as_array()
            collided[r, i], lengths[r, i] = result.collided, result.path_length_m
            reached[r, i] = result.reached_goal
        for r in np.flatnonzero(collided[:, i] | reached[:, i]).tolist():
            poses[r] = sims[r].reset(initial[r] if start == "initial" else None).as_array()
    return [
        Trajectory(
            starts[r],
            ends[r],
            chosen[r],
            bearings[r],
            collided[r],
            reached[r],
            lengths[r],
            scans[r],
            s.goal_bearing_deg,
            s.robot.decision_period_s,
            goal_point_array(s),
        )
        for r, s in enumerate(sims)
    ]


def _with_compiled(
    sims: Sequence[Simulator],
    controllers: BatchController | Sequence[Controller],
    decisions: int,
    start: str,
    progress: bool,
    desc: str,
    fast: list[CNNController | None],
) -> list[Trajectory]:
    """:func:`drive_together` with each run that has a ``fast`` controller driven by it
    in one compiled loop, and the others in lockstep."""
    found: dict[int, Trajectory] = {}
    total = sum(c is not None for c in fast) * decisions
    with tqdm(total=total, desc=desc, unit="dec", disable=not progress, mininterval=0.5) as bar:
        chunk = PROGRESS_CHUNK if progress else None
        for r, controller in enumerate(fast):
            if controller is not None:
                found[r] = drive_compiled(sims[r], controller, decisions, start, chunk, bar)
    rest = [r for r in range(len(sims)) if r not in found]
    if rest:
        batch = isinstance(controllers, BatchController)
        others = controllers if batch else [controllers[r] for r in rest]  # type: ignore[index]
        driven = drive_together(
            [sims[r] for r in rest], others, decisions, start, False, progress, desc
        )
        found.update(zip(rest, driven, strict=True))
    return [found[r] for r in range(len(sims))]


def _noisy(sim: Simulator) -> bool:
    c = sim.lidar.config
    return bool(c.noise or c.dropout_prob > 0)
