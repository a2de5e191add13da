"""The calibration result: the ``Calibration`` object the fit produces, its JSON file format
(validated field by field on read: every file is untrusted) and its printed summary.

May import: numpy, ``calib_engine.fit``, ``calib_engine.poses``, ``calib_engine.support``.
"""
