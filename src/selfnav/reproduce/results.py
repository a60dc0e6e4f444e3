"""From finished steps to results: one line per row, pooled over runs, and the findings.

Everything here is computed from the cached run files, so ``results.json`` is
the same for the same profile and seeds however the run was split, resumed or
spread over workers (no timings go in it).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from selfnav import atomic
from selfnav.evaluation.metrics import HEADLINE, RunMetrics, summarise
from selfnav.reproduce.paper import FINDINGS, PAPER_ROWS
from selfnav.reproduce.plan import Plan, Row
from selfnav.reproduce.runner import StepCache
from selfnav.reproduce.step_kinds import RUN_FILE

RESULTS_FORMAT = "selfnav-reproduce/1"
_METRIC_FIELDS = tuple(RunMetrics.__dataclass_fields__)


def load_runs(cache: StepCache, row: Row) -> list[dict[str, Any]]:
    """The run.json of every evaluation step of a row, in step order."""
    return [_load_run(cache.path(s) / RUN_FILE) for s in row.evaluations]


def _load_run(path: Path) -> dict[str, Any]:
    """One run.json, checked for the metrics the results need (a clear error otherwise:
    steps cached before they listed their files are not verified by the runner)."""
    try:
        run = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError) as exc:
        raise ValueError(
            f"{path}: unreadable run ({str(exc)[:80]}); delete its step folder"
        ) from None
    missing = [k for k in _METRIC_FIELDS if not isinstance(run, dict) or k not in run]
    if missing:
        raise ValueError(f"{path}: not a run record (no {missing[0]!r}); delete its step folder")
    return run


def row_result(cache: StepCache, row: Row) -> dict[str, Any]:
    """A row's figures: headline mean/std over its runs (training world), and totals."""
    runs = load_runs(cache, row)
    home = [r for s, r in zip(row.evaluations, runs, strict=True) if s.config["world"] == 0]
    unseen = [r for s, r in zip(row.evaluations, runs, strict=True) if s.config["world"] != 0]
    metrics = [RunMetrics(**{k: r[k] for k in _METRIC_FIELDS if k in r}) for r in home]
    out: dict[str, Any] = {
        "id": row.id,
        "experiment": row.experiment,
        "controller": row.controller,
        "label": row.label,
        "settings": row.settings,
        **summarise(metrics),
        "per_run": [
            {"seed": r["seed"], **{k: r[k] for k in (*HEADLINE, "goal_arrivals")}} for r in home
        ],
    }
    if row.models:
        out["models"] = [m.key for m in row.models]
    if unseen:
        out["unseen_worlds"] = summarise(
            [RunMetrics(**{k: r[k] for k in _METRIC_FIELDS if k in r}) for r in unseen]
        )
    return out


def _get(rows: dict[str, dict], row_id: str, metric: str) -> float | None:
    row = rows.get(row_id)
    return None if row is None else float(row[metric]["mean"])


def _std(rows: dict[str, dict], row_id: str, metric: str = "direction") -> float:
    return float(rows[row_id][metric].get("std", 0.0))


def _pct(v: float | None) -> str:
    return "n/a" if v is None or math.isnan(v) else f"{100 * v:.1f} %"


