"""The report's "Beyond the paper" section: self-training rounds against the hand-written
controllers, in the field's standard figures (success, SPL, collisions per km) beside
the paper's (direction, collision avoidance).

:func:`beyond_the_paper` takes what the commands already write - ``selftrain.json``
and the ``metrics.json`` of each ``selfnav evaluate`` - and returns Markdown, so
``selfnav reproduce`` (or anyone) can add it to a report without rerunning anything.
"""

from __future__ import annotations

from typing import Any


def _pct(stat: dict[str, Any] | None, digits: int = 1) -> str:
    if not stat or stat.get("mean") is None:
        return "—"
    return f"{100 * stat['mean']:.{digits}f} % ± {100 * (stat.get('std') or 0):.{digits}f}"


def _row(name: str, where: str, s: dict[str, Any]) -> str:
    per_collision = s.get("decisions_per_collision")
    km = s.get("collisions_per_km") or {}
    return (
        f"| {name} | {where} | {_pct(s.get('success_rate'))} | {_pct(s.get('spl'))} | "
        f"{_pct(s.get('direction'))} | {_pct(s.get('collision_avoidance'), 2)} | "
        f"{km.get('mean', 0.0):.2f} | "
        f"{'none' if per_collision is None else f'{per_collision:,.0f}'} |"
    )


def comparison_table(evaluations: dict[str, dict[str, Any]]) -> str:
    """One line per controller and world group from ``metrics.json`` reports by name."""
    lines = [
        "| controller | worlds | success | SPL | direction | collision avoidance | "
        "collisions / km | decisions / collision |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, report in evaluations.items():
        lines.append(_row(name, "default arena", report))
        unseen = report.get("unseen_worlds")
        if unseen:
            lines.append(_row(name, f"{len(unseen['worlds'])} unseen worlds", unseen))
    return "\n".join(lines)


def rounds_table(selftrain_report: dict[str, Any]) -> str:
    """States, labels and the validation score of each self-training round."""
    lines = [
        "| round | driven by | states | trained on | safe moves (S, L, R) | success | "
        "direction | collision avoidance |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in selftrain_report["rounds"]:
        e = r["evaluation"]
        safe = ", ".join(f"{100 * v / max(r['states'], 1):.0f} %" for v in r["labels"]["safe"])
        lines.append(
            f"| {r['round']} | {r['policy']} | {r['states']:,} | {r['training_states']:,} | "
            f"{safe} | {_pct(e['success_rate'])} | {_pct(e['direction'])} | "
            f"{_pct(e['collision_avoidance'], 2)} |"
        )
    return "\n".join(lines)


def beyond_the_paper(
    selftrain_report: dict[str, Any], evaluations: dict[str, dict[str, Any]]
) -> str:
    """The section as Markdown: what was done, the rounds, and the comparison."""
    config = selftrain_report["config"]
    return "\n\n".join(
        [
            "## Beyond the paper: a controller that trains itself",
            "Labels come from the robot's own simulated trials: from every state it visits, "
            "each of the three moves is tried and its continuations searched (depth-first, "
            f"horizon H = {config['horizon']}), so a move is *safe* when a collision-free "
            "continuation exists, and its *progress* is the best displacement along the goal "
            "bearing reachable after it. A multi-label network (the paper's CNN trunk, per-move "
            "safety and progress heads) picks the safest move that makes progress. Round 0 "
            "labels a random walk; each later round drives the latest network in new "
            "generated worlds and labels what it visits. No human, no expert data, no planner "
            "at run time; never trained on an evaluation world.",
            rounds_table(selftrain_report),
            "Success is the share of traverses (episodes ending at the goal end or in a "
            "collision) that reach the goal; SPL weighs each by the shortest collision-free "
            "path over the path driven (Anderson et al. 2018).",
            comparison_table(evaluations),
        ]
    )
