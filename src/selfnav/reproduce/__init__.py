"""``selfnav reproduce``: the paper's two experiments, its figures and tables, beside its numbers.

::

    from selfnav.reproduce import get_profile, reproduce
    outcome = reproduce(get_profile("quick"), "out/quick", workers=2)
    outcome.files["markdown"]   # out/quick/report.md

Modules: :mod:`~.profiles` (budgets), :mod:`~.plan` (what the paper ran, as
steps), :mod:`~.runner` (the step cache and the runner that fills it),
:mod:`~.step_kinds` (what each kind of step does), :mod:`~.results` (rows and
findings), :mod:`~.paper` (its numbers), :mod:`~.figures` and :mod:`~.report`
(what a reader sees), :mod:`~.pipeline` (all of it, in order).
"""

from selfnav.reproduce.pipeline import Outcome, reproduce
from selfnav.reproduce.profiles import PROFILES, ReproduceProfile, get_profile

__all__ = ["PROFILES", "Outcome", "ReproduceProfile", "get_profile", "reproduce"]
