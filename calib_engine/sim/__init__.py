"""Simulation: the board simulator (a true calibration, noise, a tour of rests) that the
simulated device, the demo and the tests drive, and Monte Carlo draws of pose means.

May import: numpy, ``calib_engine.fit``, ``calib_engine.sessions`` (the recordings it makes),
``calib_engine.poses``, ``calib_engine.support``.
"""
