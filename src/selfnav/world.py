"""Deprecated alias of :mod:`selfnav.sim.world`, kept so that existing imports keep working.

Importing it warns once and hands back the real module, so both names are one object.
"""

import sys
import warnings

from selfnav.sim import world as _moved

warnings.warn(
    f"{__name__} moved to selfnav.sim.world; import it from there, or the names from selfnav",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
