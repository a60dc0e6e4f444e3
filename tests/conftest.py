"""Shared fixtures: hand-built tiny worlds whose answers can be worked out on paper.

Hand-built worlds keep their single start zone tucked in a corner, away from
everything a test places, so a test only has to think about its own boxes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import pytest

from selfnav import Box, StartZone, World


def build_world(
    boxes: Sequence[Box | tuple[float, ...]] = (),
    width: float = 20.0,
    length: float = 20.0,
    zones: Sequence[StartZone] | None = None,
) -> World:
    """A walled ``width`` x ``length`` arena with ``boxes`` and a corner start zone."""
    zones = zones if zones is not None else (StartZone(1.0, 1.0, 0.5),)
    built = tuple(b if isinstance(b, Box) else Box(*b) for b in boxes)
    return World(width, length, boxes=built, start_zones=tuple(zones))


@pytest.fixture(scope="session")
def make_world() -> Callable[..., World]:
    """Factory: ``make_world(boxes, width=20, length=20, zones=None)``; stateless, so
    session-scoped and usable from hypothesis tests."""
    return build_world


@pytest.fixture
def empty_world() -> World:
    """A 20 x 20 m arena with nothing but its four walls."""
    return build_world()


@pytest.fixture(scope="session")
def default_world() -> World:
    """The paper's arena, seed 0 (generated once per test session)."""
    return World.generate(seed=0)


@pytest.fixture(scope="session")
def rotated_world() -> World:
    """A generated arena with rotated boxes, seed 3."""
    return World.generate(seed=3, rotated=True)
