"""Data collection: the paper's self-supervised random walk, the privileged expert, and
driving by hand.

A job (:class:`CollectConfig`) is split into seeded chunks (:mod:`~.chunks`), run on
local processes or Ray (:mod:`~.backends`) into a records directory that a resume
checks against the job (:mod:`~.directory`); :func:`collect` ties them together::

    from selfnav.collection import CollectConfig, collect
    summary = collect(world, CollectConfig(good=20_000, seed=1), "data", workers=2)
"""

from selfnav.collection.config import CollectConfig
from selfnav.collection.run import collect
from selfnav.collection.summary import CollectSummary

__all__ = ["CollectConfig", "CollectSummary", "collect"]
