"""The names records, folders, training sets and model outputs share, in one fixed order.

Sectors come from :class:`selfnav.frames.Sector` and decisions from
:class:`selfnav.decision.Decision`; every column, folder and output unit uses these
spellings and this order (sector-major folders, decisions in the paper's 1-2-3 order).
"""

from __future__ import annotations

from selfnav.decision import Decision
from selfnav.frames import Sector

#: Sector letters in their fixed order: ``("N", "E", "S", "W")``.
SECTORS: tuple[str, ...] = tuple(s.value for s in Sector)
#: Decision names in the paper's order, which is also the CNN's output order.
DECISIONS: tuple[str, ...] = tuple(d.name for d in Decision)


def folder_name(sector: str, decision: str) -> str:
    """The paper's image folder for a sector and decision, e.g. ``N_STRAIGHT``."""
    return f"{sector}_{decision}"


#: The paper's twelve folders, sector-major: ``N_STRAIGHT, N_LEFT, ..., W_RIGHT``.
FOLDERS: tuple[str, ...] = tuple(folder_name(s, d) for s in SECTORS for d in DECISIONS)
