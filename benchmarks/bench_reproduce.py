"""Benchmark of ``selfnav reproduce`` (issue 5): a cold run, a warm rerun, one changed setting.

Targets on the project's 2-core machine: the quick profile <= 5 minutes, the
paper profile <= 30 minutes with 2 workers.

Run::

    python benchmarks/bench_reproduce.py [--profile quick] [--workers 2] [--keep DIR]

Prints, for a fresh output directory: the cold run's wall time and step seconds
by kind (collect / train / evaluate: summed over workers), then a rerun (every
step reused: the cost of the report alone), then a rerun with ``seeds + 1``
(only the new evaluation runs).
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from selfnav.reproduce import get_profile, reproduce


def timed(profile, out: Path, workers: int) -> dict:
    started = time.perf_counter()
    outcome = reproduce(profile, out, workers=workers)
    return {
        "seconds": round(time.perf_counter() - started, 1),
        "ran": len(outcome.stats.ran),
        "reused": len(outcome.stats.reused),
        "step_seconds_by_kind": outcome.stats.seconds_by_kind(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="quick", choices=("smoke", "quick", "paper"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep", type=Path, help="write the runs here (default: a temp dir)")
    args = parser.parse_args()

    root = args.keep or Path(tempfile.mkdtemp(prefix="bench-reproduce-"))
    out = root / args.profile
    if out.exists():
        shutil.rmtree(out)
    profile = get_profile(args.profile)
    figures = {
        "cold": timed(profile, out, args.workers),
        "warm (all reused)": timed(profile, out, args.workers),
        f"seeds {profile.seeds} -> {profile.seeds + 1}": timed(
            profile.replace(seeds=profile.seeds + 1), out, args.workers
        ),
    }
    print(f"profile {args.profile}, {args.workers} workers, output {out}")
    for name, f in figures.items():
        print(
            f"{name:>22}: {f['seconds']:7.1f} s  ran {f['ran']:3d}  reused {f['reused']:3d}  "
            f"step seconds {json.dumps(f['step_seconds_by_kind'])}"
        )
    if args.keep is None:
        shutil.rmtree(root)


if __name__ == "__main__":
    main()
