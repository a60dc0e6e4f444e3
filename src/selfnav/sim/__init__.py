"""The simulated world and robot: geometry, world model and generator, motion, bumper
contact, lidar, compass, and the :class:`~selfnav.sim.simulator.Simulator` that ties them.

Everything here is pure physics and geometry on numpy arrays, compiled with numba where
it is hot; nothing above this layer (images, data, models, controllers) is imported.
"""
