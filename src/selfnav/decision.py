"""The robot's three moves, numbered as in the paper (1 straight, 2 left, 3 right)."""

from __future__ import annotations

from enum import IntEnum
from numbers import Integral


class Decision(IntEnum):
    """One decision: a fixed motion primitive executed for one control period."""

    STRAIGHT = 1
    LEFT = 2
    RIGHT = 3

    @classmethod
    def parse(cls, value: object) -> Decision:
        """Accept a Decision, its number (1-3) or its name (any case); else a clear error."""
        if isinstance(value, Decision):
            return value
        if isinstance(value, str):
            try:
                return cls[value.strip().upper()]
            except KeyError:
                pass
        elif isinstance(value, Integral) and not isinstance(value, bool):
            try:
                return cls(int(value))
            except ValueError:
                pass
        names = ", ".join(d.name for d in cls)
        raise ValueError(f"unknown decision {value!r}: expected one of {names} (or 1, 2, 3)")
