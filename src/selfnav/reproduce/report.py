"""The written report: Markdown and HTML (figures inline) from one list of blocks, and the CSVs.

Tables A3 and A4 are the data behind Figures 4 and 5: one line per bias, the
supervised benchmark, and the reference controllers (expert, random, VFH,
potential field) in the same table.
"""

from __future__ import annotations

import base64
import csv
import html
from pathlib import Path
from typing import Any

from selfnav import atomic
from selfnav.reproduce.paper import paper_row
from selfnav.vocabulary import FOLDERS

TABLE_FILES = {"A3": "tableA3_training_bias.csv", "A4": "tableA4_output_bias.csv"}
CSV_FIELDS = (
    "row",
    "label",
    "bias_percent",
    "output_bias",
    "direction_mean",
    "direction_std",
    "north_time_mean",
    "north_time_std",
    "collision_avoidance_mean",
    "collision_avoidance_std",
    "runs",
    "goal_arrivals",
    "collisions",
    "paper_direction",
    "paper_collision_avoidance",
)
_CAPTIONS = {
    "fig2": "Figure 2: a scan, its 1x67 image (lidar) and its 2x67 image (compass row on top).",
    "fig4": "Figure 4: direction, north time and collision avoidance against training bias (2x67);"
    " dashed: the supervised 2x67 benchmark; red crosses: the paper.",
    "fig5": "Figure 5: the same against output bias x (1x67); dashed: the supervised 1x67 "
    "benchmark; red crosses: the paper.",
    "fig6": "Figure 6: trajectories on the training world.",
    "figA1": "Figure A1: the arena.",
    "figA2": "Figure A2: training progress (validation stays low: one image can have several "
    "good moves).",
    "beyond": "Self-training rounds: success, direction and collision avoidance on the "
    "validation worlds after each round.",
    "suite": "Generalisation: success of each controller by world, realism and static (s) or "
    "moving (m) obstacles.",
    "beyond-suite": "Generalisation: success of the self-trained network by world, realism "
    "and static (s) or moving (m) obstacles.",
}


def _pct(stat: dict[str, float] | None) -> str:
    if stat is None or stat.get("mean") is None:
        return "—"
    return f"{100 * stat['mean']:.1f} % ± {100 * stat['std']:.1f}"


def table_rows(results: dict[str, Any], experiment: str) -> list[dict[str, Any]]:
    """Rows of Table A3 (``training_bias``) or A4 (``output_bias``), then the references."""
    key = "bias_percent" if experiment == "training_bias" else "output_bias"
    mine = [r for r in results["rows"] if r["experiment"] == experiment]
    sweep = sorted((r for r in mine if key in r["settings"]), key=lambda r: r["settings"][key])
    bench = [r for r in mine if key not in r["settings"]]
    refs = [r for r in results["rows"] if r["experiment"] == "baseline"]
    return [*sweep, *bench, *refs]


def write_csv(results: dict[str, Any], experiment: str, path: Path) -> Path:
    with atomic.atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        w.writeheader()
        for r in table_rows(results, experiment):
            p = paper_row(r["id"])
            w.writerow(
                {
                    "row": r["id"],
                    "label": r["label"],
                    "bias_percent": r["settings"].get("bias_percent", ""),
                    "output_bias": r["settings"].get("output_bias", ""),
                    **{
                        f"{m}_{s}": f"{r[m][s]:.6f}"
                        for m in ("direction", "north_time", "collision_avoidance")
                        for s in ("mean", "std")
                    },
                    "runs": r["runs"],
                    "goal_arrivals": r["goal_arrivals"],
                    "collisions": r["collisions"],
                    "paper_direction": "" if p is None or p.direction is None else p.direction,
                    "paper_collision_avoidance": ""
                    if p is None or p.collision_avoidance is None
                    else p.collision_avoidance,
                }
            )
    return path


# -- blocks: ("h", level, text) ("p", text) ("table", header, rows) ("img", key, file) -------


