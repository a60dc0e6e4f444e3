"""What the labels allow: the decision rule over exact branching labels, seeing more or less.

A *label oracle* decides as a multi-label network would if its outputs were the exact
labels (``DecisionRule`` over ``BranchingLabeller``'s safe / progress for the state it
is in), so its success is the ceiling of a perfect network for those labels. What
the labeller may see (``--views``) says where that ceiling comes from:

* ``map``: the whole world (the labels the networks are trained on);
* ``local:R``: the world's obstacles within R metres of the robot, all round, no
  occlusion (what a perfect local map would give);
* ``scan``: only the surfaces the current scan hit, everything else free (a perfect
  reasoner on one scan that assumes the best of what it cannot see);
* ``shadow``: the same, with the space behind each surface closed: the robot may only
  drive where the scan saw free (the rear, outside the field of view, stays open);
* ``memory:K``: the surfaces of the last K scans, placed by the true poses;
* ``stride:K``: the surfaces of every K-th beam only, as a ``2x67`` image samples them
  (K = 10), neighbours joined up to ``STRIDE_JUMP_M`` apart (a gap the bumper cannot
  pass anyway).

Scan surfaces are thin boxes along runs of neighbouring hits (a jump in range of more
than ``JUMP_M`` breaks a run), simplified to ``SIMPLIFY_M``; isolated hits are small
squares. Every run is one seed of the paper's protocol (random start zones) on unseen
worlds ``layouts.generate(kind, 1000 + k)``; success = arrivals / (arrivals + collisions).

    .venv/bin/python benchmarks/bench_oracle.py --kind office --worlds 5 --decisions 2000
    .venv/bin/python benchmarks/bench_oracle.py --views map scan shadow --safety-horizon 14
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections import deque

import numpy as np
from numpy.typing import NDArray

from selfnav.decision import Decision
from selfnav.evaluation.lockstep import drive_together
from selfnav.evaluation.metrics import run_metrics
from selfnav.evaluation.protocol import UNSEEN_WORLD_SEED, shortest_paths
from selfnav.model.spec import CLASSES, DecisionRule
from selfnav.sim import layouts
from selfnav.sim.branching import BranchingLabeller
from selfnav.sim.compiled import Arena
from selfnav.sim.geometry import point_polygon_distance
from selfnav.sim.obstacles import Obstacles
from selfnav.sim.simulator import Simulator

#: Neighbouring hits further apart than this lie on different surfaces, metres.
JUMP_M = 0.15
#: Surfaces are kept to this of the hits, metres (Douglas-Peucker).
SIMPLIFY_M = 0.001
#: Thickness of a surface box, and side of an isolated hit's square, metres: thin, as
#: 1 cm of it already turns 1 % of the office's safe labels unsafe.
THICK_M = 0.002
#: Hits of a strided scan this close lie on one surface, metres (under the bumper's width).
STRIDE_JUMP_M = 0.55
#: Scan worlds sit this far from their (unused) walls, metres.
OFFSET_M = 500.0


def simplify(points: NDArray[np.float64], tolerance: float) -> list[int]:
    """Indices of the points Douglas-Peucker keeps of a polyline."""
    keep = [0, len(points) - 1]
    stack = [(0, len(points) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        d = points[b] - points[a]
        rel = points[a + 1 : b] - points[a]
        dist = np.abs(d[0] * rel[:, 1] - d[1] * rel[:, 0]) / max(float(np.hypot(*d)), 1e-12)
        i = int(np.argmax(dist))
        if dist[i] > tolerance:
            keep.append(a + 1 + i)
            stack += [(a, a + 1 + i), (a + 1 + i, b)]
    return sorted(keep)


def segment_boxes(starts: NDArray, ends: NDArray) -> NDArray[np.float64]:
    """Boxes ``[x, y, w, h, yaw]`` covering segments (n, 2) -> (n, 2), ``THICK_M`` thick."""
    d = ends - starts
    length = np.hypot(d[:, 0], d[:, 1]) + THICK_M
    mid = (starts + ends) / 2
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.column_stack([mid, length, np.full(len(mid), THICK_M), yaw])


def surfaces(
    xy: NDArray[np.float64], hit: NDArray[np.bool_], jump_m: float = JUMP_M
) -> NDArray[np.float64]:
    """Boxes along the runs of neighbouring hits of one scan (beam order), a run broken
    where two hits lie ``jump_m`` apart or more."""
    boxes = []
    run: list[int] = []
    for i in range(len(xy) + 1):
        joins = i < len(xy) and hit[i] and bool(run) and np.hypot(*(xy[i] - xy[run[-1]])) < jump_m
        if run and not joins:
            pts = xy[run]
            if len(run) == 1:
                boxes.append(np.array([[*pts[0], THICK_M, THICK_M, 0.0]]))
            else:
                k = simplify(pts, SIMPLIFY_M)
                boxes.append(segment_boxes(pts[k[:-1]], pts[k[1:]]))
            run = []
        if i < len(xy) and hit[i]:
            run.append(i)
    return np.vstack(boxes) if boxes else np.zeros((0, 5))


def shadows(x: float, y: float, heading: NDArray, ranges: NDArray, far_m: float) -> NDArray:
    """Boxes closing the space behind each surface: along the farther beam of each jump."""
    r = np.where(np.isfinite(ranges) & (ranges > 0), ranges, far_m)
    near, far = r[:-1], r[1:]
    jumps = np.flatnonzero(np.abs(far - near) > JUMP_M)
    lo = np.minimum(near[jumps], far[jumps])
    hi = np.maximum(near[jumps], far[jumps])
    beam = np.where(near[jumps] < far[jumps], jumps + 1, jumps)
    direction = np.column_stack([np.cos(heading[beam]), np.sin(heading[beam])])
    origin = np.array([x, y])
    return segment_boxes(origin + lo[:, None] * direction, origin + hi[:, None] * direction)


class LabelOracle:
    """The decision rule over exact labels of the state, on the world its view shows."""

    def __init__(self, sim: Simulator, view: str, horizon: int, safety_horizon: int) -> None:
        self.sim, self.view = sim, view
        self.horizon, self.safety_horizon = horizon, safety_horizon
        self.arena = Arena.build(sim.world, sim.robot)
        self.map_labeller = BranchingLabeller(self.arena, horizon, safety_horizon)
        self.angles = sim.lidar.config.angles()
        self.far_m = sim.lidar.config.max_range_m
        memory = int(view.split(":")[1]) if view.startswith("memory:") else 1
        self.stride = int(view.split(":")[1]) if view.startswith("stride:") else 1
        self.history: deque[NDArray] = deque(maxlen=memory)
        self.rule = DecisionRule()
        self.last: tuple[float, float] | None = None

    def decide(
        self, ranges: NDArray, bearing_deg: float, goal_bearing_deg: float = 0.0
    ) -> Decision:
        p = self.sim.pose
        pose = np.array([[p.x, p.y, p.yaw]])
        if self.view == "map":
            labels = self.map_labeller.label(pose)
        else:
            labels = BranchingLabeller(
                self._seen(p.x, p.y, p.yaw, ranges), self.horizon, self.safety_horizon
            ).label(pose + np.array([OFFSET_M, OFFSET_M, 0.0]))
        outputs = np.concatenate([labels.safe[0], np.nan_to_num(labels.progress_m[0])])
        return Decision.parse(CLASSES[int(self.rule.choose(outputs[None])[0])])

    def _seen(self, x: float, y: float, yaw: float, ranges: NDArray) -> Arena:
        a = self.arena
        if self.view.startswith("local:"):
            reach = float(self.view.split(":")[1])
            near = [point_polygon_distance(x, y, poly) < reach for poly in a.polygons]
            keep = np.array(near)
            return dataclasses.replace(
                a,
                polygons=a.polygons[keep].copy(),
                centres=a.centres[keep].copy(),
                radii=a.radii[keep].copy(),
            )
        if self.last is not None and np.hypot(x - self.last[0], y - self.last[1]) > 3.0:
            self.history.clear()  # a reset: earlier scans were of another place
        self.last = (x, y)
        r = np.asarray(ranges, dtype=np.float64)[:: self.stride]
        heading = (yaw + self.angles)[:: self.stride]
        hit = np.isfinite(r) & (r > 0)
        xy = np.column_stack(
            [x + np.where(hit, r, 0) * np.cos(heading), y + np.where(hit, r, 0) * np.sin(heading)]
        )
        boxes = [surfaces(xy, hit, JUMP_M if self.stride == 1 else STRIDE_JUMP_M)]
        if self.view == "shadow":
            boxes.append(shadows(x, y, heading, r, self.far_m))
        self.history.append(np.vstack(boxes))
        every = np.vstack(list(self.history))
        every[:, :2] += OFFSET_M
        o = Obstacles.from_boxes(every, 2 * OFFSET_M + 100, 2 * OFFSET_M + 100)
        goal = a.goal.copy()
        goal[2] += OFFSET_M * (goal[0] + goal[1])
        return dataclasses.replace(
            a,
            polygons=np.ascontiguousarray(o.polygons),
            centres=np.ascontiguousarray(o.centres),
            radii=np.ascontiguousarray(o.radii),
            goal=goal,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kind", choices=layouts.KINDS, default="office")
    parser.add_argument("--worlds", type=int, default=5)
    parser.add_argument("--decisions", type=int, default=2000)
    parser.add_argument("--horizon", type=int, default=7)
    parser.add_argument("--safety-horizon", type=int, default=14)
    parser.add_argument("--views", nargs="+", default=["map", "local:3", "scan", "stride:10"])
    args = parser.parse_args()
    for view in args.views:
        started = time.process_time()
        arrivals = collisions = 0
        directions = []
        for k in range(args.worlds):
            world = layouts.generate(args.kind, UNSEEN_WORLD_SEED + k)
            sim = Simulator(world, seed=0)
            oracle = LabelOracle(sim, view, args.horizon, args.safety_horizon)
            (trajectory,) = drive_together([sim], [oracle], args.decisions, "random", True)
            planner = shortest_paths(world, sim.robot.bumper_extent_m, 0.0)
            m = run_metrics(trajectory, 0.0, planner.length)
            arrivals, collisions = arrivals + m.goal_arrivals, collisions + m.collisions
            directions.append(m.direction)
        row = {
            "kind": args.kind, "view": view, "horizon": args.horizon,
            "safety_horizon": args.safety_horizon, "worlds": args.worlds,
            "decisions": args.decisions, "arrivals": arrivals, "collisions": collisions,
            "success": round(100 * arrivals / max(1, arrivals + collisions), 1),
            "direction": round(100 * float(np.mean(directions)), 1),
            "cpu_s": round(time.process_time() - started, 1),
        }  # fmt: skip
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
