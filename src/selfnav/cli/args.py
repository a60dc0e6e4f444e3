"""Argument types shared by several commands, with messages that name the problem."""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def point(text: str) -> tuple[float, float]:
    """``X,Y`` in metres."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected X,Y in metres (e.g. 10,20), got {text!r}"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"coordinates must be finite, got {text!r}")
    return x, y


def _number(text: str, kind: type, wanted: str, ok) -> float:
    """Parse ``text`` as ``kind`` and check it with ``ok``; ``wanted`` names the rule."""
    try:
        value = kind(text)
    except ValueError:
        noun = "a whole number" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {noun}, got {text!r}") from None
    if not ok(value):
        raise argparse.ArgumentTypeError(f"expected {wanted}, got {text}")
    return value


def finite(text: str) -> float:
    """A finite number."""
    return _number(text, float, "a finite number", math.isfinite)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _number(text, float, "a number > 0", lambda v: math.isfinite(v) and v > 0)


def percent(text: str) -> float:
    """A percentage in 0..100."""
    return _number(text, float, "a percentage in 0..100", lambda v: 0 <= v <= 100)


def positive_int(text: str) -> int:
    """An integer > 0."""
    return int(_number(text, int, "a number > 0", lambda v: v > 0))


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    return int(_number(text, int, "a number >= 0", lambda v: v >= 0))


def run_file(path: Path) -> Path:
    """A run given as its directory (holding ``run.npz``) or as the ``.npz`` itself."""
    return path / "run.npz" if path.is_dir() else path
