"""An animated replay of a run: GIF through Pillow, MP4 where ffmpeg is installed.

Each frame shows the robot in its neighbourhood with its scan, the path so far,
the 2x67 image it decided on, the decision, and the run's counts up to then.
The arena is drawn once; each frame only moves the robot's artists.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from selfnav import atomic
from selfnav.data.images import scan_to_image
from selfnav.decision import Decision
from selfnav.evaluation.rollout import Trajectory
from selfnav.frames import Pose
from selfnav.sim.lidar import LidarConfig
from selfnav.sim.world import World


def frame_indices(n: int, every: int = 1, max_frames: int = 300) -> np.ndarray:
    """Decisions to draw: every ``every``-th, thinned evenly to at most ``max_frames``."""
    if every < 1 or max_frames < 1:
        raise ValueError("every and max_frames must be >= 1")
    picked = np.arange(0, n, every)
    if len(picked) > max_frames:
        picked = picked[np.linspace(0, len(picked) - 1, max_frames).round().astype(int)]
    return picked


def animate_run(
    run: Trajectory,
    world: World,
    out: str | Path,
    every: int = 1,
    max_frames: int = 300,
    fps: int = 8,
    lidar: LidarConfig | None = None,
) -> Path:
    """Write the replay to ``out`` (``.gif`` or ``.mp4``); returns the path."""
    from matplotlib import animation
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    from selfnav.viz.plots import draw_arena, new_figure, scan_points

    out = Path(out)
    if out.suffix not in (".gif", ".mp4"):
        raise ValueError(f"{out}: the replay must be a .gif or an .mp4")
    if out.suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise ValueError("writing .mp4 needs ffmpeg on the PATH; write a .gif instead")
    if len(run.scans) != len(run):
        raise ValueError("this run was recorded without scans; nothing to replay")
    lidar = lidar or LidarConfig()
    frames = frame_indices(len(run), every, max_frames)
    collisions = np.cumsum(run.collided)
    arrivals = np.cumsum(run.reached_goal)

    fig = new_figure(figsize=(8, 5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.3, 1), height_ratios=(1, 1.4))
    ax_map = fig.add_subplot(grid[:, 0])
    ax_img = fig.add_subplot(grid[0, 1])
    ax_text = fig.add_subplot(grid[1, 1])
    draw_arena(ax_map, world)
    (path_line,) = ax_map.plot([], [], color="tab:blue", lw=0.8)
    rays = LineCollection([], colors="tab:red", linewidths=0.3, alpha=0.5)
    ax_map.add_collection(rays)
    (hits,) = ax_map.plot([], [], ".", color="tab:red", ms=1.5)
    body = Circle((0.0, 0.0), 0.3, color="tab:blue")
    ax_map.add_patch(body)
    (nose,) = ax_map.plot([], [], color="black", lw=2)
    image = ax_img.imshow(
        np.zeros((2, 67)), cmap="gray", vmin=0, vmax=255, aspect="auto", interpolation="nearest"
    )
    ax_img.set_yticks([0, 1], ["compass", "lidar"])
    ax_img.set_title("2x67 image", fontsize=9)
    ax_text.axis("off")
    text = ax_text.text(
        0.0, 0.9, "", va="top", fontsize=10, family="monospace", transform=ax_text.transAxes
    )
    positions = run.starts[:, :2]
    reach = lidar.max_range_m + 0.5

    def draw(i: int) -> None:
        pose = Pose.from_array(run.starts[i])
        ranges = run.scans[i].astype(np.float64)
        ends = scan_points(pose, ranges, lidar)
        rays.set_segments([[(pose.x, pose.y), (ex, ey)] for ex, ey in ends[::4]])
        hit = np.isfinite(ranges)
        hits.set_data(ends[hit, 0], ends[hit, 1])
        body.center = (pose.x, pose.y)
        nose.set_data(
            [pose.x, pose.x + 0.6 * np.cos(pose.yaw)], [pose.y, pose.y + 0.6 * np.sin(pose.yaw)]
        )
        resets_before = np.flatnonzero(run.resets[:i])
        start = resets_before[-1] + 1 if resets_before.size else 0  # path since the last reset
        path_line.set_data(positions[start : i + 1, 0], positions[start : i + 1, 1])
        ax_map.set_xlim(pose.x - reach, pose.x + reach)
        ax_map.set_ylim(pose.y - reach, pose.y + reach)
        ax_map.set_title(f"decision {i + 1} of {len(run)}", fontsize=9)
        image.set_data(
            scan_to_image(
                run.scans[i], run.bearings_deg[i], run.goal_bearing_deg, rows=2, lidar=lidar
            )
        )
        decision = Decision(int(run.decisions[i])).name
        outcome = "collision" if run.collided[i] else ("goal" if run.reached_goal[i] else "ok")
        text.set_text(
            f"decision: {decision}\noutcome: {outcome}\n"
            f"bearing: {run.bearings_deg[i]:.1f} deg\n"
            f"collisions so far: {collisions[i]}\n"
            f"goal arrivals so far: {arrivals[i]}"
        )

    writer = (
        animation.PillowWriter(fps=fps) if out.suffix == ".gif" else animation.FFMpegWriter(fps=fps)
    )
    draw(int(frames[0]))
    fig.canvas.draw()
    fig.set_layout_engine("none")  # lay out once; the frames only move artists
    with atomic.atomic_path(out) as tmp, writer.saving(fig, str(tmp), dpi=fig.dpi):
        for i in frames:
            draw(int(i))
            writer.grab_frame()
    return out
