"""A random walk's states labelled by branching: training data for multi-label tests."""

from __future__ import annotations

import numpy as np

from selfnav import World
from selfnav.data.images import scan_to_image
from selfnav.data.training_sets import LabelledSet, regret
from selfnav.selftrain.driving import Visits, drive
from selfnav.sim.branching import BranchingLabeller
from selfnav.sim.compiled import Arena


def labelled_walk(world: World, states: int, horizon: int = 3) -> tuple[LabelledSet, Visits]:
    """``states`` decisions of a random walk from random poses, as a 2x67 labelled set."""
    visits = drive(world, None, states, np.random.default_rng(0), starts="anywhere")
    labels = BranchingLabeller(Arena.build(world), horizon).label(visits.poses)
    images = scan_to_image(visits.ranges, visits.bearings_deg, 0.0, rows=2)
    return LabelledSet(images, labels.safe, regret(labels.progress_m)), visits
