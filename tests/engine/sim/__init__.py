"""Tests of engine/sim."""
