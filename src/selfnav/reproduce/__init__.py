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

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from selfnav.reproduce.pipeline import Outcome, reproduce
    from selfnav.reproduce.profiles import PROFILES, ReproduceProfile, get_profile

__all__ = ["PROFILES", "Outcome", "ReproduceProfile", "get_profile", "reproduce"]

# Loaded on first use, so that a worker importing one module of the package (the
# step kinds) does not import the pipeline with it (figures, matplotlib: ~1.5 s).
_HOMES = {
    "Outcome": "pipeline",
    "reproduce": "pipeline",
    "PROFILES": "profiles",
    "ReproduceProfile": "profiles",
    "get_profile": "profiles",
}


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
