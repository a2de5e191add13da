"""Tests of devices/board."""
