"""The paper's reported numbers (SPEC section 10 and the paper's text), to set beside ours.

The paper gives numbers only for a few rows of its Tables A3 and A4 (the tables
themselves are not available); where it gives words ("very little", "similar
to supervised") the words are kept. Fractions are 0..1.

The paper reports its headline as "the total travel time spent in the goal
direction"; SPEC section 9 reads it as *direction* (displacement along the goal
per metre driven). The report shows both our direction and our north time.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperRow:
    """One row of SPEC section 10.

    Attributes:
        row_id: the reproduction row it compares with.
        label: the paper's name for it.
        direction: the paper's direction (fraction), ``None`` where it gives words.
        direction_std: its spread, where given.
        direction_words: the paper's words where it gives no number.
        collision_avoidance: the paper's collision avoidance (fraction), or ``None``.
        collision_words: its words where it gives no number.
    """

    row_id: str
    label: str
    direction: float | None = None
    direction_std: float | None = None
    direction_words: str = ""
    collision_avoidance: float | None = None
    collision_words: str = ""

    def direction_text(self) -> str:
        if self.direction is None:
            return self.direction_words or "—"
        if self.direction_std is not None:
            return f"{100 * self.direction:.1f} % ± {100 * self.direction_std:.1f}"
        return f"{100 * self.direction:.1f} %"

    def collision_text(self) -> str:
        if self.collision_avoidance is None:
            return self.collision_words or "—"
        digits = 2 if self.collision_avoidance > 0.999 else 1
        return f"{100 * self.collision_avoidance:.{digits}f} %"


PAPER_ROWS = (
    PaperRow("supervised/2x67", "supervised, 2x67", 0.843, collision_avoidance=0.990),
    PaperRow(
        "supervised/1x67",
        "supervised, 1x67",
        direction_words="very little",
        collision_avoidance=0.9998,
    ),
    PaperRow("training_bias/0", "unsupervised, training bias 0 %", 0.496),
    PaperRow(
        "training_bias/30",
        "unsupervised, training bias 30 %",
        0.766,
        0.007,
        collision_avoidance=0.942,
    ),
    PaperRow(
        "output_bias/0",
        "unsupervised, output bias x = 0",
        direction_words="minimal",
        collision_words="similar to supervised",
    ),
    PaperRow(
        "output_bias/0.1",
        "unsupervised, output bias x = 0.1",
        0.764,
        0.028,
        collision_avoidance=0.977,
    ),
)

#: The findings the report checks, in the paper's words.
FINDINGS = {
    "zero_bias_heads_to_goal": "0 % training bias already heads towards the goal "
    "(the paper: 49.6 % where random motion was expected)",
    "best_training_bias_30": "30 % is the best training bias (the paper: direction levels off "
    "at 30 %, and collision avoidance drops off faster above it)",
    "output_bias_fewer_collisions": "output bias at x = 0.1 keeps collisions lower than training "
    "bias (the paper: 97.7 % against 94.2 % collision avoidance, at similar direction)",
    "supervised_beats_both": "supervised training beats both unsupervised approaches "
    "(the paper: 84.3 % direction and 99.0 % collision avoidance)",
}


def paper_row(row_id: str) -> PaperRow | None:
    return next((p for p in PAPER_ROWS if p.row_id == row_id), None)