def findings(rows: dict[str, dict], biases: list[float]) -> list[dict[str, Any]]:
    """Which of the paper's findings our numbers bear out, each with its reasons in words.

    Verdicts: ``reproduced``, ``partly`` or ``not reproduced`` (``not run`` where a
    needed row is missing from the profile).
    """
    out = []

    def add(key: str, verdict: str, because: str) -> None:
        out.append({"finding": key, "claim": FINDINGS[key], "verdict": verdict, "because": because})

    # 1. A 0 % biased network already heads to the goal: far above a goal-blind
    # collision avoider (the 1x67 network at x = 0) and the random walk.
    d0 = _get(rows, "training_bias/0", "direction")
    blind = [
        (rid, v)
        for rid in ("output_bias/0", "baseline/random")
        if (v := _get(rows, rid, "direction")) is not None
    ]
    if d0 is None or not blind:
        add("zero_bias_heads_to_goal", "not run", "the 0 % or reference rows were not run")
    else:
        ref_id, ref = max(blind, key=lambda item: item[1])
        spread = math.hypot(_std(rows, "training_bias/0"), _std(rows, ref_id))
        if d0 >= 0.25 and d0 - ref >= 0.15:
            verdict = "reproduced"
        elif d0 - ref > spread:
            verdict = "partly"
        else:
            verdict = "not reproduced"
        add(
            "zero_bias_heads_to_goal",
            verdict,
            f"direction at 0 % training bias is {_pct(d0)}, against {_pct(ref)} for the best "
            "goal-blind reference (the 1x67 network without output bias, the random controller); "
            "reproduced means at least 25 % and 15 points above them, partly a lead larger than "
            f"the spread over runs ({100 * spread:.1f} points)",
        )

    # 2. 30 % is the best training bias: the knee where direction levels off
    # (the smallest bias within 3 points of the best direction of the sweep).
    sweep = [(b, r) for b in biases if (r := rows.get(f"training_bias/{b:g}")) is not None]
    if len(sweep) < 3 or not any(b == 30 for b, _ in sweep):
        add("best_training_bias_30", "not run", "the sweep lacks 30 % or has fewer than 3 biases")
    else:
        dirs = {b: float(r["direction"]["mean"]) for b, r in sweep}
        cas = {b: float(r["collision_avoidance"]["mean"]) for b, r in sweep}
        best_dir = max(dirs.values())
        knee = min(b for b, d in dirs.items() if d >= best_dir - 0.03)
        argmax = max(dirs, key=lambda b: dirs[b])
        above = [b for b in dirs if b > 30]
        ca_drop = cas[30] - min(cas[b] for b in above) if above else 0.0
        verdict = (
            "reproduced"
            if knee == 30
            else "partly"
            if abs(knee - 30) <= 10 or argmax == 30
            else "not reproduced"
        )
        add(
            "best_training_bias_30",
            verdict,
            f"direction levels off (within 3 points of the sweep's best, {_pct(best_dir)} at "
            f"{argmax:g} %) from {knee:g} % on; at 30 % direction is {_pct(dirs[30])} and "
            f"collision avoidance {_pct(cas[30])}, which falls by up to "
            f"{100 * ca_drop:.1f} points at higher biases",
        )

    # 3. Output bias x = 0.1 collides less than the best training bias (30 %).
    ca_x = _get(rows, "output_bias/0.1", "collision_avoidance")
    ca_b = _get(rows, "training_bias/30", "collision_avoidance")
    if ca_x is None or ca_b is None:
        add("output_bias_fewer_collisions", "not run", "x = 0.1 or 30 % was not run")
    else:
        dx = _get(rows, "output_bias/0.1", "direction")
        db = _get(rows, "training_bias/30", "direction")
        spread = math.hypot(
            float(rows["output_bias/0.1"]["collision_avoidance"]["std"]),
            float(rows["training_bias/30"]["collision_avoidance"]["std"]),
        )
        if ca_x > ca_b + spread:
            verdict, note = "reproduced", ""
        elif ca_x > ca_b:
            verdict = "partly"
            note = f"; higher, but by less than the spread over runs ({100 * spread:.1f} points)"
        else:
            verdict, note = "not reproduced", ""
        add(
            "output_bias_fewer_collisions",
            verdict,
            f"collision avoidance {_pct(ca_x)} at x = 0.1 against {_pct(ca_b)} at 30 % training "
            f"bias (direction {_pct(dx)} against {_pct(db)}){note}",
        )

    # 4. Supervised (2x67) beats both unsupervised approaches on both figures.
    sd = _get(rows, "supervised/2x67", "direction")
    sc = _get(rows, "supervised/2x67", "collision_avoidance")
    rivals = [
        (
            rid,
            float(rows[rid]["direction"]["mean"]),
            float(rows[rid]["collision_avoidance"]["mean"]),
        )
        for rid in ("training_bias/30", "output_bias/0.1")
        if rid in rows
    ]
    if sd is None or sc is None or not rivals:
        add("supervised_beats_both", "not run", "the supervised or unsupervised rows were not run")
    else:
        wins_d = all(sd > d for _, d, _ in rivals)
        wins_c = all(sc >= c for _, _, c in rivals)
        verdict = (
            "reproduced"
            if wins_d and wins_c
            else "partly"
            if wins_d or wins_c
            else "not reproduced"
        )
        others = "; ".join(f"{rid}: {_pct(d)} and {_pct(c)}" for rid, d, c in rivals)
        yes_no = {True: "yes", False: "no"}
        add(
            "supervised_beats_both",
            verdict,
            f"supervised 2x67: direction {_pct(sd)}, collision avoidance {_pct(sc)}; {others}; "
            f"ahead on direction: {yes_no[wins_d]}, on collision avoidance: {yes_no[wins_c]}",
        )
    return out


def comparison(rows: dict[str, dict]) -> list[dict[str, Any]]:
    """SPEC section 10, row by row: the paper's figures beside ours."""
    out = []
    for p in PAPER_ROWS:
        ours = rows.get(p.row_id)
        out.append(
            {
                "row": p.row_id,
                "label": p.label,
                "paper": {
                    "direction": p.direction,
                    "direction_std": p.direction_std,
                    "direction_text": p.direction_text(),
                    "collision_avoidance": p.collision_avoidance,
                    "collision_avoidance_text": p.collision_text(),
                },
                "ours": None
                if ours is None
                else {k: ours[k] for k in ("direction", "north_time", "collision_avoidance")},
            }
        )
    return out


def collect_results(plan: Plan, cache: StepCache) -> dict[str, Any]:
    """results.json: the profile, every row, the comparison with the paper, the findings."""
    rows = [row_result(cache, r) for r in plan.rows]
    by_id = {r["id"]: r for r in rows}
    return {
        "format": RESULTS_FORMAT,
        "profile": plan.profile.to_dict(),
        "rows": rows,
        "paper_comparison": comparison(by_id),
        "findings": findings(by_id, list(plan.profile.biases)),
        "data": {
            mode: {
                "key": step.key,
                **{k: cache.info(step)["summary"][k] for k in ("good", "records", "folders")},
            }
            for mode, step in plan.data.items()
        },
    }


def write_json(results: dict[str, Any], path: str | Path) -> Path:
    return atomic.write_json(path, results)