def _metric_table(rows: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    header = [
        "row",
        "direction",
        "north time",
        "collision avoidance",
        "success",
        "SPL",
        "arrivals",
        "runs",
    ]
    body = [
        [
            r["label"],
            _pct(r["direction"]),
            _pct(r["north_time"]),
            _pct(r["collision_avoidance"]),
            _pct(r.get("success_rate")),
            _pct(r.get("spl")),
            str(r["goal_arrivals"]),
            str(r["runs"]),
        ]
        for r in rows
    ]
    return header, body


def blocks(
    results: dict[str, Any], run_info: dict[str, Any], extra: list[tuple] | tuple = ()
) -> list[tuple]:
    """The report's content, in order; ``extra`` (the "Beyond the paper" section) before
    "This run"."""
    from selfnav.reproduce.figures import FIGURES  # with matplotlib: see pipeline.reproduce

    prof = results["profile"]
    out: list[tuple] = [
        ("h", 1, "selfnav: the paper's experiments, reproduced"),
        (
            "p",
            f"Profile **{prof['name']}**: {prof['unsupervised_good']:,} unsupervised and "
            f"{prof['expert_good']:,} expert good records; {prof['per_decision']:,} images per "
            f"decision; training profile {prof['train_profile']}"
            + (f" ({prof['epochs']} epochs)" if prof["epochs"] else "")
            + f"; {prof['train_seeds']} network(s) per setting; {prof['seeds']} evaluation "
            f"seed(s) x {prof['decisions']:,} decisions on the training world "
            f"(arena seed {prof['world_seed']}). Figures are mean ± sample std over runs. "
            f"Source: Robotics 2025, 14(12):181; SPEC sections 9 and 10.",
        ),
        ("h", 2, "Beside the paper (SPEC section 10)"),
        (
            "p",
            "The paper calls its headline 'time spent in the goal direction'; SPEC section 9 "
            "reads it as direction (displacement along the goal per metre driven). Both of ours "
            "are shown.",
        ),
    ]
    header = [
        "controller",
        "paper: direction",
        "ours: direction",
        "ours: north time",
        "paper: collision avoidance",
        "ours: collision avoidance",
    ]
    body = []
    for c in results["paper_comparison"]:
        ours = c["ours"] or {}
        body.append(
            [
                c["label"],
                c["paper"]["direction_text"],
                _pct(ours.get("direction")),
                _pct(ours.get("north_time")),
                c["paper"]["collision_avoidance_text"],
                _pct(ours.get("collision_avoidance")),
            ]
        )
    out.append(("table", header, body))
    out.append(("h", 2, "Which findings reproduce"))
    for f in results["findings"]:
        out.append(("p", f"**{f['verdict']}**: {f['claim']}. Ours: {f['because']}."))
    out.append(("h", 2, "Table A3: training bias (2x67)"))
    out.append(("table", *_metric_table(table_rows(results, "training_bias"))))
    out.append(("img", "fig4", FIGURES["fig4"]))
    out.append(("h", 2, "Table A4: output bias (1x67)"))
    out.append(("table", *_metric_table(table_rows(results, "output_bias"))))
    out.append(("img", "fig5", FIGURES["fig5"]))
    out.append(("h", 2, "Trajectories"))
    out.append(("img", "fig6", FIGURES["fig6"]))
    out.append(("h", 2, "Data and training"))
    for mode, d in results["data"].items():
        folders = ", ".join(f"{k} {d['folders'].get(k, 0):,}" for k in FOLDERS)
        out.append(("p", f"{mode}: {d['good']:,} good of {d['records']:,} records ({folders})."))
    out.append(("img", "fig2", FIGURES["fig2"]))
    out.append(("img", "figA2", FIGURES["figA2"]))
    out.append(("img", "figA1", FIGURES["figA1"]))
    out += extra
    out.append(("h", 2, "This run"))
    out.append(
        (
            "p",
            f"{run_info['ran']} steps ran and {run_info['reused']} were reused from the cache "
            f"in {run_info['seconds']:.1f} s (step seconds by kind: {run_info['by_kind']}). "
            f"Command: `{run_info['command']}`. Tables A3 and A4 are also in "
            f"{TABLE_FILES['A3']} and {TABLE_FILES['A4']}; every row in results.json.",
        )
    )
    if "beyond" in run_info:
        b = run_info["beyond"]
        out.append(
            (
                "p",
                f"Beyond the paper, timed on its own: {b['ran']} steps ran and {b['reused']} "
                f"were reused in {b['seconds']:.1f} s; every figure in beyond.json.",
            )
        )
    return out


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def to_markdown(content: list[tuple]) -> str:
    lines: list[str] = []
    for block in content:
        if block[0] == "h":
            lines += ["#" * block[1] + " " + block[2], ""]
        elif block[0] == "p":
            lines += [block[1], ""]
        elif block[0] == "table":
            header, body = block[1], block[2]
            lines.append("| " + " | ".join(header) + " |")
            lines.append("|" + "|".join("---" for _ in header) + "|")
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in body]
            lines.append("")
        elif block[0] == "img":
            lines += [f"![{_CAPTIONS[block[1]]}]({block[2]})", "", f"*{_CAPTIONS[block[1]]}*", ""]
    return "\n".join(lines)


def _inline(text: str) -> str:
    """Markdown's **bold** and `code` in an escaped paragraph."""
    parts = html.escape(text).split("**")
    text = "".join(f"<b>{p}</b>" if i % 2 else p for i, p in enumerate(parts))
    parts = text.split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def to_html(content: list[tuple], figure_dir: Path) -> str:
    body: list[str] = []
    for block in content:
        if block[0] == "h":
            body.append(f"<h{block[1]}>{html.escape(block[2])}</h{block[1]}>")
        elif block[0] == "p":
            body.append(f"<p>{_inline(block[1])}</p>")
        elif block[0] == "table":
            head = "".join(f"<th>{html.escape(h)}</th>" for h in block[1])
            rows = "".join(
                "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                for row in block[2]
            )
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif block[0] == "img":
            data = base64.b64encode((figure_dir / block[2]).read_bytes()).decode()
            caption = html.escape(_CAPTIONS[block[1]])
            body.append(
                f'<figure><img alt="{caption}" src="data:image/png;base64,{data}">'
                f"<figcaption>{caption}</figcaption></figure>"
            )
    style = (
        "body{font-family:sans-serif;max-width:72em;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
        "padding:.25em .6em;text-align:right}td:first-child,th:first-child{text-align:left}"
        "img{max-width:100%}figure{margin:1em 0}figcaption{font-style:italic}"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>selfnav reproduction</title><style>{style}</style></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )


def write_report(
    results: dict[str, Any], run_info: dict[str, Any], out: Path, extra: list[tuple] | tuple = ()
) -> dict[str, Path]:
    """report.md, report.html and the two table CSVs into ``out`` (figures already there)."""
    content = blocks(results, run_info, extra)
    md = out / "report.md"
    atomic.write_text(md, to_markdown(content))
    page = out / "report.html"
    atomic.write_text(page, to_html(content, out))
    return {
        "markdown": md,
        "html": page,
        "A3": write_csv(results, "training_bias", out / TABLE_FILES["A3"]),
        "A4": write_csv(results, "output_bias", out / TABLE_FILES["A4"]),
    }
