"""Tests of engine/exporters."""
