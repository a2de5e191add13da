"""Tests of engine/fit."""
