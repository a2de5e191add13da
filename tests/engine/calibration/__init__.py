"""Tests of engine/calibration."""
