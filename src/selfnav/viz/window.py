"""A window to watch the robot and to drive it by hand (pygame-ce, an optional extra).

The view shows the robot's neighbourhood from above with its scan, the 2x67
image the CNN would see, the last decision and the counts so far. Three loops
use it: watching a controller live, replaying a saved run, and driving with the
arrow keys (up: straight, left, right; Esc or q: stop). Every loop takes
``max_frames`` so tests can run it headless under SDL's dummy video driver.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from selfnav.collection.manual import ManualSession
from selfnav.controllers.base import Controller
from selfnav.data.images import scan_to_image
from selfnav.decision import Decision
from selfnav.evaluation.rollout import Trajectory
from selfnav.frames import Pose
from selfnav.sim.lidar import LidarConfig
from selfnav.sim.simulator import Simulator
from selfnav.sim.world import World

MAP_PX, PANEL_PX = 600, 320
KEYS = {
    "up": Decision.STRAIGHT,
    "w": Decision.STRAIGHT,
    "left": Decision.LEFT,
    "a": Decision.LEFT,
    "right": Decision.RIGHT,
    "d": Decision.RIGHT,
}


def _pygame():  # imported lazily: an optional extra
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise ImportError("the window needs pygame-ce: pip install 'selfnav[window]'") from None
    return pygame


class View:
    """Draws one frame: the map around the robot, its scan, its image and the counts."""

    def __init__(
        self, world: World, lidar: LidarConfig | None = None, metres_across: float = 13.0
    ) -> None:
        self.pg = _pygame()
        self.pg.display.init()
        self.pg.font.init()
        self.world, self.lidar = world, lidar or LidarConfig()
        self.scale = MAP_PX / metres_across
        self.screen = self.pg.display.set_mode((MAP_PX + PANEL_PX, MAP_PX))
        self.pg.display.set_caption("selfnav")
        self.font = self.pg.font.Font(None, 24)

    def _to_px(self, centre: Pose, x: NDArray | float, y: NDArray | float):
        return (
            MAP_PX / 2 + (np.asarray(x) - centre.x) * self.scale,
            MAP_PX / 2 - (np.asarray(y) - centre.y) * self.scale,
        )

    def draw(
        self,
        pose: Pose,
        ranges: NDArray[np.float64],
        bearing_deg: float,
        goal_bearing_deg: float,
        lines: list[str],
    ) -> None:
        pg, screen = self.pg, self.screen
        screen.fill((235, 235, 235))
        for poly in self.world.obstacles.polygons:
            px, py = self._to_px(pose, poly[:, 0], poly[:, 1])
            pg.draw.polygon(screen, (139, 90, 43), list(zip(px, py, strict=True)))
        for zone in self.world.start_zones:
            cx, cy = self._to_px(pose, zone.x, zone.y)
            pg.draw.circle(screen, (255, 255, 255), (float(cx), float(cy)), zone.r * self.scale)
        angles = pose.yaw + self.lidar.angles()
        shown = np.where(np.isfinite(ranges), ranges, self.lidar.max_range_m)
        ex, ey = self._to_px(pose, pose.x + shown * np.cos(angles), pose.y + shown * np.sin(angles))
        for k in range(0, len(angles), 6):
            pg.draw.line(screen, (240, 150, 150), (MAP_PX / 2, MAP_PX / 2), (ex[k], ey[k]))
        for k in np.flatnonzero(np.isfinite(ranges)).tolist():
            pg.draw.circle(screen, (200, 0, 0), (float(ex[k]), float(ey[k])), 2)
        pg.draw.circle(screen, (31, 119, 180), (MAP_PX / 2, MAP_PX / 2), 0.3 * self.scale)
        nose = (
            MAP_PX / 2 + 0.6 * self.scale * math.cos(pose.yaw),
            MAP_PX / 2 - 0.6 * self.scale * math.sin(pose.yaw),
        )
        pg.draw.line(screen, (0, 0, 0), (MAP_PX / 2, MAP_PX / 2), nose, 3)
        pg.draw.rect(screen, (255, 255, 255), (MAP_PX, 0, PANEL_PX, MAP_PX))
        image = scan_to_image(ranges, bearing_deg, goal_bearing_deg, rows=2, lidar=self.lidar)
        rgb = np.repeat(image.T[:, :, None], 3, axis=2)
        surface = pg.surfarray.make_surface(rgb)
        screen.blit(pg.transform.scale(surface, (PANEL_PX - 20, 80)), (MAP_PX + 10, 20))
        for k, line in enumerate(lines):
            screen.blit(self.font.render(line, True, (0, 0, 0)), (MAP_PX + 10, 120 + 26 * k))
        pg.display.flip()

    def pixels(self) -> NDArray[np.uint8]:
        """The current frame as an RGB array (height, width, 3)."""
        return np.transpose(self.pg.surfarray.array3d(self.screen), (1, 0, 2))

    def events(self) -> Iterator[str]:
        """Names of keys pressed since the last call; ``"quit"`` when the window closes."""
        for event in self.pg.event.get():
            if event.type == self.pg.QUIT:
                yield "quit"
            elif event.type == self.pg.KEYDOWN:
                name = self.pg.key.name(event.key)
                yield "quit" if name in ("escape", "q") else name

    def close(self) -> None:
        self.pg.display.quit()


def drive_by_hand(
    session: ManualSession, view: View, max_frames: int | None = None, fps: int = 30
) -> ManualSession:
    """The keyboard loop: each arrow key is one decision; Esc, q or closing the window ends."""
    clock = view.pg.time.Clock()
    last = "press an arrow key"
    frames = 0
    try:
        while max_frames is None or frames < max_frames:
            frames += 1
            keys = list(view.events())
            if "quit" in keys:
                break
            for key in keys:
                if key in KEYS:
                    result = session.apply(KEYS[key])
                    last = f"{result.decision.name}{' - collision!' if result.collided else ''}"
            view.draw(
                session.sim.pose,
                session.ranges,
                session.bearing_deg,
                session.sim.goal_bearing_deg,
                [
                    f"last: {last}",
                    f"decisions: {session.decisions}",
                    f"collisions: {session.collisions}",
                    f"resets: {session.resets}",
                    "arrows: drive   Esc/q: stop",
                ],
            )
            clock.tick(fps)
    finally:
        session.flush()
    return session


def watch_live(
    sim: Simulator,
    controller: Controller,
    decisions: int,
    view: View,
    fps: int = 8,
    max_frames: int | None = None,
) -> int:
    """Drive ``controller`` and show each decision; returns the decisions made."""
    clock = view.pg.time.Clock()
    collisions = made = 0
    while made < decisions and (max_frames is None or made < max_frames):
        if "quit" in list(view.events()):
            break
        ranges, bearing = sim.scan(), sim.bearing_deg
        view.draw(
            sim.pose,
            ranges,
            bearing,
            sim.goal_bearing_deg,
            [f"decision {made + 1} of {decisions}", f"collisions: {collisions}"],
        )
        result = sim.step(controller.decide(ranges, bearing, sim.goal_bearing_deg))
        made += 1
        collisions += int(result.collided)
        if result.collided or result.reached_goal:
            sim.reset()
        clock.tick(fps)
    return made


def replay(run: Trajectory, view: View, fps: int = 8, max_frames: int | None = None) -> int:
    """Show a saved run decision by decision; returns the frames shown."""
    if len(run.scans) != len(run):
        raise ValueError("this run was recorded without scans; nothing to replay")
    clock = view.pg.time.Clock()
    collisions = np.cumsum(run.collided)
    shown = 0
    for i in range(len(run)):
        if (max_frames is not None and shown >= max_frames) or "quit" in list(view.events()):
            break
        view.draw(
            Pose.from_array(run.starts[i]),
            run.scans[i].astype(np.float64),
            float(run.bearings_deg[i]),
            run.goal_bearing_deg,
            [
                f"decision {i + 1} of {len(run)}",
                Decision(int(run.decisions[i])).name,
                f"collisions so far: {collisions[i]}",
            ],
        )
        shown += 1
        clock.tick(fps)
    return shown
