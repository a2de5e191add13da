"""The calibration result: the ``Calibration`` object the fit produces and its JSON file format
(validated field by field on read: every file is untrusted).

May import: numpy, ``calib_engine.fit``, ``calib_engine.poses``, ``calib_engine.support``.
"""
