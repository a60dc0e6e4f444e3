"""How ``selfnav reproduce`` scales: workers and backends, and each step kind against its budget.

Part 1 runs ``selfnav reproduce`` cold in a fresh process for every (backend,
workers) pair and reports its wall time and the peak resident memory of the
whole process tree (the command, its worker processes, and on Ray every Ray
process it started), sampled every 0.2 s and summed (shared pages count once per
process, so this is an upper bound).

Part 2 times one step of each kind, as ``reproduce`` runs it (the same step
configurations, through the same runner, one process), at a few budgets, and
fits ``seconds = fixed + per_unit x units`` by least squares:

* ``collect``: records collected (unsupervised random walk and expert);
* ``train``: training images x epochs;
* ``evaluate``: decisions driven (the CNN, and the expert).

A first, discarded step of each kind pays the one-off costs (imports, compiled
kernels loading). The fit predicts a bigger run: see BENCHMARKS.md, "Scaling".

    .venv/bin/python benchmarks/bench_scaling.py                  # both parts
    .venv/bin/python benchmarks/bench_scaling.py --part budgets --quick
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

PAGE = os.sysconf("SC_PAGE_SIZE")


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        tree.setdefault(ppid, []).append(int(entry))
    return tree


def tree_rss_mb(root: int) -> float:
    """Summed resident memory of ``root`` and every descendant, MiB."""
    tree, todo, total = _children(), [root], 0
    while todo:
        pid = todo.pop()
        todo.extend(tree.get(pid, ()))
        try:
            with open(f"/proc/{pid}/statm") as f:
                total += int(f.read().split()[1]) * PAGE
        except OSError:
            pass
    return total / 2**20


def run_measured(command: list[str]) -> tuple[float, float]:
    """Wall seconds and peak process-tree RSS (MiB) of ``command``."""
    started = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = 0.0
    stop = threading.Event()

    def sample() -> None:
        nonlocal peak
        while not stop.wait(0.2):
            peak = max(peak, tree_rss_mb(proc.pid))

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, err = proc.communicate()
    seconds = time.perf_counter() - started
    stop.set()
    sampler.join()
    if proc.returncode:
        raise SystemExit(f"{' '.join(command)} failed:\n{err.decode()[-2000:]}")
    return seconds, peak


def part_backends(
    profile: str, workers: list[int], backends: list[str], extra: list[str], root: Path
) -> list:
    selfnav = str(Path(sys.executable).with_name("selfnav"))
    rows = []
    for backend in backends:
        for k in workers:
            out = root / f"reproduce-{backend}-{k}"
            command = [selfnav, "reproduce", "--profile", profile, "--out", str(out)]
            command += ["--workers", str(k), "--backend", backend, "--quiet", *extra]
            seconds, peak = run_measured(command)
            timings = json.loads((out / "timings.json").read_text())
            row = {
                "backend": backend,
                "workers": k,
                "wall_s": round(seconds, 1),
                "peak_rss_mb": round(peak),
                "step_s_by_kind": timings["step_seconds_by_kind"],
                "load": os.getloadavg()[0],
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def _step_seconds(root: Path, step) -> tuple[float, dict]:
    from selfnav.reproduce.runner import Runner
    from selfnav.reproduce.step_kinds import TASKS

    runner = Runner(root / "cache", TASKS, workers=1)
    stats = runner.run([step])
    return stats.step_seconds[step.key], runner.cache.info(step)["summary"]


def fit(points: list[tuple[float, float]]) -> dict:
    """Least-squares ``seconds = fixed + per_unit * units``."""
    units, seconds = np.array(points, dtype=float).T
    per_unit, fixed = np.polyfit(units, seconds, 1)
    return {"fixed_s": round(float(fixed), 3), "per_unit_s": float(f"{per_unit:.4g}")}


def part_budgets(quick: bool, root: Path) -> dict:
    from selfnav.reproduce.plan import data_step, eval_steps, train_step
    from selfnav.reproduce.profiles import get_profile

    base = get_profile("quick", seeds=1)
    scale = [1, 2, 4] if not quick else [1, 2]
    results: dict[str, dict] = {}

    def measure(name: str, steps_and_units) -> None:
        points = []
        for i, (step, units_of) in enumerate(steps_and_units):
            seconds, summary = _step_seconds(root, step)
            if i == 0:
                continue  # the warm-up: imports and compiled kernels
            points.append((units_of(summary), seconds))
            print(f"{name}: {points[-1][0]:,.0f} units in {seconds:.2f} s", flush=True)
        results[name] = {"points": points, **fit(points)}
        print(json.dumps({name: results[name]}), flush=True)

    good = [5_000, *(10_000 * s for s in scale)]
    measure(
        "collect unsupervised (records)",
        [
            (data_step(base.replace(unsupervised_good=g), "unsupervised"), lambda s: s["records"])
            for g in good
        ],
    )
    measure(
        "collect expert (records)",
        [
            (data_step(base.replace(expert_good=g // 4), "expert"), lambda s: s["records"])
            for g in good
        ],
    )
    data = data_step(base, "unsupervised")
    budgets = [(500, 1)] + [(1_000 * s, 2) for s in scale] + [(2_000, 4)]
    measure(
        "train 2x67 (images x epochs)",
        [
            (
                train_step(
                    base.replace(per_decision=p, epochs=e),
                    data,
                    "bench",
                    "2x67",
                    "collision-avoidance",
                    "unsupervised",
                    0,
                ),
                lambda s, e=e: s["images"] * e,
            )
            for p, e in budgets
        ],
    )
    # A network measured above (reused from the cache), and the expert at the profile's depth.
    model = train_step(
        base.replace(per_decision=1_000, epochs=2),
        data,
        "bench",
        "2x67",
        "collision-avoidance",
        "unsupervised",
        0,
    )
    expert = {"depth": base.expert_depth}
    for controller, options, dep in (("cnn", {}, model), ("expert", expert, None)):
        measure(
            f"evaluate {controller} (decisions)",
            [
                (
                    eval_steps(base.replace(decisions=d), controller, controller, options, dep)[0],
                    lambda s, d=d: d,
                )
                for d in [200, *(1_000 * s for s in scale)]
            ],
        )
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("backends", "budgets", "both"), default="both")
    parser.add_argument("--profile", default="quick", help="reproduce profile of part 1")
    parser.add_argument("--workers", default="1,2", help="worker counts of part 1")
    parser.add_argument("--backends", default="local,ray", help="backends of part 1")
    parser.add_argument(
        "--reproduce-args", default="", help="more options for part 1's reproduce, e.g. --no-beyond"
    )
    parser.add_argument("--quick", action="store_true", help="fewer budgets in part 2")
    parser.add_argument("--json", type=Path, help="also write every figure here")
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()}", flush=True)
    found: dict = {}
    with tempfile.TemporaryDirectory(prefix="selfnav-scaling-") as tmp:
        root = Path(tmp)
        if args.part in ("backends", "both"):
            workers = [int(k) for k in args.workers.split(",")]
            backends, extra = args.backends.split(","), args.reproduce_args.split()
            found["backends"] = part_backends(args.profile, workers, backends, extra, root)
        if args.part in ("budgets", "both"):
            found["budgets"] = part_budgets(args.quick, root)
    print(f"load average at end: {os.getloadavg()}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(found, indent=1))


if __name__ == "__main__":
    main()
