"""The report's "Beyond the paper" section: self-training rounds, the shield and the RL
baselines against the hand-written controllers and the expert, on the training world
and on unseen worlds of each layout kind, in the field's figures (success, SPL) beside
the paper's (direction, collision avoidance).

:func:`beyond_results` reads the finished steps of a :class:`~.beyond_plan.BeyondPlan`
(``beyond.json``: no timings, so equal seeds give equal files); :func:`blocks` turns
them into the report's blocks (see :mod:`~selfnav.reproduce.report`).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from selfnav import atomic
from selfnav.evaluation.metrics import RunMetrics, summarise
from selfnav.reproduce.beyond_plan import BeyondPlan, worlds
from selfnav.reproduce.beyond_steps import ROUNDS_FIGURE
from selfnav.reproduce.profiles import ReproduceProfile
from selfnav.reproduce.results import load_runs
from selfnav.reproduce.runner import StepCache

BEYOND_FORMAT = "selfnav-beyond/1"
BEYOND_FILE = "beyond.json"
FIGURE = "beyond_rounds.png"
#: The figures of the comparison, one table each: (key, title, decimals).
METRICS = (
    ("success_rate", "traverse success", 1),
    ("direction", "direction", 1),
    ("spl", "SPL", 1),
    ("collision_avoidance", "collision avoidance", 2),
)
_FIELDS = tuple(RunMetrics.__dataclass_fields__)


def _row(cache: StepCache, row) -> dict[str, Any]:
    by_group: dict[str, list[RunMetrics]] = {}
    for step, run in zip(row.evaluations, load_runs(cache, row), strict=True):
        metrics = RunMetrics(**{k: run[k] for k in _FIELDS if k in run})
        by_group.setdefault(step.config["group"], []).append(metrics)
    return {
        "id": row.id,
        "label": row.label,
        "options": row.settings,
        "worlds": {group: summarise(runs) for group, runs in by_group.items()},
    }


def _mean(rows: dict[str, dict], row_id: str, group: str, key: str) -> float | None:
    row = rows.get(row_id)
    return None if row is None else row["worlds"][group][key]["mean"]


def checks(rows: dict[str, dict], groups: list[str], final: str) -> list[dict[str, Any]]:
    """Issue 10's targets for the self-trained network (no shield), each held or not."""
    unseen = [g for g in groups if g != "training"]
    out = []

    def add(text: str, holds: bool, detail: str) -> None:
        out.append({"check": text, "holds": bool(holds), "detail": detail})

    def pct(v: float | None) -> str:
        return "n/a" if v is None else f"{100 * v:.1f} %"

    s = {g: _mean(rows, final, g, "success_rate") for g in groups}
    d = {g: _mean(rows, final, g, "direction") for g in groups}
    low = [g for g in unseen if (s[g] or 0.0) < 0.95 or (d[g] or 0.0) < 0.93]
    add(
        "success >= 95 % and direction >= 93 % on unseen worlds of every kind",
        not low,
        "; ".join(f"{g} {pct(s[g])}, {pct(d[g])}" for g in unseen),
    )
    for ref in ("baseline/vfh", "baseline/potential-field"):
        if ref in rows:
            worse = [
                g for g in groups if (s[g] or 0.0) <= (_mean(rows, ref, g, "success_rate") or 0.0)
            ]
            add(
                f"higher success than {rows[ref]['label']} on every world kind",
                not worse,
                "not on " + ", ".join(worse) if worse else "on all",
            )
    if "baseline/expert" in rows:
        gaps = {
            g: (_mean(rows, "baseline/expert", g, "direction") or 0.0) - (d[g] or 0.0)
            for g in groups
        }
        far = [g for g in groups if gaps[g] > 0.03]
        add(
            "direction within 3 points of the expert's on every world kind",
            not far,
            "largest gap "
            + f"{100 * max(gaps.values()):.1f} points ({max(gaps, key=lambda g: gaps[g])})",
        )
    return out


def beyond_results(
    bplan: BeyondPlan, cache: StepCache, profile: ReproduceProfile
) -> dict[str, Any]:
    """Every row's figures per world group, the rounds, the baselines' budgets, the checks."""
    rows = {r.id: _row(cache, r) for r in bplan.rows}
    groups = list(dict.fromkeys(g for g, _, _ in worlds(profile, bplan.budget)))
    report = json.loads((cache.path(bplan.selftrain) / "selftrain.json").read_text())
    final = f"selftrain/round-{report['final_round']}"
    return {
        "format": BEYOND_FORMAT,
        "budget": bplan.budget.to_dict(),
        "groups": groups,
        "worlds": [{"group": g, "kind": k, "seed": s} for g, k, s in worlds(profile, bplan.budget)],
        "selftrain": report,
        "rl": {algo: dict(step.config) for algo, step in bplan.rl.items()},
        "rows": list(rows.values()),
        "checks": checks(rows, groups, final),
    }


