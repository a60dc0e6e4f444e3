"""``selfnav reproduce``: the paper's two experiments, its figures and tables, beside its numbers.

::

    from selfnav.reproduce import get_profile, reproduce
    outcome = reproduce(get_profile("quick"), "out/quick", workers=2)
    outcome.files["markdown"]   # out/quick/report.md

Modules: :mod:`~.profiles` (budgets), :mod:`~.experiments` (what the paper ran,
as steps), :mod:`~.steps` (the cache and runner), :mod:`~.tasks` (what a step
does), :mod:`~.results` (rows and findings), :mod:`~.paper` (its numbers),
:mod:`~.figures` and :mod:`~.report` (what a reader sees).
"""

from selfnav.reproduce.pipeline import Outcome, reproduce
from selfnav.reproduce.profiles import PROFILES, ReproduceProfile, get_profile

__all__ = ["PROFILES", "Outcome", "ReproduceProfile", "get_profile", "reproduce"]
