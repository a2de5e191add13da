"""Where AccelCal keeps per-user files: an override variable, else the XDG base directory."""

from __future__ import annotations

import os
from pathlib import Path

_XDG = {"data": ("XDG_DATA_HOME", (".local", "share")), "state": ("XDG_STATE_HOME", (".local", "state"))}


def user_path(kind: str, name: str, override_env: str) -> Path:
    """``$override_env`` if set, else ``$XDG_<KIND>_HOME/accelcal/name`` (``~/.local/<kind>/...``).

    ``kind`` is "data" (sessions, history: keep) or "state" (logs: may be lost).
    """
    env = os.environ.get(override_env)
    if env:
        return Path(env)
    var, default = _XDG[kind]
    base = os.environ.get(var) or str(Path.home().joinpath(*default))
    return Path(base) / "accelcal" / name