def write_beyond(results: dict[str, Any], bplan: BeyondPlan, cache: StepCache, out: Path) -> dict:
    """``beyond.json`` and the rounds figure into ``out``."""
    files = {"beyond": out / BEYOND_FILE, "beyond_figure": out / FIGURE}
    atomic.write_json(files["beyond"], results)
    shutil.copyfile(cache.path(bplan.selftrain) / ROUNDS_FIGURE, files["beyond_figure"])
    return files


def _pct(stat: dict[str, Any] | None, digits: int) -> str:
    if not stat or stat.get("mean") is None:
        return "—"
    return f"{100 * stat['mean']:.{digits}f} ± {100 * (stat.get('std') or 0):.{digits}f}"


def _group_name(group: str, results: dict[str, Any]) -> str:
    n = sum(1 for w in results["worlds"] if w["group"] == group)
    if group == "training":
        return "training world"
    return f"{group} ({n} unseen)" if n > 1 else group


def rounds_table(report: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """States, labels and the validation score of each self-training round."""
    header = [
        "round",
        "driven by",
        "states",
        "trained on",
        "safe moves (S, L, R)",
        "success",
        "direction",
        "collision avoidance",
    ]
    body = []
    for r in report["rounds"]:
        e = r["evaluation"]
        safe = ", ".join(f"{100 * v / max(r['states'], 1):.0f} %" for v in r["labels"]["safe"])
        body.append(
            [
                str(r["round"]),
                r["policy"],
                f"{r['states']:,}",
                f"{r['training_states']:,}",
                safe,
                _pct(e["success_rate"], 1),
                _pct(e["direction"], 1),
                _pct(e["collision_avoidance"], 2),
            ]
        )
    return header, body


def blocks(results: dict[str, Any], costs: dict[str, Any]) -> list[tuple]:
    """The section as report blocks; ``costs``: wall seconds of the training steps."""
    config = results["selftrain"]["config"]
    budget = results["budget"]
    out: list[tuple] = [
        ("h", 2, "Beyond the paper: a controller that trains itself"),
        (
            "p",
            "Labels come from the robot's own simulated trials: from every state it visits, "
            "each of the three moves is tried and its continuations searched (depth-first, "
            f"horizon H = {config['horizon']}), so a move is *safe* when a collision-free "
            "continuation exists, and its *progress* is the best displacement along the goal "
            "bearing reachable after it. A multi-label network (the paper's CNN trunk, per-move "
            "safety and progress heads) picks the safest move that makes progress. Round 0 "
            "labels a random walk; each later round drives the latest network in new "
            f"generated worlds ({', '.join(config['layouts'])}) and labels what it visits. No "
            "human, no expert data, no planner at run time; never trained on an evaluation world.",
        ),
        ("table", *rounds_table(results["selftrain"])),
        ("img", "beyond", FIGURE),
        (
            "p",
            f"Every controller, {budget['seeds']} seed(s) x {budget['decisions']:,} decisions on "
            "each world: the training arena, unseen arenas and one unseen world of each other "
            "layout kind (those of `selfnav evaluate --unseen-worlds K --layouts all`). Success "
            "is the share of traverses (episodes ending at the goal end or in a collision) that "
            "reach the goal; SPL weighs each by the shortest collision-free path over the path "
            "driven (Anderson et al. 2018). Mean ± std over runs, percent.",
        ),
    ]
    groups = results["groups"]
    for key, title, digits in METRICS:
        header = ["controller", *(_group_name(g, results) for g in groups)]
        body = [
            [r["label"], *(_pct(r["worlds"][g][key], digits) for g in groups)]
            for r in results["rows"]
        ]
        out += [("h", 3, f"Beyond the paper: {title}"), ("table", header, body)]
    cost = [
        f"self-training: {results['selftrain']['rounds'][-1]['training_states']:,} labelled "
        f"states driven in {len(results['selftrain']['rounds'])} rounds, "
        f"{costs.get('selftrain', 0.0):.0f} s"
    ]
    cost += [
        f"{algo.upper()}: {c['steps']:,} environment steps, {costs.get(algo, 0.0):.0f} s"
        for algo, c in results["rl"].items()
    ]
    out.append(("p", "Training cost (wall time on this machine): " + "; ".join(cost) + "."))
    for c in results["checks"]:
        verdict = "holds" if c["holds"] else "does not hold"
        out.append(("p", f"**{verdict}**: {c['check']} ({c['detail']})."))
    return out
