"""The generalisation table as a picture: success of each controller in each condition."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from selfnav.viz.plots import new_figure, save_png


def plot_suite(rows: list[dict[str, Any]], path: str | Path, figure: str = "success_rate") -> Path:
    """A heat map: one line per controller, one column per world / realism / motion, the
    cell's ``figure`` (success by default) in per cent; blank where it has none."""
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    columns = list(dict.fromkeys((r["world"], r["realism"], r["motion"]) for r in rows))
    grid = np.full((len(controllers), len(columns)), np.nan)
    for r in rows:
        value = r[figure]
        if value is not None:
            grid[
                controllers.index(r["controller"]),
                columns.index((r["world"], r["realism"], r["motion"])),
            ] = value
    fig = new_figure(figsize=(1.2 + 0.32 * len(columns), 1.2 + 0.35 * len(controllers)))
    ax = fig.add_subplot()
    image = ax.imshow(100 * grid, cmap="viridis", vmin=0, vmax=100, aspect="auto")
    ax.set_yticks(range(len(controllers)), controllers, fontsize=7)
    labels = [f"{w} {r} {m[0]}" for w, r, m in columns]
    ax.set_xticks(range(len(columns)), labels, rotation=90, fontsize=6)
    for (i, j), value in np.ndenumerate(grid):
        if np.isfinite(value):
            ax.text(j, i, f"{100 * value:.0f}", ha="center", va="center", fontsize=5, color="w")
    fig.colorbar(image, ax=ax, label=f"{figure.replace('_', ' ')} (%)", shrink=0.8)
    ax.set_title("generalisation: world, realism, static (s) / moving (m)", fontsize=8)
    return save_png(fig, path)
