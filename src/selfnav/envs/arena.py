"""The paper's navigation task as a Gymnasium environment.

Actions are the three decisions (``Discrete(3)``: 0 straight, 1 left, 2 right).
Observations, by option: the 2x67 or 1x67 image the paper's CNN sees, or the raw
scan and compass bearing. An episode ends (``terminated``) on a collision or on
reaching the goal end, exactly where the paper resets the robot; the registered
id truncates after 1,000 decisions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from selfnav.data.images import image_width, scan_to_image
from selfnav.decision import Decision
from selfnav.frames import Pose, goal_direction
from selfnav.readings import check_bearings, check_scan, usable_ranges
from selfnav.sim.lidar import LidarConfig
from selfnav.sim.movers import scatter
from selfnav.sim.realism import Realism
from selfnav.sim.simulator import Simulator
from selfnav.sim.world import World

Observation = Literal["image2", "image1", "ranges"]
Reward = Literal["progress", "sparse"]


class ArenaEnv(gym.Env):
    """A differential-drive robot with a lidar and compass heading for a goal bearing.

    Args:
        world: a World, a path to a ``selfnav-world/1`` file, or None for the default
            arena generated from ``world_seed``.
        world_seed: seed of the generated arena when ``world`` is None.
        observation: ``"image2"`` (uint8 (2, 67)), ``"image1"`` (uint8 (1, 67)) or
            ``"ranges"`` (a dict of float32 ranges clipped to [0, max range] - +inf and
            NaN as max range, -inf as 0 - and the compass bearing in degrees).
        reward: ``"progress"``: metres gained along the goal bearing (towards the
            world's goal point, if it has one: the compass row then shows its bearing
            and an episode ends within its tolerance) each decision,
            minus ``collision_penalty`` on a collision, plus ``goal_bonus`` at the goal
            end; ``"sparse"``: only the penalty and the bonus.
        collision_penalty: subtracted on a collision.
        goal_bonus: added on reaching the goal end.
        goal_bearing_deg: the goal bearing, degrees clockwise from north.
        lidar: scanner configuration (noise options included).
        realism: sensor and motion realism, a :class:`~selfnav.sim.realism.Realism` or a
            profile name (``none``, ``urg04lx``, ``harsh``); drawn from the env's seeded
            generator.
        deskew: observe each scan de-skewed from odometry (with a realism whose scans
            take time, they are skewed along the robot's motion).
        render_mode: None or ``"rgb_array"`` (a top-down picture around the robot).
        movers: add this many people walking through the world
            (:func:`selfnav.sim.movers.scatter`, seed 0); a world's own movers are kept.
            Every ``reset`` starts them again from where they were at time 0, so an
            episode is fixed by its seed.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012 (gymnasium's API)

    def __init__(
        self,
        world: World | str | None = None,
        world_seed: int = 0,
        observation: Observation = "image2",
        reward: Reward = "progress",
        collision_penalty: float = 1.0,
        goal_bonus: float = 10.0,
        goal_bearing_deg: float = 0.0,
        lidar: LidarConfig | None = None,
        render_mode: str | None = None,
        realism: Realism | str | None = None,
        deskew: bool = False,
        movers: int = 0,
    ) -> None:
        if observation not in ("image2", "image1", "ranges"):
            raise ValueError(
                f"observation must be 'image2', 'image1' or 'ranges', got {observation!r}"
            )
        if reward not in ("progress", "sparse"):
            raise ValueError(f"reward must be 'progress' or 'sparse', got {reward!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        for name, value in (("collision_penalty", collision_penalty), ("goal_bonus", goal_bonus)):
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value >= 0)
            ):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if isinstance(world, str):
            world = World.load(world)
        self.world = world if world is not None else World.generate(seed=world_seed)
        if movers:
            self.world = scatter(self.world, movers, seed=0)
        self.sim = Simulator(
            self.world,
            lidar=lidar,
            goal_bearing_deg=goal_bearing_deg,
            realism=realism,
            deskew=deskew,
        )
        self.observation_kind = observation
        self.reward_kind = reward
        self.collision_penalty = float(collision_penalty)
        self.goal_bonus = float(goal_bonus)
        self.render_mode = render_mode
        self._goal_axis = np.array(goal_direction(goal_bearing_deg))
        cfg = self.sim.lidar.config
        width = image_width(cfg.beams)
        self.action_space = spaces.Discrete(3)
        if observation == "ranges":
            self.observation_space = spaces.Dict(
                {
                    "ranges": spaces.Box(0.0, cfg.max_range_m, (cfg.beams,), np.float32),
                    "bearing_deg": spaces.Box(0.0, 360.0, (1,), np.float32),
                }
            )
        else:
            rows = 2 if observation == "image2" else 1
            self.observation_space = spaces.Box(0, 255, (rows, width), np.uint8)
        self._bearing = 0.0
        self._ranges: NDArray[np.float64] = np.zeros(cfg.beams)

    # -- gymnasium API ---------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start an episode in a random start zone, or at ``options["pose"]``: a
        :class:`selfnav.Pose` or ``(x, y, yaw)``. Any other option is refused."""
        pose = _reset_pose(options)
        super().reset(seed=seed)
        self.sim.rng = self.np_random  # every draw comes from the env's own generator
        if self.sim.movers is not None:
            self.sim.movers.restart()
        self.sim.reset(pose)
        return self._observe(), self._info()

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (straight), 1 (left) or 2 (right), got {action!r}")
        result = self.sim.step(Decision(int(action) + 1))
        reward = 0.0 if self.reward_kind == "sparse" else self._progress(result.start, result.pose)
        if result.collided:
            reward -= self.collision_penalty
        if result.reached_goal:
            reward += self.goal_bonus
        terminated = result.collided or result.reached_goal
        observation = self._observe()
        info = self._info() | {
            "collided": result.collided,
            "reached_goal": result.reached_goal,
            "path_length_m": result.path_length_m,
        }
        # The one rule for bad sensor data: a scan a controller would refuse stops the
        # episode (truncated), saying why, instead of feeding the agent open space.
        fault = self._sensor_fault()
        if fault is not None:
            info["sensor_fault"] = fault
        return observation, reward, terminated, fault is not None, info

    def render(self) -> NDArray[np.uint8] | None:
        """A top-down RGB picture of the robot, its scan and the boxes around it."""
        if self.render_mode is None:
            return None
        from selfnav.viz.plots import render_rgb

        return render_rgb(self.world, self.sim.pose, self._ranges, self.sim.lidar.config)

    # -- helpers ---------------------------------------------------------------
    def _progress(self, start: Pose, end: Pose) -> float:
        """Metres gained along the goal bearing, or towards the goal point."""
        g = self.sim.goal_point
        if g is None:
            return float(self._goal_axis @ (end.as_array()[:2] - start.as_array()[:2]))
        return math.hypot(start.x - g.x, start.y - g.y) - math.hypot(end.x - g.x, end.y - g.y)

    def _observe(self) -> Any:
        self._ranges = self.sim.scan()
        self._bearing = self.sim.bearing_deg
        if self.observation_kind == "ranges":
            cfg = self.sim.lidar.config
            r = usable_ranges(self._ranges, cfg.max_range_m).astype(np.float32)
            return {"ranges": r, "bearing_deg": np.array([self._bearing % 360.0], np.float32)}
        rows = 2 if self.observation_kind == "image2" else 1
        return scan_to_image(
            self._ranges,
            self._bearing,
            self.sim.target_bearing_deg(),
            rows=rows,
            lidar=self.sim.lidar.config,
        )

    def _sensor_fault(self) -> str | None:
        try:
            check_scan(self._ranges, self.sim.lidar.config.beams)
            check_bearings(self._bearing, self.sim.target_bearing_deg())
        except ValueError as exc:
            return str(exc)
        return None

    def _info(self) -> dict[str, Any]:
        p = self.sim.pose
        return {"x": p.x, "y": p.y, "yaw": p.yaw, "bearing_deg": self._bearing}


def _reset_pose(options: Any) -> Pose | None:
    """The pose ``reset`` was asked for (``None``: a random start), or a clear refusal."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise ValueError(
            f"reset options must be a dict such as {{'pose': (x, y, yaw)}}, got "
            f"{type(options).__name__}"
        )
    unknown = sorted(map(str, set(options) - {"pose"}))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; the one option is 'pose'")
    pose = options.get("pose")
    if pose is None or isinstance(pose, Pose):
        return pose
    try:
        values = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError):
        values = np.empty(0)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f"options['pose'] must be (x, y, yaw), three finite numbers; got {pose!r}")
    return Pose(*(float(v) for v in values))
