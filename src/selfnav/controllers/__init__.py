"""Controllers: anything that maps a scan and a compass bearing to a decision.

Every controller answers the same call, in the simulator and on a real robot::

    decision = controller.decide(ranges, bearing_deg, goal_bearing_deg=0.0)
"""

from selfnav.controllers.base import Controller
from selfnav.controllers.greedy import GreedyController
from selfnav.controllers.random import RandomController

__all__ = ["Controller", "GreedyController", "RandomController"]
