"""Pictures: the arena (the paper's Figure A1), paths, and a scan beside its images (Figure 2).

Figures are built as bare ``matplotlib.figure.Figure`` objects on the Agg canvas,
never through pyplot, so they draw without a screen and leave a user's backend alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle
from numpy.typing import NDArray

from selfnav import atomic
from selfnav.data.images import scan_to_image
from selfnav.evaluation.protocol import Evaluation
from selfnav.frames import Pose
from selfnav.sim.lidar import LidarConfig
from selfnav.sim.world import World

TILE_M = 0.5
BOX_COLOUR = "#8b5a2b"


def new_figure(
    figsize: tuple[float, float],
    dpi: float = 100.0,
    layout: Literal["constrained"] | None = "constrained",
) -> Figure:
    """A figure on its own Agg canvas, outside pyplot's global state."""
    fig = Figure(figsize=figsize, dpi=dpi, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def draw_arena(ax: Axes, world: World, tiles: bool = False) -> None:
    """Walls, boxes, numbered start zones and the goal point (a green disc of its
    tolerance, if the world has one) in world coordinates (metres)."""
    if tiles:
        nx, ny = int(np.ceil(world.width / TILE_M)), int(np.ceil(world.length / TILE_M))
        checker = (np.add.outer(np.arange(ny), np.arange(nx)) % 2).astype(float)
        ax.imshow(
            checker,
            cmap="Greys",
            vmin=-6,
            vmax=8,
            origin="lower",
            interpolation="nearest",
            extent=(0, nx * TILE_M, 0, ny * TILE_M),
            zorder=0,
        )
    polygons = world.obstacles.polygons[: world.obstacles.n_boxes]
    boxes = [Polygon(poly, closed=True) for poly in polygons]
    ax.add_collection(PatchCollection(boxes, facecolor=BOX_COLOUR, edgecolor="black", lw=0.3))
    for i, zone in enumerate(world.start_zones):
        ax.add_patch(Circle((zone.x, zone.y), zone.r, facecolor="white", edgecolor="black", lw=0.6))
        ax.text(zone.x, zone.y, str(i), ha="center", va="center", fontsize=5, clip_on=True)
    for m in world.movers:  # where they start, and which way they go
        hx, hy = m.half_size
        shape = (
            Circle((m.x, m.y), m.r, fill=False, edgecolor="tab:orange", lw=0.8)
            if m.shape == "disc"
            else Rectangle((m.x - hx, m.y - hy), 2 * hx, 2 * hy, fill=False, edgecolor="tab:orange")
        )
        ax.add_patch(shape)
        ax.arrow(m.x, m.y, m.vx, m.vy, color="tab:orange", width=0.02, length_includes_head=True)
    if world.goal is not None:
        g = world.goal
        ax.add_patch(Circle((g.x, g.y), g.r, facecolor="tab:green", edgecolor="black", lw=0.6))
        ax.text(g.x, g.y, "G", ha="center", va="center", fontsize=5, clip_on=True)
    ax.add_patch(
        Polygon(
            np.array([[0, 0], [world.width, 0], [world.width, world.length], [0, world.length]]),
            closed=True,
            fill=False,
            edgecolor="black",
            lw=2,
        )
    )
    ax.set_xlim(-0.5, world.width + 0.5)
    ax.set_ylim(-0.5, world.length + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x, east (m)")
    ax.set_ylabel("y, north (m)")


def draw_path(
    ax: Axes, pieces: list[NDArray[np.float64]], colour: str = "tab:blue", label: str | None = None
) -> None:
    """A driven path given as pieces (m, 2) between resets."""
    for k, piece in enumerate(pieces):
        ax.plot(piece[:, 0], piece[:, 1], color=colour, lw=0.8, label=label if k == 0 else None)


def arena_figure(
    world: World, tiles: bool = False, path: list[NDArray] | None = None, title: str | None = None
) -> Figure:
    """The whole arena, optionally with a path: the paper's Figure A1."""
    fig = new_figure(figsize=(3.6, 14))
    ax = fig.add_subplot()
    draw_arena(ax, world, tiles)
    if path:
        draw_path(ax, path, label="path")
        ax.legend(loc="upper right", fontsize=7)
    ax.set_title(
        title or f"arena {world.width:g} x {world.length:g} m, {len(world.boxes)} boxes", fontsize=8
    )
    return fig


def scan_figure(
    world: World,
    pose: Pose,
    ranges: NDArray[np.float64],
    bearing_deg: float,
    goal_bearing_deg: float = 0.0,
    lidar: LidarConfig | None = None,
) -> Figure:
    """A scan drawn in the arena beside its raw ranges and its 1x67 and 2x67 images (Figure 2)."""
    lidar = lidar or LidarConfig()
    fig = new_figure(figsize=(11, 5.5))
    grid = fig.add_gridspec(3, 2, width_ratios=(1, 1.6), height_ratios=(2.2, 1, 1))
    ax_map = fig.add_subplot(grid[:, 0])
    draw_arena(ax_map, world)
    draw_scan(ax_map, pose, ranges, lidar)
    ax_map.set_title(
        f"scan at ({pose.x:.2f}, {pose.y:.2f}), bearing {bearing_deg:.1f} deg", fontsize=9
    )

    ax_raw = fig.add_subplot(grid[0, 1])
    ax_raw.plot(np.degrees(lidar.angles()), np.where(np.isfinite(ranges), ranges, np.nan), lw=0.8)
    ax_raw.set_xlabel("beam angle (deg, CCW from forward)")
    ax_raw.set_ylabel("range (m)")
    ax_raw.set_ylim(0, lidar.max_range_m * 1.05)
    ax_raw.set_title("raw scan (667 beams; gaps: no return)", fontsize=9)
    for row, rows in ((1, 1), (2, 2)):
        ax = fig.add_subplot(grid[row, 1])
        img = scan_to_image(ranges, bearing_deg, goal_bearing_deg, rows=rows, lidar=lidar)
        ax.imshow(img, cmap="gray", vmin=0, vmax=255, aspect="auto", interpolation="nearest")
        ax.set_yticks(range(rows), ["compass", "lidar"][2 - rows :])
        ax.set_title(f"{rows}x{img.shape[1]} image", fontsize=9)
    return fig


def scan_points(pose: Pose, ranges: NDArray[np.float64], lidar: LidarConfig) -> NDArray:
    """Beam end points (beams, 2) in the world; beams with no return end at max range."""
    angles = pose.yaw + lidar.angles()
    shown = np.where(np.isfinite(ranges), ranges, lidar.max_range_m)
    return np.stack([pose.x + shown * np.cos(angles), pose.y + shown * np.sin(angles)], axis=1)


def draw_scan(ax: Axes, pose: Pose, ranges: NDArray[np.float64], lidar: LidarConfig) -> None:
    """The robot, its heading and its scan's rays and hits, in world coordinates."""
    ends = scan_points(pose, ranges, lidar)
    rays = np.stack([np.broadcast_to([pose.x, pose.y], ends.shape), ends], axis=1)[::4]
    ax.add_collection(LineCollection(list(rays), colors="tab:red", linewidths=0.3, alpha=0.5))
    hit = np.isfinite(ranges)
    ax.plot(ends[hit, 0], ends[hit, 1], ".", color="tab:red", ms=1.5)
    ax.add_patch(Circle((pose.x, pose.y), 0.3, color="tab:blue"))
    ax.arrow(
        pose.x, pose.y, 0.6 * np.cos(pose.yaw), 0.6 * np.sin(pose.yaw), width=0.05, color="black"
    )
    reach = lidar.max_range_m + 0.5
    ax.set_xlim(pose.x - reach, pose.x + reach)
    ax.set_ylim(pose.y - reach, pose.y + reach)


def render_rgb(
    world: World, pose: Pose, ranges: NDArray[np.float64], lidar: LidarConfig, size_px: int = 400
) -> NDArray[np.uint8]:
    """A top-down view around the robot as an RGB array (size_px, size_px, 3)."""
    fig = new_figure(figsize=(4, 4), dpi=size_px / 4, layout=None)
    ax = fig.add_axes((0, 0, 1, 1))
    draw_arena(ax, world)
    draw_scan(ax, pose, ranges, lidar)
    ax.set_axis_off()
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]
    return rgb


def save_png(fig: Figure, path: str | Path, dpi: int = 150) -> Path:
    """Write a figure as PNG."""
    path = Path(path)
    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return path


def plot_curves(curves: list[dict], path: str | Path, title: str = "training progress") -> Path:
    """Accuracy and loss against iteration, training and validation: the paper's Figure A2."""
    it = np.array([c["iteration"] for c in curves], dtype=float)
    fig = new_figure((8, 6))
    ax_acc, ax_loss = fig.subplots(2, 1, sharex=True)
    k = max(1, len(it) // 100)
    kernel = np.ones(k) / k
    for ax, key, label in ((ax_acc, "accuracy", "accuracy"), (ax_loss, "loss", "loss")):
        raw = np.array([c[f"train_{key}"] for c in curves], dtype=float)
        ax.plot(it, raw, color="tab:blue", alpha=0.25, lw=0.5)
        if len(raw) >= k:
            ax.plot(
                it[k - 1 :],
                np.convolve(raw, kernel, mode="valid"),
                color="tab:blue",
                label="training (smoothed)",
            )
        val = [(c["iteration"], c[f"val_{key}"]) for c in curves if c[f"val_{key}"] is not None]
        if val:
            vi, vv = zip(*val, strict=True)
            ax.plot(vi, vv, "o--", color="black", ms=3, label="validation")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    ax_acc.set_ylim(0, 1)
    ax_loss.set_xlabel("iteration")
    ax_acc.set_title(title, fontsize=9)
    return save_png(fig, path)


def plot_trajectories(evaluation: Evaluation, path: str | Path, title: str | None = None) -> Path:
    """Every seed's path on the training world, one colour each: the paper's Figure 6."""
    fig = arena_figure(evaluation.world)
    ax = fig.axes[0]
    colours = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:cyan"]
    for i, run in enumerate(evaluation.runs):
        draw_path(ax, run.trajectory.path_pieces(), colours[i % len(colours)], f"seed {run.seed}")
    ax.legend(loc="upper right", fontsize=6)
    ax.set_title(
        title or f"{Path(evaluation.controller).name}: {evaluation.decisions} decisions", fontsize=8
    )
    return save_png(fig, path)
