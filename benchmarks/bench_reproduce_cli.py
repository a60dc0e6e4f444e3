"""``selfnav reproduce --profile quick`` from the command line, source trees alternating (issue 13).

Each run is ``selfnav reproduce --profile PROFILE --out DIR --workers 2 --no-beyond
--quiet`` into an empty ``DIR`` with ``PYTHONPATH`` set to one of the given source
trees (for example main's and a branch's ``src``), in its own process group whose
CPU (the main process, the fork server and every worker) is polled from ``/proc``
every 50 ms (Linux only). Prints one JSON line a run: the load average, wall time,
CPU, ``paper_seconds`` and step seconds from ``timings.json``, and the first 16
hex digits of ``results.json``'s SHA-256; then the medians per tree.

Run::

    python benchmarks/bench_reproduce_cli.py SRC_A SRC_B [--repeats 3] [--profile quick]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HZ = os.sysconf("SC_CLK_TCK")


def _group_cpu(group: int, seen: dict[int, float]) -> None:
    """Record the CPU seconds so far of each live process in process group ``group``."""
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            text = Path(f"/proc/{name}/stat").read_text()
        except OSError:
            continue
        fields = text.rsplit(")", 1)[1].split()
        if int(fields[2]) == group:
            seen[int(name)] = (int(fields[11]) + int(fields[12])) / HZ


def run_once(src: str, profile: str, out: Path) -> dict:
    shutil.rmtree(out, ignore_errors=True)
    selfnav = Path(sys.executable).with_name("selfnav")
    command = [str(selfnav), "reproduce", "--profile", profile, "--out", str(out)]
    command += ["--workers", "2", "--no-beyond", "--quiet"]
    load = os.getloadavg()[0]
    started = time.perf_counter()
    proc = subprocess.Popen(
        command,
        env=dict(os.environ, PYTHONPATH=src),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
    )
    seen: dict[int, float] = {}
    while proc.poll() is None:
        _group_cpu(proc.pid, seen)
        time.sleep(0.05)
    if proc.returncode:
        raise SystemExit(f"{src}: selfnav reproduce exited {proc.returncode}")
    timings = json.loads((out / "timings.json").read_text())
    return {
        "src": src,
        "load": round(load, 2),
        "wall": round(time.perf_counter() - started, 1),
        "cpu": round(sum(seen.values()), 1),
        "paper_seconds": timings["paper_seconds"],
        "step_seconds_by_kind": timings["step_seconds_by_kind"],
        "sha256": hashlib.sha256((out / "results.json").read_bytes()).hexdigest()[:16],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("srcs", nargs="+", help="source trees (PYTHONPATH), run alternately")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--profile", default="quick")
    args = parser.parse_args()
    runs: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-cli-") as root:
        for k in range(args.repeats):
            for i, src in enumerate(args.srcs):
                runs.append(run_once(src, args.profile, Path(root) / f"{i}-{k}"))
                print(json.dumps(runs[-1]), flush=True)
    for src in args.srcs:
        mine = [r for r in runs if r["src"] == src]
        keys = ("wall", "cpu", "paper_seconds")
        medians = {k: statistics.median(r[k] for r in mine) for k in keys}
        shas = sorted({r["sha256"] for r in mine})
        print(f"{src}: medians {json.dumps(medians)}; results.json {shas}")


if __name__ == "__main__":
    main()
