"""Self-improvement rounds (SPEC section 11): drive, label by branching, retrain, repeat.

* :mod:`selfnav.selftrain.driving` - many robots driven at once by the current
  network (or at random), with a little exploration: the states it visits;
* :mod:`selfnav.selftrain.config` - the profiles (``quick``, ``full``) and options;
* :mod:`selfnav.selftrain.rounds` - the rounds themselves: chunks of states from
  generated worlds labelled by :mod:`selfnav.sim.branching`, stored as
  records, a multi-label network trained on all of them, evaluated, resumable.
"""
