"""The calibration fit: error models and gauges, residuals with analytic Jacobians, the solvers
(GN, LM, GNLS), the Fisher information and Cramer-Rao bound, small linear algebra and local gravity.

Pure functions over numpy arrays. May import: numpy, scipy, ``calib_engine.poses``,
``calib_engine.support``; nothing else of the project.
"""
