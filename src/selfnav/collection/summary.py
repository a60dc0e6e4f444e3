"""What a collection job did, chunk by chunk."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from selfnav import vocabulary


@dataclass
class CollectSummary:
    """What a job did.

    Attributes:
        out: the records directory.
        chunks: chunks in the job.
        resumed: chunks found already written (skipped).
        good: good records in the directory.
        records: records (good and bad) in the directory.
        counts: decisions, collisions, dead ends... summed over the chunks.
        folders: good records per folder.
        seconds: wall time of this run.
        new_good: good records collected by this run (not resumed).
        new_decisions: decisions driven by this run.
    """

    out: Path
    chunks: int
    resumed: int = 0
    good: int = 0
    records: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    folders: dict[str, int] = field(default_factory=lambda: dict.fromkeys(vocabulary.FOLDERS, 0))
    seconds: float = 0.0
    new_good: int = 0
    new_decisions: int = 0

    def add(self, stats: dict[str, Any], new: bool) -> None:
        """Count one chunk in."""
        self.good += int(stats["good"])
        self.records += int(stats["records"])
        for key, value in stats.items():
            if key in ("chunk", "job", "good", "records", "seconds", "mode", "folders"):
                continue
            self.counts[key] = self.counts.get(key, 0) + int(value)
        for name, value in stats["folders"].items():
            self.folders[name] = self.folders.get(name, 0) + int(value)
        if new:
            self.new_good += int(stats["good"])
            self.new_decisions += int(stats.get("decisions", 0))
