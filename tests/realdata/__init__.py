"""Tests of realdata."""
