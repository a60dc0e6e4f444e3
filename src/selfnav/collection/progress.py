"""The progress bar of a collection job."""

from __future__ import annotations

import time
from typing import Any

from selfnav import vocabulary
from selfnav.collection.config import CollectConfig
from selfnav.collection.summary import CollectSummary


class CollectProgress:
    """A tqdm bar over good records, with rates and the twelve folder counts."""

    def __init__(self, config: CollectConfig, summary: CollectSummary, started: float) -> None:
        from tqdm.auto import tqdm

        self.summary = summary
        self.started = started
        self.bar = tqdm(
            total=config.good,
            initial=summary.good,
            unit="good",
            desc=f"collect {config.mode}",
            mininterval=0.5,
            dynamic_ncols=True,
        )
        self._postfix()

    def _postfix(self) -> None:
        s = self.summary
        dt = max(time.perf_counter() - self.started, 1e-9)
        folders = " ".join(
            f"{sector}:" + "/".join(str(s.folders[f"{sector}_{d}"]) for d in vocabulary.DECISIONS)
            for sector in vocabulary.SECTORS
        )
        self.bar.set_postfix_str(
            f"{s.new_decisions / dt:,.0f} dec/s, {s.new_good / dt:,.0f} good/s | S/L/R {folders}"
        )

    def update(self, stats: dict[str, Any]) -> None:
        self.bar.update(int(stats["good"]))
        self._postfix()

    def close(self) -> None:
        self.bar.close()
