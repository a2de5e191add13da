"""Tests of engine/production."""
