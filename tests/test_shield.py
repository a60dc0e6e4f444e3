"""The safety shield: vetoes exactly the moves the scan shows would touch, and obeys its rules."""

from __future__ import annotations

import numpy as np
import pytest

from selfnav import Box, Simulator, World
from selfnav.controllers.registry import load_controller
from selfnav.controllers.shield import ShieldedController
from selfnav.decision import Decision
from selfnav.frames import Pose


class _Always:
    """A controller that always wants one move, and records what it was allowed."""

    def __init__(self, move: Decision) -> None:
        self.move = move
        self.allowed_seen = None

    def decide(self, ranges, bearing_deg, goal_bearing_deg=0.0):
        return self.move

    def choose(self, ranges, bearing_deg, goal_bearing_deg=0.0, allowed=None):
        self.allowed_seen = allowed
        if allowed is None:
            return self.move
        return Decision(int(np.flatnonzero(allowed)[-1]) + 1)


def test_allowed_moves_never_collide_and_vetoes_are_real():
    world = World.generate(seed=0)
    sim = Simulator(world, seed=0)
    shield = ShieldedController(_Always(Decision.STRAIGHT), margin_m=0.02)
    rng = np.random.default_rng(0)
    vetoed_collide = vetoed = allowed_moves = 0
    for _ in range(600):
        x, y = rng.uniform(0, 20), rng.uniform(0, 100)
        if not world.is_free((x, y), 0.35):
            continue
        pose = Pose(x, y, rng.uniform(-np.pi, np.pi))
        sim.reset(pose)
        allowed = shield.allowed(sim.scan())
        _, hit, _ = sim.step_many(np.repeat(pose.as_array()[None], 3, 0), np.array([1, 2, 3]))
        assert not (allowed & hit).any()
        allowed_moves += int(allowed.sum())
        vetoed += int((~allowed).sum())
        vetoed_collide += int((~allowed & hit).sum())
    assert allowed_moves > 500 and vetoed > 20
    # Most vetoes are real collisions; the rest come within the margin.
    assert vetoed_collide >= 0.5 * vetoed


def test_a_box_ahead_vetoes_straight_and_the_controller_picks_among_the_rest(make_world):
    world = make_world([Box(10.0, 10.6, 0.6, 0.3)], width=20.0, length=20.0)
    sim = Simulator(world, seed=0)
    sim.reset(Pose(10.0, 10.0, np.pi / 2))
    inner = _Always(Decision.STRAIGHT)
    shield = ShieldedController(inner)
    ranges = sim.scan()
    assert not shield.allowed(ranges)[0]
    d = shield.decide(ranges, 0.0)
    assert d != Decision.STRAIGHT and inner.allowed_seen is not None
    assert not inner.allowed_seen[0]
    assert shield.vetoes == 1


def test_open_floor_allows_everything_and_keeps_the_choice(make_world):
    sim = Simulator(make_world(), seed=0)
    sim.reset(Pose(10.0, 10.0, 0.3))
    shield = ShieldedController(_Always(Decision.LEFT))
    assert shield.allowed(sim.scan()).all()
    assert shield.decide(sim.scan(), 0.0) == Decision.LEFT and shield.vetoes == 0


def test_all_vetoed_turns_instead_of_straight():
    shield = ShieldedController(_Always(Decision.STRAIGHT))
    ranges = np.full(667, 0.1)  # boxed in on every side
    assert not shield.allowed(ranges).any()
    assert shield.decide(ranges, 0.0) in (Decision.LEFT, Decision.RIGHT)


def test_load_controller_shield_option_wraps_any_controller():
    c = load_controller("vfh", shield=True)
    assert isinstance(c, ShieldedController)
    with pytest.raises(ValueError, match="margin_m"):
        ShieldedController(c, margin_m=-1.0)
