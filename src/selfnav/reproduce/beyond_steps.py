"""What the "Beyond the paper" steps do: run ``selfnav selftrain``, and one evaluation
seed of a controller on a world of any layout kind.

Runner tasks like those of :mod:`~selfnav.reproduce.step_kinds` (same signature, only
``out`` written). The RL baselines' task lives with the environment
(:func:`selfnav.envs.rl.rl_task`), a layer above; the command line passes it in.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Any

from selfnav import atomic
from selfnav.reproduce.step_kinds import RUN_FILE
from selfnav.sim.world import World

ROUNDS_FIGURE = "rounds.png"


@lru_cache(maxsize=16)
def world_of(kind: str, seed: int) -> World:
    """A generated world (built once per process: the layouts check passability)."""
    from selfnav.sim import layouts

    return layouts.generate(kind, seed)


def selftrain_task(config: dict[str, Any], inputs: list[Path], out: Path, context: dict) -> dict:
    """Self-train into ``out`` (resuming what a killed run left there), with its figure."""
    from selfnav.selftrain.config import profile
    from selfnav.selftrain.rounds import CONFIG_FILE, selftrain
    from selfnav.viz.selftrain_plots import plot_rounds

    st = profile(config["profile"], **config["overrides"])
    if st.to_dict() != config["config"]:
        raise ValueError("the selftrain profile changed under its step: rerun the reproduction")
    report = selftrain(
        out,
        st,
        workers=int(context.get("workers", 1)),
        backend=str(context.get("backend", "local")),
        resume=(out / CONFIG_FILE).exists(),
        progress=bool(context.get("progress", False)),
    )
    plot_rounds(report, out / ROUNDS_FIGURE)
    timings = json.loads((out / "timings.json").read_text())
    return {
        "rounds": len(report["rounds"]),
        "states": sum(r["states"] for r in report["rounds"]),
        "seconds_this_invocation": timings["total s (this invocation)"],
    }


def evaluate_world_task(
    config: dict[str, Any], inputs: list[Path], out: Path, context: dict
) -> dict:
    """One seed of the paper's protocol for a controller on one generated world."""
    from selfnav.evaluation.protocol import run_one

    controller = config["controller"]
    if config.get("model") is not None:
        (step_dir,) = inputs
        controller = str((step_dir / config["model"]).resolve())
    world = world_of(str(config["kind"]), int(config["world_seed"]))
    result = run_one(
        controller, dict(config["options"]), world, int(config["seed"]), int(config["decisions"])
    )
    run = {"world_id": world.world_id, "seed": result.seed, **result.metrics.to_dict()}
    atomic.write_json(out / RUN_FILE, run, sort_keys=True)
    return {"seconds_driving": round(result.seconds, 3)}


TASKS = {"selftrain": selftrain_task, "beyond-evaluate": evaluate_world_task}
