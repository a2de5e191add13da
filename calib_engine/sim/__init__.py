"""Simulation: the board simulator (a true calibration, noise, a tour of rests) that the
simulated device, the demo and the tests drive, and Monte Carlo draws of pose means.

``parts`` (a part's true errors, the presets), ``render`` (the hands and the table, the tour,
rests and moves rendered into readings), ``simulate`` (whole recordings and their truth),
``live_board`` (the endless live board), ``montecarlo``.

May import: numpy, ``calib_engine.fit``, ``calib_engine.sessions`` (the recordings it makes),
``calib_engine.poses``, ``calib_engine.support``.
"""
