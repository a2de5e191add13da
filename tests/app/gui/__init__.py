"""Tests of app/gui."""
