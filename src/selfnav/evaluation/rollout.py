"""Driving a controller through the simulator: the loop shared by demos and evaluation.

The paper's protocol: decide, move, and reset to a random start zone whenever
the robot collides or reaches the goal end; record every decision.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from tqdm.auto import tqdm

from selfnav import atomic
from selfnav.controllers.base import Controller
from selfnav.sim.simulator import Simulator

RUN_FORMAT = "selfnav-run/1"
#: Where episodes start after a reset: the paper's random start zones, or the initial pose.
START_MODES = ("random", "initial")
#: Fields a run file may lack (written before they existed).
_OPTIONAL = frozenset({"goal_point"})


@dataclass(frozen=True)
class Trajectory:
    """One run, decision by decision.

    Attributes:
        starts: (n, 3) pose each decision was taken at.
        ends: (n, 3) pose after its move (at first contact for a collision), before any reset.
        decisions: (n,) decision numbers 1..3.
        bearings_deg: (n,) compass bearing read before each decision.
        collided: (n,) whether the move touched an obstacle.
        reached_goal: (n,) whether the move ended at the goal end.
        path_length_m: (n,) distance driven by each move.
        scans: (n, beams) float32 ranges each decision was taken on (REP 117); empty
            (0, 0) when the run was built without them.
        goal_bearing_deg: the goal bearing of the run.
        decision_period_s: how long each move lasted, seconds.
        goal_point: ``[x, y, r]`` of the run's goal point, or empty (0,) when the goal
            is the bearing; each decision's goal bearing is then the bearing from its
            start to the point.
    """

    starts: NDArray[np.float64]
    ends: NDArray[np.float64]
    decisions: NDArray[np.int8]
    bearings_deg: NDArray[np.float64]
    collided: NDArray[np.bool_]
    reached_goal: NDArray[np.bool_]
    path_length_m: NDArray[np.float64]
    scans: NDArray[np.float32] = field(default_factory=lambda: np.empty((0, 0), np.float32))
    goal_bearing_deg: float = 0.0
    decision_period_s: float = 3.2
    goal_point: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))

    def __len__(self) -> int:
        return len(self.decisions)

    def save(self, path: str | Path) -> Path:
        """Write the run as a compressed ``.npz`` (plain arrays; loading runs no code)."""
        path = Path(path)
        with atomic.atomic_path(path) as tmp, open(tmp, "wb") as handle:
            np.savez_compressed(
                handle,
                format=np.array(RUN_FORMAT),
                **{f.name: np.asarray(getattr(self, f.name)) for f in self._saved()},  # type: ignore[arg-type]
            )
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a run written by :meth:`save`; errors name the file and the problem."""
        path = Path(path)
        try:
            with path.open("rb") as handle, np.load(handle, allow_pickle=False) as data:
                found = str(data["format"]) if "format" in data else None
                if found != RUN_FORMAT:
                    raise ValueError(f"{path}: not a {RUN_FORMAT} run (format {found!r})")
                values = {
                    f.name: data[f.name]
                    for f in fields(cls)
                    if f.name in data or f.name not in _OPTIONAL
                }
        except (OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path}: cannot read run ({exc})") from None
        except ValueError as exc:  # a damaged array inside the archive
            if str(exc).startswith(str(path)):
                raise
            raise ValueError(f"{path}: cannot read run ({str(exc)[:100]})") from None
        values["goal_bearing_deg"] = float(values["goal_bearing_deg"])
        values["decision_period_s"] = float(values["decision_period_s"])
        return cls(**values)

    def _saved(self) -> list:
        # A run without a goal point is written as before goal points existed.
        return [f for f in fields(self) if f.name != "goal_point" or self.goal_point.size]

    @property
    def resets(self) -> NDArray[np.bool_]:
        """(n,) whether the robot was reset after each decision."""
        return self.collided | self.reached_goal

    def path_pieces(self) -> list[NDArray[np.float64]]:
        """Driven paths (m, 2) between resets, for plotting."""
        pieces, current = [], [self.starts[0, :2]] if len(self.starts) else []
        following = np.vstack([self.starts[1:, :2], self.ends[-1:, :2]])
        for end, reset, nxt in zip(self.ends[:, :2], self.resets, following, strict=True):
            current.append(end)
            if reset:
                pieces.append(np.array(current))
                current = [nxt]
        if len(current) > 1:
            pieces.append(np.array(current))
        return pieces


def drive(
    sim: Simulator,
    controller: Controller,
    decisions: int,
    progress: bool = False,
    desc: str = "driving",
    start: str = "random",
) -> Trajectory:
    """Run ``controller`` for ``decisions`` moves from the simulator's current pose.

    ``start`` says where an episode begins after a reset: ``random`` (the paper's:
    a random start zone, a random yaw) or ``initial`` (the pose this run began at,
    so every episode is a full traverse from the initial start).
    """
    if decisions <= 0:
        raise ValueError(f"decisions must be > 0, got {decisions}")
    if start not in START_MODES:
        raise ValueError(f"start must be one of {', '.join(START_MODES)}, got {start!r}")
    initial = sim.pose
    n = decisions
    starts, ends = np.empty((n, 3)), np.empty((n, 3))
    chosen = np.empty(n, dtype=np.int8)
    bearings, lengths = np.empty(n), np.empty(n)
    collided, goal = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    scans = np.empty((n, sim.lidar.config.beams), dtype=np.float32)
    for i in tqdm(range(n), desc=desc, unit="dec", disable=not progress, mininterval=0.5):
        starts[i] = sim.pose.as_array()
        bearings[i] = sim.bearing_deg
        ranges = sim.scan()
        scans[i] = ranges
        decision = controller.decide(ranges, bearings[i], sim.target_bearing_deg())
        result = sim.step(decision)
        chosen[i] = int(decision)
        ends[i] = result.pose.as_array()
        collided[i], goal[i], lengths[i] = (
            result.collided,
            result.reached_goal,
            result.path_length_m,
        )
        if result.collided or result.reached_goal:
            sim.reset(initial if start == "initial" else None)
    return Trajectory(
        starts,
        ends,
        chosen,
        bearings,
        collided,
        goal,
        lengths,
        scans,
        sim.goal_bearing_deg,
        sim.robot.decision_period_s,
        goal_point_array(sim),
    )


def goal_point_array(sim: Simulator) -> NDArray[np.float64]:
    """``[x, y, r]`` of the simulator's goal point, or an empty array without one."""
    g = sim.goal_point
    return np.empty(0) if g is None else np.array([g.x, g.y, g.r])
