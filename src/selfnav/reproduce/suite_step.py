"""The generalisation table in a reproduction: one cached step after the paper's, and
its section of the report.

It runs :func:`selfnav.evaluation.suite.run_suite` on the reference controllers and
two of the reproduction's own networks (the supervised 2x67 benchmark and an
unsupervised 2x67 network trained with bias), sized by the profile: a few cells of
a few decisions in ``quick`` and ``smoke``, every world, profile and motion
otherwise. It writes its own files (``suite.json``, ``suite.csv``, ``suite.md``,
``suite.png``) and never touches ``results.json``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from selfnav import atomic
from selfnav.evaluation.protocol import percent
from selfnav.evaluation.suite import CONTROLLERS, MOTIONS, WORLDS, run_suite, save_suite
from selfnav.reproduce.runner import Step, StepCache
from selfnav.reproduce.step_kinds import MODEL_DIR
from selfnav.sim.realism import PROFILES

#: Suite sizes by profile name; any other profile gets ``full``.
SIZES: dict[str, dict[str, Any]] = {
    "smoke": {"worlds": ["arena", "map"], "realisms": ["none"], "decisions": 10, "seeds": 1},
    "quick": {
        "worlds": ["arena", "maze", "map"],
        "realisms": ["none", "harsh"],
        "decisions": 30,
        "seeds": 1,
    },
    "full": {"worlds": list(WORLDS), "realisms": list(PROFILES), "decisions": 500, "seeds": 2},
}
#: The reproduction's networks in the table, by row id; a training-bias row is added.
CNN_ROWS = ("supervised/2x67",)
FILES = ("suite.json", "suite.csv", "suite.md", "suite.png")


def _bias_row(rows: list[Any]) -> str | None:
    """The unsupervised training-bias row nearest the paper's best bias (30 %)."""
    biased = [r for r in rows if r.id.startswith("training_bias/") and r.models]
    best = min(biased, key=lambda r: abs(r.settings.get("bias_percent", 0.0) - 30.0), default=None)
    return best.id if best else None


def suite_step(profile_name: str, rows: list[Any]) -> Step:
    """The step: its configuration is the table's size and controllers; it depends on
    the first network of each CNN row it shows (``rows``: the plan's
    :class:`~selfnav.reproduce.plan.Row` list)."""
    by_id = {r.id: r for r in rows}
    ids = [i for i in (*CNN_ROWS, _bias_row(rows)) if i in by_id and by_id[i].models]
    models = [by_id[i].models[0] for i in ids]
    config = _config(profile_name, list(CONTROLLERS), [m.name for m in models])
    return Step("suite", "generalisation table", config, tuple(models))


def selftrain_suite_step(profile_name: str, selftrain: Step) -> Step:
    """The same table for the self-trained network alone (the section "Beyond the
    paper" adds it; the reference controllers are in the paper's table already)."""
    config = _config(profile_name, [], ["self-trained"])
    config["model_dirs"] = ["."]  # selftrain's model is its step folder itself
    return Step("suite", "beyond: generalisation table, self-trained", config, (selftrain,))


def _config(profile_name: str, controllers: list[str], networks: list[str]) -> dict[str, Any]:
    """A table's step configuration (and so its cache key): size, controllers, networks."""
    return {
        **SIZES.get(profile_name, SIZES["full"]),
        "controllers": controllers,
        "networks": networks,
        "motions": list(MOTIONS),
        "movers": 4,
    }


def suite_task(config: dict[str, Any], inputs: list[Path], out: Path, context: dict) -> dict:
    """Run the table with the networks of ``inputs``; its files go into the step's folder."""
    from selfnav.viz.suite import plot_suite

    dirs = config.get("model_dirs", [MODEL_DIR] * len(inputs))
    networks = [str(path / d) for path, d in zip(inputs, dirs, strict=True)]
    suite = run_suite(
        [*config["controllers"], *networks],
        config["worlds"],
        config["realisms"],
        config["motions"],
        movers=int(config["movers"]),
        seeds=int(config["seeds"]),
        decisions=int(config["decisions"]),
        # One process: the runner's pool runs it beside the other steps.
        workers=1,
        # Networks by their training steps' names, not the cache's folder names.
        labels=dict(zip(networks, config["networks"], strict=True)),
    )
    save_suite(suite, out, timed=False)  # the step's own record keeps its time
    plot_suite(suite.rows(), out / "suite.png")
    return {"cells": len(suite.cells)}


def publish(cache: StepCache, step: Step, out: Path, prefix: str = "") -> dict[str, Path]:
    """Copy the step's files into the reproduction's folder, names after ``prefix``."""
    files = {}
    for name in FILES:
        target = out / f"{prefix}{name}"
        with atomic.atomic_path(target) as tmp:
            shutil.copyfile(cache.path(step) / name, tmp)
        files[f"{prefix}{name}"] = target
    return files


def report_blocks(out: Path, prefix: str = "") -> list[tuple]:
    """The report's section: the table of ``{prefix}suite.json`` and its figure."""
    report = json.loads((out / f"{prefix}suite.json").read_text())
    header = ["controller", "world", "realism", "motion", "direction", "success", "SPL"]
    header.append("collision avoidance")
    pct = percent
    body = [
        [r["controller"], r["world"], r["realism"], r["motion"]]
        + [pct(r[k]) for k in ("direction", "success_rate", "spl")]
        + [pct(r["collision_avoidance"], 2)]
        for r in report["rows"]
    ]
    worlds = ", ".join(dict.fromkeys(r["world"] for r in report["rows"]))
    subject = "The self-trained network (no shield)" if prefix else "Every controller"
    text = (
        f"{subject} on worlds it never trained on ({worlds}; "
        f"map: the shipped office floor, judged at its goal point), with the perfect robot and "
        f"realism profiles, static and with {report['movers']} people walking through: "
        f"{len(report['seeds'])} run(s) of {report['decisions']:,} decisions per cell, every "
        f"episode from the initial start. Also in {prefix}suite.csv, {prefix}suite.json and "
        f"{prefix}suite.png; "
        "`selfnav evaluate --suite` makes bigger ones."
    )
    heading = (2, "Generalisation: world kinds, realism, moving obstacles")
    if prefix:  # the self-trained network's table, in the section "Beyond the paper"
        heading = (3, "The self-trained network in the generalisation table")
    return [
        ("h", *heading),
        ("p", text),
        ("table", header, body),
        ("img", f"{prefix}suite", f"{prefix}suite.png"),
    ]
