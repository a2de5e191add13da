"""The version of AccelCal: the one place it is written (pyproject.toml reads it from here).

Why not ``importlib.metadata``: its import costs 60 ms, half of ``accelcal --version``, and a
frozen app may carry no package metadata at all.
"""

from __future__ import annotations

__version__ = "0.1.0"


def version() -> str:
    """The version, e.g. "0.1.0"."""
    return __version__
