"""Tests of engine/support."""
