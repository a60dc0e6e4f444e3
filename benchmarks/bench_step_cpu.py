"""CPU seconds of a finished reproduction's training and evaluation steps (issue 13).

On a shared machine wall times follow the load; a process's CPU time is steadier.
Reruns every train and evaluate step of ``DIR/cache`` in this one process, grouped
into batches as ``reproduce`` groups them (same batch key and inputs; not split
over workers), into temporary folders, with the imports paid before the clock
starts, and prints each unit's CPU and wall seconds and each kind's total.

Run::

    python benchmarks/bench_step_cpu.py DIR [--kinds train evaluate]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from selfnav.reproduce.step_kinds import BATCHES


def cached_units(cache: Path, kind: str) -> list[list[dict]]:
    """The finished steps of ``kind``, grouped by batch key and inputs."""
    key = BATCHES[kind][1]
    units: dict[tuple, list[dict]] = {}
    for step_file in sorted((cache / kind).glob("*/step.json")):
        step = json.loads(step_file.read_text())
        units.setdefault((key(step["config"]), tuple(step["inputs"])), []).append(step)
    return list(units.values())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished `selfnav reproduce --out` folder")
    parser.add_argument("--kinds", nargs="+", default=["train", "evaluate"], choices=BATCHES)
    args = parser.parse_args()
    import torch

    # Its first call imports torch._inductor (as much CPU as torch): paid here, mode unchanged.
    torch.use_deterministic_algorithms(torch.are_deterministic_algorithms_enabled())
    cache = args.run / "cache"
    folders = {p.name: p for p in cache.glob("*/*") if p.is_dir()}
    print(f"load average before: {os.getloadavg()[0]:.1f}")
    for kind in args.kinds:
        batch = BATCHES[kind][0]
        total = 0.0
        for unit in cached_units(cache, kind):
            with tempfile.TemporaryDirectory() as tmp:
                outs = [Path(tmp) / str(i) for i in range(len(unit))]
                for out in outs:
                    out.mkdir()
                inputs = [[folders[k] for k in s["inputs"]] for s in unit]
                cpu, wall = time.process_time(), time.perf_counter()
                batch([s["config"] for s in unit], inputs, outs, {})
                cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
            total += cpu
            print(f"{kind} x{len(unit)} {unit[0]['name']}: CPU {cpu:.2f} s, wall {wall:.2f} s")
        print(f"{kind}: CPU {total:.2f} s in all")
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
