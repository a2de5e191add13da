"""Where autosaved sessions live, and how a crash is noticed afterwards (no Qt).

Every connection records to a new session file in the sessions folder
(``$ACCELCAL_SESSIONS_DIR``, else ``$XDG_DATA_HOME/accelcal/sessions``, else
``~/.local/share/accelcal/sessions``). While it is open, a small marker file next to it names
the session and the process writing it; a clean disconnect removes the marker. A marker left
by a process that is gone means that process crashed: the window offers to recover (open) that
session, whose samples are on disk already because the writer flushes as they arrive.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from calib_engine.atomic import write_text_atomic

MARKER_SUFFIX = ".open"


def default_sessions_dir() -> Path:
    env = os.environ.get("ACCELCAL_SESSIONS_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local", "share")
    return Path(base) / "accelcal" / "sessions"


def new_session_path(folder: Path) -> Path:
    """A fresh ``session-YYYYmmdd-HHMMSS[-N].csv`` in ``folder`` (never an existing file)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    base = time.strftime("session-%Y%m%d-%H%M%S")
    path = folder / f"{base}.csv"
    n = 1
    while path.exists() or _marker(path).exists():
        n += 1
        path = folder / f"{base}-{n}.csv"
    return path


def open_writer(path: Path, url: str, units: str, lsb_per_g: float | None, rate_hz: float):
    """The engine's streaming session writer for a live connection (DESIGN.md session format)."""
    meta = {"url": url, "units": units, "rate_hz": f"{rate_hz:g}",
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "device": url.split("?")[0]}
    if lsb_per_g:
        meta["lsb_per_g"] = f"{lsb_per_g:g}"
    return LazySessionWriter(path, meta)


class LazySessionWriter:
    """``calib_engine.session_io.SessionWriter`` opened at the first batch, with a ``temp``
    column exactly when that batch carries a temperature (NaN-only temperatures are dropped).
    The file exists from the start: an empty session is still a valid, recoverable file."""

    def __init__(self, path: Path, metadata: dict):
        self.path = Path(path)
        self.metadata = metadata
        self._writer = None
        self._with_temp = False
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def write(self, t, acc, temp=None) -> None:
        import numpy as np

        if self._writer is None:
            from calib_engine.session_io import SessionWriter

            self._with_temp = temp is not None and bool(np.isfinite(np.asarray(temp, float)).any())
            cols = ("t", "ax", "ay", "az", "temp") if self._with_temp else ("t", "ax", "ay", "az")
            self._writer = SessionWriter(self.path, metadata=self.metadata, columns=cols)
        if self._with_temp:
            tt = np.asarray(temp, float) if temp is not None else np.full(len(t), np.nan)
            self._writer.write(t, acc, temp=tt)
        else:
            self._writer.write(t, acc)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()


def _marker(path: Path) -> Path:
    path = Path(path)
    return path.with_name(path.name + MARKER_SUFFIX)


def mark_open(folder: Path, path: Path) -> None:
    write_text_atomic(_marker(path), json.dumps({"session": str(path), "pid": os.getpid(),
                                                 "started": time.time()}) + "\n")


def mark_closed(folder: Path, path: str | Path) -> None:
    try:
        _marker(Path(path)).unlink()
    except FileNotFoundError:
        pass


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def crashed_sessions(folder: Path) -> list[Path]:
    """Sessions whose writer process is gone without closing them, newest first."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    out = []
    for marker in folder.glob("*" + MARKER_SUFFIX):
        try:
            info = json.loads(marker.read_text(encoding="utf-8"))
            pid = int(info.get("pid", -1))
        except (OSError, ValueError):
            pid = -1
        session = marker.with_name(marker.name[: -len(MARKER_SUFFIX)])
        if not _alive(pid) and session.exists():
            out.append(session)
    return sorted(out, key=lambda p: p.stat().st_mtime, reverse=True)


def dismiss(path: Path) -> None:
    """Forget a crashed session (the file stays; only the marker goes)."""
    mark_closed(Path(path).parent, path)
