"""What it costs to get ``reproduce``'s two step workers ready to train (issue 13).

A reproduction opens collection's pool first, which starts the process's one
fork server; the training and evaluation workers fork from that same server
later. Each variant runs in a fresh process group, alternating, and the CPU of
every process in it is read from ``/proc`` (polled, so Linux only):

* ``workers``: the server imports only collection's modules, so each step
  worker imports the step kinds, torch and what deterministic mode imports;
* ``server``: ``expect_workers(WORKER_IMPORTS)`` first (what ``reproduce`` does),
  so the server imports them once (and compiles collection's kernels,
  ``selfnav.reproduce.warm``) and the workers fork ready.

Run::

    python benchmarks/bench_worker_start.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

READY = (
    "(__import__('selfnav.reproduce.step_kinds'),"
    " __import__('torch').use_deterministic_algorithms(True))[1]"
)
VARIANTS = ("workers", "server")


def child(variant: str) -> None:
    """Collection's pool, then the steps' pool with a first training's imports in each worker."""
    from selfnav.pools import expect_workers, process_pool
    from selfnav.reproduce.runner import WORKER_IMPORTS

    if variant == "server":
        expect_workers(WORKER_IMPORTS)
    with process_pool(2, preload=["selfnav.collection.chunks"]) as pool:
        list(pool.map(eval, ["1", "1"]))
    with process_pool(2, preload=WORKER_IMPORTS) as pool:
        list(pool.map(eval, [READY, READY]))


def _group_processes(group: int, hz: int) -> list[tuple[int, float]]:
    """``(pid, CPU seconds so far)`` of each live process in process group ``group``."""
    found = []
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{name}/stat") as handle:
                stat = handle.read()
        except OSError:  # gone meanwhile
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if int(fields[2]) == group:
            found.append((int(name), (int(fields[11]) + int(fields[12])) / hz))
    return found


def group_cpu(variant: str) -> tuple[float, float]:
    """Wall seconds and CPU seconds of every process of one child run."""
    hz = os.sysconf("SC_CLK_TCK")
    started = time.perf_counter()
    proc = subprocess.Popen([sys.executable, __file__, "--child", variant], start_new_session=True)
    seen: dict[int, float] = {}
    while proc.poll() is None:
        for pid, cpu in _group_processes(proc.pid, hz):
            seen[pid] = max(seen.get(pid, 0.0), cpu)
        time.sleep(0.05)
    if proc.returncode:
        raise SystemExit(f"the {variant} run failed (exit {proc.returncode})")
    return time.perf_counter() - started, sum(seen.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--child", choices=VARIANTS, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child)
        return
    runs: dict[str, list[tuple[float, float]]] = {v: [] for v in VARIANTS}
    print(f"load average before: {os.getloadavg()[0]:.1f}")
    for _ in range(args.repeats):
        for variant in VARIANTS:
            runs[variant].append(group_cpu(variant))
    for variant, measured in runs.items():
        wall = statistics.median(w for w, _ in measured)
        cpu = statistics.median(c for _, c in measured)
        print(f"{variant:>8}: wall {wall:6.2f} s  CPU {cpu:6.2f} s  (medians of {args.repeats})")
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
